"""The CPU state after a few steps of every built-in case is bit-identical to the record in
tests/data/step_hashes.json (benchmarks/step_hashes.py wrote it; issue 18's guard: a refactor of
the step that must not change results keeps every hash).

Warp compiles CPU kernels with -march=native, so the record holds bit for bit only on a CPU with
the same instruction-set features: elsewhere the test is skipped, saying why (re-record there with
``python benchmarks/step_hashes.py --write tests/data/step_hashes.json`` on the code before a change)."""

from __future__ import annotations

import importlib.util
import json
import pathlib

import pytest
import warp as wp

ROOT = pathlib.Path(__file__).resolve().parent.parent
RECORD = json.loads((ROOT / "tests" / "data" / "step_hashes.json").read_text())
_spec = importlib.util.spec_from_file_location("step_hashes", ROOT / "benchmarks" / "step_hashes.py")
step_hashes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(step_hashes)


def test_record_covers_every_built_in_case():
    import warpmps

    recorded = {k.split(":")[0] for k in RECORD["cases"]}
    assert set(warpmps.case_names()) - recorded <= {"dam_break", "bridge"}  # their small variants are recorded


@pytest.mark.skipif(RECORD["cpu"] != step_hashes.cpu_signature(),
                    reason=f"recorded on a CPU with {RECORD['cpu']}; this one has {step_hashes.cpu_signature()} (Warp's -march=native)")
@pytest.mark.skipif(RECORD["warp"] != wp.config.version, reason=f"recorded with warp-lang {RECORD['warp']}")
def test_step_hashes_match_the_record():
    got = step_hashes.run_all()
    assert set(got) == set(RECORD["cases"])
    for name, want in RECORD["cases"].items():
        assert got[name]["steps"] == want["steps"] and got[name]["particles"] == want["particles"], name
        assert got[name]["sha256"] == want["sha256"], f"{name}: the state after {want['steps']} steps changed"

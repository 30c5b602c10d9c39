"""The CPU state after a few steps of every built-in case is bit-identical to the record in
tests/data/step_hashes.json (benchmarks/step_hashes.py wrote it; issue 18's guard: a refactor of
the step that must not change results keeps every hash).

Warp compiles CPU kernels with -march=native, so hashes hold bit for bit only on a CPU with the
same instruction-set features: the record keeps one set per CPU signature, and on a CPU it does not
know the test is skipped, saying why (add that CPU's hashes with
``python benchmarks/step_hashes.py --write tests/data/step_hashes.json`` on the code before a change).

The same runs check that no step allocates, copies to the host or synchronises (what a CUDA graph
capture of the step forbids; tests/support/capture.py), on any CPU."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import pathlib

import pytest
import warp as wp

from support.capture import guard_steps

ROOT = pathlib.Path(__file__).resolve().parent.parent
RECORD = json.loads((ROOT / "tests" / "data" / "step_hashes.json").read_text())
_spec = importlib.util.spec_from_file_location("step_hashes", ROOT / "benchmarks" / "step_hashes.py")
step_hashes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(step_hashes)


@contextlib.contextmanager
def _fresh_device_constants():
    """Empty per-device constant caches of the pair passes for the block, so that a step that made
    one lazily (inside the step, where a graph capture forbids it) is caught by whichever case runs
    first; the process's own caches (and the arrays other solvers hold) come back afterwards."""
    from warpmps.terms import base, neighbors

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(neighbors, "_NO_LIST", {})
        mp.setattr(base, "_ZERO_SLACK", {})
        yield


@pytest.fixture(scope="module")
def runs():
    """Every case of the record, stepped once on the CPU under the capture guard (shared by the tests below)."""
    with _fresh_device_constants():
        return step_hashes.run_all(guard=guard_steps)


def test_no_step_allocates_copies_to_the_host_or_synchronises(runs):
    """What a CUDA graph capture of the step forbids, for every case and option of the record:
    a finding names the kind and the line of warpmps code (none expected)."""
    assert set(runs) == set(step_hashes.VARIANTS)
    found = {name: sorted(set(r["findings"])) for name, r in runs.items() if r["findings"]}
    assert not found, found


def test_batched_step_is_capture_safe(device):
    """A batch of two bridge_small members (per-member clocks, emitters, gauges in one step): on the
    CPU no step allocates, copies to the host or synchronises; on CUDA its steps are captured into
    graphs and replayed, and both members advance by the same steps."""
    import warpmps
    from warpmps.batch import Batch

    with _fresh_device_constants():
        batch = Batch([warpmps.Simulation("bridge_small", device=device, seed=s, feeder_start=0.0, log_count=2) for s in (0, 1)])
        batch.solver.load_modules()
        with guard_steps(batch.solver) as found:
            batch.run(0.01)
    assert batch.steps > 0 and all(m.steps == batch.steps for m in batch.members)
    if batch.solver.uses_graphs:
        assert batch.solver._graphs  # the steps went through captured graphs
    else:
        assert not found, sorted(set(found))


def test_interval_force_stage_is_capture_safe():
    """The interval-averaged deck force adds its own stage to the step (sum_deck_force, absent from
    the record's cases): a few bridge_small steps with it neither allocate, copy to the host nor
    synchronise, and the stage did run (its summed weight is the elapsed time)."""
    import warpmps

    with _fresh_device_constants():
        sim = warpmps.Simulation("bridge_small", device="cpu", feeder_start=0.0, log_count=2, deck_force_average="interval")
        assert "sum_deck_force" in [st.name for st in sim.solver.stage_list]
        sim.solver.load_modules()
        with guard_steps(sim.solver) as found:
            sim.step(8)
    assert not found, sorted(set(found))
    force = next(d for d in sim.diagnostics if getattr(d, "name", "") == "deck_force")
    assert sim.steps == 8 and float(sim.state.time.numpy()[0]) > 0.0
    # sum of dt over the 8 steps, in float32 (7 significant digits; 1e-5 leaves room for rounding of 8 adds)
    assert float(force._pass._weight.numpy()[0]) == pytest.approx(float(sim.state.time.numpy()[0]), rel=1e-5)


def test_record_covers_every_built_in_case():
    import warpmps

    recorded = {k.split(":")[0] for k in RECORD["cases"]}
    assert set(warpmps.case_names()) - recorded <= {"dam_break", "bridge"}  # their small variants are recorded


@pytest.mark.skipif(step_hashes.cpu_signature() not in RECORD["sha256"],
                    reason=f"recorded on CPUs with {sorted(RECORD['sha256'])}; this one has {step_hashes.cpu_signature()} (Warp's -march=native)")
@pytest.mark.skipif(RECORD["warp"] != wp.config.version, reason=f"recorded with warp-lang {RECORD['warp']}")
def test_step_hashes_match_the_record(runs):
    got = runs
    assert set(got) == set(RECORD["cases"])
    hashes = RECORD["sha256"][step_hashes.cpu_signature()]
    for name, want in RECORD["cases"].items():
        assert got[name]["steps"] == want["steps"] and got[name]["particles"] == want["particles"], name
        assert got[name]["sha256"] == hashes[name], f"{name}: the state after {want['steps']} steps changed"


def test_the_guard_sees_what_a_capture_forbids():
    """The guard is not blind: a stage that allocates, copies to the host and synchronises is named
    three times per step, nested guards both record, and leaving them undoes every patch."""
    import types

    import warpmps

    sim = warpmps.Simulation("hydrostatic", device="cpu", d0=0.03)
    solver = sim.solver
    real_sync = wp.synchronize_device
    solver._stages.append(types.SimpleNamespace(run=lambda: (wp.zeros(1, device="cpu"), sim.state.particle_x.numpy(),
                                                             wp.synchronize_device("cpu"))))
    with guard_steps(solver) as outer:
        with guard_steps(solver) as inner:
            solver.step()
        solver.step()
    kinds = sorted({f.split(":")[0] for f in outer})
    assert kinds == ["allocation", "copy to the host (.numpy())", "wp.synchronize_device"], outer
    assert len(outer) == 6 and len(inner) == 3, (outer, inner)
    assert all(f.endswith(" step") and "solver.py:" in f for f in outer), outer  # the innermost warpmps frame: the step that ran the stage
    assert "step" not in vars(solver) and wp.synchronize_device is real_sync

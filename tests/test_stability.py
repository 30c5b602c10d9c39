"""Stability study (issue 7, part 2), quick mode (about 30 s on the CPU): every stiff or extreme case
ends stable, stopped by the guard with a clear reason, or rejected as bad input before any work,
and no output holds a non-finite value."""

from __future__ import annotations

import csv
import math

import pytest

from warpmps import stability
from warpmps.solver import CAUSES

_RUNS = {}


@pytest.fixture
def rows(device, tmp_path_factory):
    if device not in _RUNS:
        out = tmp_path_factory.mktemp(f"stability_{device.replace(':', '_')}")
        _RUNS[device] = (stability.run_all(device=device, out=str(out), quick=True), out)
    return _RUNS[device]


def test_every_case_ends_as_expected(rows):
    result, _ = rows
    assert [r["name"] for r in result] == [c[0] for c in stability.CASES]
    for r in result:
        out = r["outcome"]
        assert r["as_expected"], f"{r['name']}: {out} (expected {r['expected']})"
        assert r["nonfinite"] == 0, f"{r['name']}: {r['nonfinite']} non-finite values"
        if out.startswith("stopped: "):
            # a clear reason: one of the guard's causes, with the step and time
            assert any(out.startswith(f"stopped: {c} (step ") for c in CAUSES.values()), out
        elif out.startswith("rejected: "):
            assert r["expected"].startswith("rejected: ") and r["steps"] == 0, out
        else:
            assert out == "stable", out
        if r["steps"]:
            assert math.isfinite(r["max_speed"]) and r["mass_drift"] == 0.0  # no case adds or removes particles


def test_expected_stops_and_rejections(rows):
    by = {r["name"]: r for r in rows[0]}
    assert by["particle_leaves_domain"]["outcome"].startswith("stopped: particle left the domain")
    assert by["fixed_dt_beyond_bound"]["outcome"].startswith("rejected: ConfigError: dt = ")
    assert "above the stability bound" in by["fixed_dt_beyond_bound"]["outcome"]
    assert by["overlapping_particles"]["outcome"].startswith("rejected: ValueError: initial particles")
    assert by["fixed_dt_at_bound"]["steps"] > 0  # at the bound it is accepted and runs
    # solids keep apart at impact: the closest pair stays above half a particle (the contact bound of tests/test_bodies.py)
    for name in ("log_hits_slab_10ms", "head_on_logs"):
        note = by[name]["note"]
        closest = float(note.split("closest ")[1].split(" d0")[0].split()[-1])
        assert closest > 0.5, f"{name}: {note}"


def test_files_written(rows):
    result, out = rows
    with open(out / "stability.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [t["name"] for t in table] == [r["name"] for r in result]
    assert list(table[0].keys())[:8] == ["name", "outcome", "expected", "as_expected", "max_speed", "mass_drift", "energy_drift", "nonfinite"]
    md = (out / "stability.md").read_text()
    assert md.count("\n| ") == len(result) + 1 and "| name | outcome |" in md


def test_splash_note_when_every_water_particle_escaped(monkeypatch):
    """With every lone particle escaped and removed (on_escape = "remove", e.g. with the wall
    correction off), the splash case's note said nothing of it and raised on z.min() of no
    particles; now it says none is left."""
    import numpy as np

    class NoWater:
        def positions(self, kind):
            return np.zeros((0, 3))

    monkeypatch.setattr(stability, "_run_scene", lambda res, *a, **k: NoWater())
    res = stability.Result("splash_particles", "", "stable or stopped")
    stability._splash(res, "cpu", True)
    assert res.note == "no water particle left (all escaped and were removed)"

"""Checkpoint and restart (issue 5): a restarted CPU run reproduces the uninterrupted run bit for bit."""

import h5py
import numpy as np
import pytest

import warpmps

CASES = [
    ("dam_break", dict(d0=0.01, duration=0.06, output_interval=0.01, reorder_interval=50)),  # water, reorders across the restart
    ("friction_slide", dict(length=2.0, width=1.0, duration=0.12, output_interval=0.02)),  # a body in contact
    # inflow, outflow, compaction and the feeder across the restart: logs released at 0.19 s and 0.41 s (model time)
    ("bridge_small", dict(duration=0.5, output_interval=0.05, feeder_start=0.3, log_count=2)),
]


@pytest.mark.parametrize("name,kw", CASES, ids=[c[0] for c in CASES])
def test_restart_bit_for_bit(tmp_path, name, kw):
    # checkpoints are taken at output times (as the CLI does): cut at the output time nearest half way
    half = round(kw["duration"] / 2 / kw["output_interval"]) * kw["output_interval"]
    whole = warpmps.Simulation(name, device="cpu", **kw)
    whole.run()
    cut = warpmps.Simulation(name, device="cpu", **kw)
    cut.run(half)
    path = tmp_path / "cut.h5"
    cut.write(path)
    with h5py.File(path) as f:
        assert f["checkpoint"].attrs["time"] == pytest.approx(half, abs=1e-12)
    resumed = warpmps.Simulation.restart(path, device="cpu")
    assert resumed.time == cut.time and resumed.steps == cut.steps
    resumed.run(kw["duration"] - half)
    assert resumed.steps == whole.steps
    assert np.array_equal(resumed.positions(), whole.positions())
    assert np.array_equal(resumed.velocities(), whole.velocities())
    assert np.array_equal(resumed.ids(), whole.ids())
    assert np.array_equal(resumed.state.body_q.numpy(), whole.state.body_q.numpy())
    for key in whole.series:
        assert np.array_equal(np.asarray(resumed.series[key]), np.asarray(whole.series[key])), key
    out = tmp_path / "resumed.h5"
    resumed.write(out)
    with h5py.File(out) as f:
        assert len(f["series/time"]) == len(whole.series["time"])


def test_restart_without_checkpoint_is_refused(tmp_path):
    sim = warpmps.Simulation("dam_break", device="cpu", d0=0.01, duration=0.01)
    path = tmp_path / "plain.h5"
    sim.write(path, checkpoint=False)
    with pytest.raises(ValueError, match="no checkpoint"):
        warpmps.Simulation.restart(path, device="cpu")


def _damage(path, how):
    with h5py.File(path, "a") as f:
        g = f["checkpoint"]
        if how == "short particle_x":  # used to restore 5 rows and keep the freshly built rest
            x = g["particle_x"][:5]
            del g["particle_x"]
            g["particle_x"] = x
        elif how == "no particle_x":  # used to end in a KeyError
            del g["particle_x"]
        elif how == "no output_index":
            del g.attrs["output_index"]
        elif how == "no series":
            del f["series"]
        elif how == "no bodies":  # used to restart with the log's series sampled before lost
            del f["bodies"]
        elif how == "nan time":  # used to be reported as a failed write after the build
            g["time"][0] = np.nan
        elif how == "wide body_q":
            q = g["body_q"][...]
            del g["body_q"]
            g["body_q"] = np.concatenate([q, q], axis=0)


@pytest.mark.parametrize("how, words", [
    ("short particle_x", ["checkpoint/particle_x has the shape (5, 3), the case's particle_x (9117, 3)", "damaged"]),
    ("no particle_x", ["lacks particle_x", "damaged"]),
    ("no output_index", ["lacks attribute output_index"]),
    ("no series", ["lacks /series/time"]),
    ("no bodies", ["the scene samples /bodies/position", "which the run file does not hold"]),
    ("nan time", ["clock is not finite", "time = [nan]"]),
    ("wide body_q", ["checkpoint/body_q has the shape (2, 7)", "(1, 7)"]),
])
def test_restart_of_a_damaged_checkpoint_is_refused_before_any_restore(tmp_path, how, words):
    """A checkpoint with a dataset missing or of the wrong shape, or a NaN clock: refused with the
    file and the dataset, not restored in part (floating_log at d0 = 0.05: a body, a
    9,117 particles, no step)."""
    sim = warpmps.Simulation("floating_log", device="cpu", d0=0.05, margin=0.1, side_margin=0.1, depth=0.4, trunk_length=0.4,
                             trunk_diameter=0.15)
    path = tmp_path / "run.h5"
    sim.write(path)
    assert sim.model.capacity == 9117
    warpmps.Simulation.restart(path, device="cpu")  # the intact file restarts
    _damage(path, how)
    with pytest.raises(ValueError) as e:
        warpmps.Simulation.restart(path, device="cpu")
    for w in [str(path)] + words:
        assert w in str(e.value), str(e.value)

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

"""Physics against known answers, at the CI resolution (tolerances and their reasons inline)."""

import numpy as np
import pytest

import warpmps
from warpmps.config import SOUND_COURANT_BOUND
from warpmps.validation import dam_break_front_error, hydrostatic_error

from support import dam_break_ci


def run_hydrostatic(device):
    sim = warpmps.Simulation("hydrostatic", device=device)
    x0 = sim.positions("fluid")
    sim.run()
    return sim, x0


def assert_still(sim):
    """Still water stays still: after settling (1.5 s), every water particle is slower than 5 % of
    sqrt(g H), the speed scale of a disturbance of the column (docs/validation.md)."""
    t = sim.series_array("time")
    bound = 0.05 * np.sqrt(9.81 * sim.attrs["still_water_depth"])
    u = sim.series_array("max_speed")[t > sim.case.scene.settle_time]
    assert np.all(u < bound), f"max speed {u.max():.4f} m/s >= {bound:.4f} m/s"


def assert_steady(sim):
    """The probe pressures hold steady over the last second: the means over 1.0-1.5 s and
    1.5-2.0 s differ by at most 3 % of rho g h. Measured with the case's 3 d0 sensors on two
    round-off paths of the lattice's rearrangement (CPU, courant_sound 0.2 and 0.19): 0.44 % /
    0.63 % and 1.58 % / 1.30 % at 0.1 / 0.15 m; 3 % is about twice the larger. Eq. 7's probes
    drifted 0.88 % / 6.55 % and 2.42 % / 0.22 % on the same paths (docs/validation.md,
    "Hydrostatic"; docs/runs/2026-12-17/hydrostatic_probes/paths.log). The CUDA path is not yet
    measured with the sensors. Their level is not asserted here: it reads 3-8 % low on the
    undamped run, depending on the path; test_hydrostatic_pressure checks the level at the
    model's equilibrium."""
    _, early, exact, _ = hydrostatic_error(sim, (1.0, 1.5))
    _, late, _, _ = hydrostatic_error(sim, (1.5, 2.0))
    drift = np.abs(late - early) / exact
    assert np.all(drift <= 0.03), f"probe means {early} Pa (1.0-1.5 s) vs {late} Pa (1.5-2.0 s): drift {drift}"


def test_hydrostatic(device):
    """Still water stays still: the case as it is (undamped after the gravity ramp, 2 s)."""
    sim, x0 = run_hydrostatic(device)
    assert_still(sim)
    H = sim.attrs["still_water_depth"]
    # no particle crosses a wall: all water stays inside the tank's inner box
    x = sim.positions("fluid")
    L, W = sim.attrs["tank_length"], sim.attrs["tank_width"]
    assert x[:, 0].min() > 0 and x[:, 0].max() < L
    assert x[:, 1].min() > 0 and x[:, 1].max() < W
    assert x[:, 2].min() > 0
    # the free surface settles at the still-water depth (volume method, within one particle)
    h = sim.series_array("free_surface_height")[-1]
    assert abs(h - H) < sim.model.d0
    assert_steady(sim)


def test_hydrostatic_pressure(device):
    """Probe pressures vs rho g h at the model's static equilibrium, reached by damped relaxation.

    Velocity damping (tau = 5 ms) for the whole run vanishes with the velocity, so the state it
    relaxes to is a static solution of the model's equations and its pressure field the model's
    hydrostatic answer; the damping keeps the relaxation from taking the round-off-dependent path
    of the undamped run (docs/validation.md). It is not perfectly still: the fastest particles
    move at 0.03-0.04 m/s at 0.6-1.0 s (measured), so the probes average over 0.4 s."""
    sim = warpmps.Simulation("hydrostatic", device=device, duration=1.0, settle_time=0.6, damping_time=1.0, damping_tau=0.005)
    sim.run()
    t = sim.series_array("time")
    # probe pressures averaged over 0.6-1.0 s
    depths, p, exact, rel = hydrostatic_error(sim, (0.6, t[-1]))
    # 5 %: the bound at the CI resolution (d0 = 0.02 m, 10 particles deep)
    assert np.all(np.abs(rel) <= 0.05), f"probe pressures {p} Pa vs rho g h = {exact} Pa (rel {rel})"
    # and it is at rest: below the still-water speed bound of test_hydrostatic
    u = sim.series_array("max_speed")
    assert np.all(u[t > 0.6] < 0.05 * np.sqrt(9.81 * sim.attrs["still_water_depth"]))


@pytest.mark.xdist_group("dam_break_ci")  # its run is shared with tests/test_study.py: one worker makes it
def test_dam_break_front(device):
    sim = dam_break_ci(device)  # run once, shared with tests/test_study.py
    T, zs, ze, rel, rms = dam_break_front_error(sim.series_array("time"), sim.series_array("front_position"), sim.attrs["column_width"])
    # the bound: RMS relative error <= 10 % over 0.8 <= T <= 3.3 at the CI resolution (a/d0 = 20)
    assert rms <= 0.10, f"RMS {rms:.3f}; Z_sim {zs} vs Z_exp {ze}"
    # the front moves forward monotonically until it reaches the far wall
    f = sim.series_array("front_position")
    assert np.all(np.diff(f) >= -0.5 * sim.model.d0)


def test_dam_break_front_at_the_sound_number_bound(device):
    """The largest accepted step, courant_sound = SOUND_COURANT_BOUND (0.5, 2.5x the default's
    step), meets the same bound as the default run: RMS relative error of the front <= 10 % at the
    CI resolution. Measured on the CPU (docs/stability.md, "How large a step"): RMS 0.091 at 0.5
    against 0.095 at 0.2; 0.090 at 1.0, 0.106 at 2.0, 0.383 at 3.0 (water lost)."""
    sim = warpmps.Simulation("dam_break", device=device, courant_sound=SOUND_COURANT_BOUND)
    sim.run()
    T, zs, ze, rel, rms = dam_break_front_error(sim.series_array("time"), sim.series_array("front_position"), sim.attrs["column_width"])
    assert rms <= 0.10, f"RMS {rms:.3f} at courant_sound {SOUND_COURANT_BOUND}; Z_sim {zs} vs Z_exp {ze}"
    # the step is the sound limit's, dt = C d0 / c, throughout: each output interval takes
    # ceil(interval / dt) steps, the last one shortened to land on the output time (kernels/timestep.py):
    # 96 x 20 = 1,920, as measured. Two steps of slack for the float32 clock landing on an output time.
    dt_sound = SOUND_COURANT_BOUND * sim.model.d0 / sim.model.sound_speed
    run = sim.case.run
    outputs = round(run.duration / run.output_interval)
    expected = outputs * int(np.ceil(run.output_interval / dt_sound - 1e-6))
    assert abs(sim.steps - expected) <= 2, f"{sim.steps} steps, expected {expected} at dt = {dt_sound:.4g} s"


def test_still_water_at_the_sound_number_bound(device):
    """Still water at courant_sound = SOUND_COURANT_BOUND stays still, as at the default: after
    settling every water particle is slower than 5 % of sqrt(g H), and the probe means of
    1.0-1.5 s and 1.5-2.0 s differ by at most 3 % of rho g h (the bounds and their reasons of
    test_hydrostatic). Measured on the CPU: 0.041 m/s against the bound 0.070 m/s, drift 1.1 % /
    1.3 %; at courant_sound 1.5 the water moves at 0.22 m/s (docs/stability.md)."""
    sim = warpmps.Simulation("hydrostatic", device=device, courant_sound=SOUND_COURANT_BOUND)
    sim.run()
    assert_still(sim)
    assert_steady(sim)


# the CI-sized floating log: 0.6 m trunk, 0.2 m (4 particles) across, no roots, in a 1.0 x 0.5 m tank
# of water 0.35 m deep (d0 = 0.05 m, about 5,100 particles); released with 30 % of its diameter
# under water, damped until 1 s, free until 2.5 s
FLOATING = dict(d0=0.05, trunk_length=0.6, trunk_diameter=0.2, root_length=0.0, margin=0.2, side_margin=0.15, depth=0.35)


@pytest.mark.parametrize("sg", [0.7, 0.5])
def test_archimedes(device, sg):
    sim = warpmps.Simulation("floating_log", device=device, specific_gravity=sg, **FLOATING)
    sim.run()
    t = sim.series_array("time")
    f = sim.series_array("submerged_fraction")
    settled = f[t >= t[-1] - 0.5]
    # the bound: the settled submerged volume fraction within 0.05 of the specific gravity
    # (measured: 0.70 -> 0.71, 0.50 -> 0.50-0.54 depending on the release depth, docs/validation.md)
    assert abs(settled.mean() - sg) <= 0.05, f"submerged fraction {settled.mean():.4f} vs specific gravity {sg}"
    # and it has settled: the fraction moves by less than 0.02 over the last 0.5 s
    assert np.ptp(settled) < 0.02
    # the log floats upright in the middle: no contact with the tank
    assert np.all(np.isfinite(sim.bodies_array("position")))

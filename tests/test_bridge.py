"""The bridge scene (issue 4): geometry and inputs of ``bridge``, and a ``bridge_small`` run.

``bridge_small`` (the scene Froude-scaled by 0.4 and shortened, ~8k particles, see
warpmps/scenes/bridge.py) runs for 3.6 s of model time (about 3 minutes on one CPU core): its feeder starts at 0.51 s, the
first logs reach the deck at ~1.0 s and pass under it (as in the paper), later ones are held at
its face from ~2.2 s, and the water upstream rises over the banks. The checks:

- accounting is exact at every output interval: added - removed = change in active particles,
  and the water mass balance is zero;
- before the first log reaches the range upstream of the deck, the discharge at the upstream
  section (x = 0.4 m, at the feeder's upstream side) averages within 5 % of q B, and the Froude number
  there 1.15 +- 0.1 (averages over the samples of that window: a single sample of a slab of
  2 d0 fluctuates by ~10 % with the particles crossing it);
- logs reach the deck, at least one is held there, and the upstream level, averaged over the last
  0.5 s, stands above its mean before the first log arrived.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

import warpmps
from warpmps.config import ConfigError
from warpmps.scenes import bridge

SMALL_DURATION = 3.6


def test_full_bridge_matches_the_paper_scene():
    """The full case as the paper describes it (BRIEF section 7): built, not run."""
    case = warpmps.make_case("bridge")
    setup = warpmps.scenes.build(case, wp.get_device("cpu"))
    a, m = setup.attrs, setup.model
    assert a["channel_length"] == pytest.approx(30.0) and a["width"] == pytest.approx(3.0)
    assert a["depth"] == pytest.approx(1.5) and a["deck_underside"] == pytest.approx(1.7) and a["deck_thickness"] == pytest.approx(0.4)
    assert a["deck_x"] == pytest.approx(20.0) and a["weir_height"] == pytest.approx(0.2) and a["road_start"] == pytest.approx(10.0)
    # q = u h = Fr sqrt(g cos(theta) h) h = 6.6 m^2/s (the paper's value, to its two digits)
    assert a["unit_discharge"] == pytest.approx(6.6, rel=0.01)
    g = case.solver.gravity
    assert g[0] / -g[2] == pytest.approx(0.02, rel=1e-9) and math.hypot(*g) == pytest.approx(9.81)
    n_logs = case.scene.log_count * a["log_particles"]
    assert 200_000 < m.initial_count + n_logs < 300_000, "the paper's scene has about 250,000 particles"
    assert {"fluid", "inflow", "wall", "dummy", "small_wall"} <= m.kinds_present
    assert m.body_count == 28 and len(setup.post_stages) == 3
    # logs: released 1 / 2.86 s apart, cycling through the 4 lateral points that split the width
    t = a["release_time"]
    assert np.allclose(np.diff(t), 1.0 / 2.86)
    y = state_y = setup.state.body_q.numpy()[:, 1]
    assert np.allclose(y[:8], [0.375, 1.125, 1.875, 2.625] * 2, atol=1e-6), state_y


def test_piers_stand_under_the_deck_and_displace_the_water():
    """piers=2 (the paper's outlook): wall particles under the deck at y = W/3 and 2W/3, no water there."""
    d = 0.1
    base = warpmps.scenes.build(warpmps.make_case("bridge_small"), wp.get_device("cpu"))
    piers = warpmps.scenes.build(warpmps.make_case("bridge_small", piers=2), wp.get_device("cpu"))
    a = piers.attrs
    for setup, expect in ((base, False), (piers, True)):
        m, x = setup.model, setup.state.particle_x.numpy()[: setup.model.initial_count]
        kind = m.particle_kind.numpy()[: m.initial_count]
        under = (x[:, 0] > a["deck_x"]) & (x[:, 0] < a["deck_x"] + a["deck_length"]) & (x[:, 2] > 0) & (x[:, 2] < a["deck_underside"])
        inside = (x[:, 1] > 0) & (x[:, 1] < a["width"])
        wall_y = np.unique(np.round(x[under & inside & (kind == 1), 1], 4))
        if not expect:
            assert len(wall_y) == 0, "no piers by default"
            continue
        # one lattice column (pier_width 0.3 m x 0.4 = 1.2 d0 -> 1 column) nearest each centre line W/3, 2W/3
        assert len(wall_y) == 2 and np.allclose(np.sort(wall_y), [a["width"] / 3, 2 * a["width"] / 3], atol=0.5 * d + 1e-6), wall_y
        water_y = np.round(x[under & (kind == 0), 1], 4)
        assert not np.isin(water_y, wall_y).any(), "water where a pier stands"


def test_feeder_jitter_is_seeded_and_bounded():
    def poses(**kw):
        setup = warpmps.scenes.build(warpmps.make_case("bridge_small", log_count=8, **kw), wp.get_device("cpu"))
        return setup.state.body_q.numpy()[:8].astype(np.float64), setup.attrs["width"]

    plain, width = poses()
    a, _ = poses(jitter_position=0.1, jitter_yaw=20.0, seed=3)
    b, _ = poses(jitter_position=0.1, jitter_yaw=20.0, seed=3)
    c, _ = poses(jitter_position=0.1, jitter_yaw=20.0, seed=4)
    assert np.array_equal(a, b) and not np.array_equal(a, c), "the seed fixes the jitter"
    shift = np.abs(a[:, :2] - plain[:, :2])
    middle = np.isin(np.arange(8) % 4, (1, 2))  # the middle lanes: never moved off a wall
    assert np.all(shift[:, 0] <= 0.1 * 0.4 + 1e-6) and np.all(shift[middle, 1] <= 0.1 * 0.4 + 1e-6) and np.any(shift > 0.0), \
        "position jitter within +-jitter_position (x scale 0.4)"
    yaw = 2.0 * np.degrees(np.arctan2(a[:, 5], a[:, 6]))  # rotation about z: q = (0, 0, sin(psi/2), cos(psi/2))
    assert np.all(np.abs(yaw) <= 20.0 + 1e-4) and np.any(np.abs(yaw) > 1.0)
    assert np.allclose(a[:, 3:5], 0.0, atol=1e-7), "yaw only"


def test_released_logs_clear_the_side_walls():
    """Every log's release pose keeps all its particles inside the channel (particle surfaces within
    0 <= y <= width), with and without jitter: the outer lanes of bridge_small are W/8 = 0.15 m from
    a wall, less than a log's half-width with its roots (0.21 m), so the release is moved across."""
    from warpmps.bodies import quat_to_matrix

    for kw in ({}, {"jitter_position": 0.2, "jitter_yaw": 10.0, "seed": 1}):
        setup = warpmps.scenes.build(warpmps.make_case("bridge_small", log_count=8, **kw), wp.get_device("cpu"))
        width = setup.attrs["width"]
        q = setup.state.body_q.numpy()[:8].astype(np.float64)
        for k in range(8):
            rest, d = setup.body_shapes[k]
            y = (rest @ quat_to_matrix(q[k, 3:]).T)[:, 1] + q[k, 1]
            assert (y - 0.5 * d).min() >= -1e-5 and (y + 0.5 * d).max() <= width + 1e-5, (kw, k)
    with pytest.raises(warpmps.ConfigError, match="jitter_yaw"):
        warpmps.scenes.build(warpmps.make_case("bridge_small", log_count=8, jitter_yaw=90.0, seed=0, width=1.0, trunk_length=3.0),
                             wp.get_device("cpu"))


def test_release_width_is_the_rotated_footprint():
    """release_width against the closed form for a rootless log: its particle centres span a
    rectangle a x b (length and width, m) and each particle adds its diameter d, so turned by psi
    about z it spans a |sin psi| + b |cos psi| + d across the channel (exact for the lattice's
    corner particles)."""
    from warpmps.scenes.bridge.build import _log, release_width

    p = warpmps.make_case("bridge_small", root_length=0.0, roots=0).scene
    shape = _log(p)
    a, b = np.ptp(shape.points[:, 0]), np.ptp(shape.points[:, 1])
    d = float(shape.diameters.max())
    psi = np.array([-75.0, -30.0, 0.0, 12.5, 45.0, 90.0])
    exact = a * np.abs(np.sin(np.radians(psi))) + b * np.abs(np.cos(np.radians(psi))) + d
    assert np.allclose(release_width(shape, psi), exact, rtol=0, atol=1e-9)  # float64 rounding only


def test_a_yaw_some_seed_could_not_fit_is_refused_for_every_seed():
    """jitter_yaw is checked over its whole range when the case is made, whatever the seed. Before,
    bridge_small with 3.2 m logs (1.28 m at scale 0.4, in a 1.2 m channel) and jitter_yaw = 60 built
    for the seeds that drew small yaws and failed for the others, so a sweep lost those members
    mid-run. The bound the message gives is accepted, and every seed then builds."""
    import re

    kw = dict(log_count=8, trunk_length=3.2)
    for seed in range(4):
        with pytest.raises(warpmps.ConfigError, match=r"jitter_yaw = 60.0 deg: a log released at yaw -?60 deg is .* wider than the channel") as e:
            warpmps.make_case("bridge_small", jitter_yaw=60.0, seed=seed, **kw)
    bound = float(re.search(r"allowed: jitter_yaw <= ([0-9.]+) deg", str(e.value)).group(1))
    assert 0.0 < bound < 60.0
    for seed in range(4):
        warpmps.scenes.build(warpmps.make_case("bridge_small", jitter_yaw=bound, seed=seed, **kw), wp.get_device("cpu"))


def test_jitter_position_keeps_the_release_between_inflow_and_deck():
    """jitter_position at most min(feeder_x, deck_x - feeder_x) (bridge_small: feeder_x 1, deck_x 6):
    a larger one released logs behind the inflow buffer (x < 0)."""
    warpmps.make_case("bridge_small", jitter_position=1.0)
    with pytest.raises(warpmps.ConfigError, match=r"jitter_position = 1.5 is out of range: allowed \[0, 1"):
        warpmps.make_case("bridge_small", jitter_position=1.5)


def test_a_range_set_by_another_parameter_names_it():
    """deck_x's lower bound is feeder_x: a feeder_x moved past the default deck_x (20 m) is refused
    for deck_x, and the message says the bound is feeder_x's value, so the user sees which one to change."""
    with pytest.raises(warpmps.ConfigError, match=r"deck_x = 20.0 is out of range: allowed \[25, .*\] \(from feeder_x = 25.0 to channel_length"):
        warpmps.make_case("bridge", feeder_x=25.0)
    with pytest.raises(warpmps.ConfigError, match=r"level_offset = 7.0 .* \(at most deck_x = 6.0\)"):
        warpmps.make_case("bridge_small", level_offset=7.0)


def test_piers_that_would_close_the_channel_are_refused():
    """Each pier narrower than the channel, but together as wide or wider, closed it: refused
    naming pier_width and its bound width / piers (bridge: 3 m wide)."""
    warpmps.make_case("bridge", piers=2, pier_width=1.4)
    with pytest.raises(warpmps.ConfigError, match=r"pier_width = 2.9 m with piers = 10: the piers span 29 m .* allowed pier_width < width / piers = 0.3 m"):
        warpmps.make_case("bridge", piers=10, pier_width=2.9)


def test_bridge_stage_list_has_the_emitters_and_hydrostatic_has_none():
    sim = warpmps.Simulation("bridge_small", device="cpu")
    assert sim.stages[-3:] == ["inflow", "outflow", "feeder"]
    assert {"contact", "rigid_sum", "body_pressure"} <= set(sim.stages)
    sim = warpmps.Simulation("bridge_small", device="cpu", log_count=0)
    assert "feeder" not in sim.stages and "contact" not in sim.stages, "no logs: no feeder, no rigid stages"
    hs = warpmps.Simulation("hydrostatic", device="cpu")
    assert not {"inflow", "outflow", "feeder"} & set(hs.stages)


@pytest.mark.parametrize("case,key,value", [("bridge", "deck_clearance", 1.4), ("bridge", "feeder_rate", 0.0), ("bridge_small", "d0", 0.25),
                                            ("bridge", "log_count", -1), ("bridge", "slope", 0.9), ("bridge", "deck_x", 29.5),
                                            ("bridge", "capacity_factor", 0.5), ("bridge", "d0", 0.0)])
def test_bad_bridge_input_is_rejected_before_any_work(case, key, value):
    with pytest.raises(ConfigError, match=key):
        warpmps.make_case(case, {key: value})


@pytest.fixture(scope="module", params=["cpu", pytest.param("cuda:0", marks=pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA"))],
                ids=["cpu", "cuda"])
def small_run(request):
    sim = warpmps.Simulation("bridge_small", device=request.param)
    sim.run(SMALL_DURATION)
    return sim


def test_bridge_small_accounting_is_exact(small_run):
    sim = small_run
    added, removed, active = (sim.series_array(k) for k in ("particles_added", "particles_removed", "particles_active"))
    assert added[-1] > 1000 and removed[-1] > 100, "inflow and outflow both worked"
    np.testing.assert_array_equal(added - removed, active - active[0])  # exact: integers
    np.testing.assert_array_equal(sim.series_array("mass_balance"), 0.0)
    assert active[-1] == sim.particle_count, "after compaction every slot is an active particle"


def _before_logs(sim):
    t = sim.series_array("time")
    logs = sim.series_array("logs_in_range")
    first = t[np.argmax(logs > 0)] if np.any(logs > 0) else t[-1]
    return t, (t >= 0.05) & (t < first), first


def test_bridge_small_inflow_discharge_and_froude(small_run):
    sim = small_run
    t, pre, first = _before_logs(sim)
    assert pre.sum() >= 3, f"need samples before the first log arrives (at {first} s)"
    q_target = sim.attrs["discharge"]
    q = sim.series_array("discharge")[pre].mean()
    fr = sim.series_array("froude")[pre].mean()
    assert abs(q / q_target - 1.0) <= 0.05, f"discharge {q:.3f} m^3/s vs q B = {q_target:.3f}"
    assert abs(fr - 1.15) <= 0.1, f"Froude number {fr:.3f}"


def test_bridge_small_logs_jam_and_raise_the_upstream_level(small_run):
    sim = small_run
    t, pre, first = _before_logs(sim)
    assert np.any(sim.series_array("logs_in_range") > 0), "logs reached the range upstream of the deck"
    fates = sim.fates()
    assert "held at the bridge" in fates, fates
    level = sim.series_array("level_upstream")
    before = level[pre].mean()
    after = level[t >= t[-1] - 0.5].mean()
    # the jam raises the water upstream of the deck; the margin (a quarter of d0) is above the
    # level's sampling noise before the jam (std of the pre-jam samples, printed on failure)
    assert after > before + 0.025, f"upstream level {after:.3f} m vs {before:.3f} m before the jam (std {level[pre].std():.3f})"
    assert np.all(np.isfinite(sim.series_array("deck_force")))
    assert np.max(np.abs(sim.series_array("deck_force_logs"))) > 0.0, "logs pushed on the deck"


def test_bridge_small_run_file_has_the_named_outputs(small_run, tmp_path):
    import h5py

    path = tmp_path / "bridge_small.h5"
    small_run.write(path, checkpoint=False)
    with h5py.File(path, "r") as f:
        for name in ("level_upstream", "level_downstream", "discharge", "projected_area_ratio", "logs_in_range", "deck_force",
                     "particles_added", "particles_removed", "particles_active"):
            assert name in f["series"], name
        assert f["series/deck_force"].shape[1] == 3 and f["series/deck_force"].attrs["units"] == "N"
        assert f["series/level_upstream"].attrs["units"] == "m"
        fates = [s.decode() for s in f["bodies/fate"][...]]
        assert len(fates) == small_run.model.body_count and set(fates) <= set(bridge.FATES)
        assert f["bodies/position"].shape[1:] == (small_run.model.body_count, 3)
        assert f["bodies/orientation"].shape[1:] == (small_run.model.body_count, 4)

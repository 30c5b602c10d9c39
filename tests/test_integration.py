"""Time integration: the predictor (gravity with its ramp, viscous acceleration) and the corrector
(pressure acceleration), point-wise formulas checked against tests/support/reference.py with
RTOL_POINT of their scale, inactive slots copied through; commit (the new state copied over the old
one unless the guard tripped: exact) and the clock (step, time, a zero step, a step clipped at the
output time, the trip record).

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import terms
from warpmps.config import SolverConfig

from support import reference as ref
from support import SENTINEL, assert_close, f32, sentinel_vec3
from support.clouds import C, NO_TRIP, RTOL_POINT, assert_passthrough, make_cloud, padded, setup


@pytest.mark.parametrize("t", [0.03, 0.2], ids=["ramp", "full_gravity"])
def test_predictor(device, t):
    cfg = SolverConfig(sound_speed=C, gravity=(1.0, -2.0, -9.81), gravity_ramp=0.1)
    dt = 2.0e-3
    cloud = make_cloud(81, shape=(5, 5, 5), all_move=True)
    s = setup(cloud, device, cfg)
    rng = np.random.default_rng(8)
    a_visc = f32(rng.normal(0.0, 3.0, (s.n, 3)))
    vec = lambda a, fill: wp.array(padded(a, s.cap, fill), dtype=wp.vec3, device=device)  # noqa: E731
    xs, vs = sentinel_vec3(s.cap, device), sentinel_vec3(s.cap, device)
    v_in = vec(cloud.v, 50.0)
    terms.launch_predictor(s.model, s.state.particle_count, wp.array([dt], dtype=float, device=device),
                         wp.array([t], dtype=wp.float64, device=device), s.x, v_in, vec(a_visc, 50.0), xs, vs)
    wx, wv, sx, sv = ref.predictor(cloud.x, cloud.v, cloud.kind, a_visc, dt=dt, t=t, gravity=cfg.gravity, ramp=cfg.gravity_ramp)
    assert_close(vs.numpy()[: s.n], wv, sv, RTOL_POINT, "predictor v*", cloud.kind)
    assert_close(xs.numpy()[: s.n], wx, sx, RTOL_POINT, "predictor x*", cloud.kind)
    assert_passthrough(xs, s.x, s.n, "predictor x*")
    assert_passthrough(vs, v_in, s.n, "predictor v*")


def test_corrector(device):
    dt = 2.0e-3
    cloud = make_cloud(91, shape=(5, 5, 5), all_move=True)
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    rng = np.random.default_rng(9)
    a_p = f32(rng.normal(0.0, 30.0, (s.n, 3)))
    vec = lambda a, fill: wp.array(padded(a, s.cap, fill), dtype=wp.vec3, device=device)  # noqa: E731
    xn, vn = sentinel_vec3(s.cap, device), sentinel_vec3(s.cap, device)
    v_in = vec(cloud.v, 50.0)
    terms.launch_corrector(s.model, s.state.particle_count, wp.array([dt], dtype=float, device=device), s.x, v_in,
                         vec(a_p, 50.0), xn, vn)
    wx, wv, sx, sv = ref.corrector(cloud.x, cloud.v, cloud.kind, a_p, dt=dt)
    assert_close(vn.numpy()[: s.n], wv, sv, RTOL_POINT, "corrector v", cloud.kind)
    assert_close(xn.numpy()[: s.n], wx, sx, RTOL_POINT, "corrector x", cloud.kind)
    assert_passthrough(xn, s.x, s.n, "corrector x")
    assert_passthrough(vn, v_in, s.n, "corrector v")


@pytest.mark.parametrize("tripped", [False, True])
def test_commit_and_clock(device, tripped):
    """commit copies the new state over the old one unless the guard tripped; the clock then advances."""
    cloud = make_cloud(101, shape=(4, 4, 4))
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    rng = np.random.default_rng(10)
    vec = lambda a: wp.array(a.astype(np.float32), dtype=wp.vec3, device=device)  # noqa: E731
    sca = lambda a: wp.array(a.astype(np.float32), dtype=float, device=device)  # noqa: E731
    new = [rng.normal(size=(s.cap, 3)), rng.normal(size=(s.cap, 3)), rng.normal(size=s.cap), rng.normal(size=s.cap)]
    old = [np.full((s.cap, 3), SENTINEL), np.full((s.cap, 3), SENTINEL), np.full(s.cap, SENTINEL), np.full(s.cap, SENTINEL)]
    new_w = [vec(new[0]), vec(new[1]), sca(new[2]), sca(new[3])]
    old_w = [vec(old[0]), vec(old[1]), sca(old[2]), sca(old[3])]
    key = wp.array([5 if tripped else NO_TRIP], dtype=wp.int32, device=device)
    terms.launch_commit(s.model, s.state.particle_count, key, *new_w, *old_w)
    for name, o, nw in zip(("x", "v", "n", "p"), old_w, new):
        got = o.numpy()
        if tripped:
            assert np.all(got == SENTINEL), f"commit after a trip changed {name}"
        else:
            np.testing.assert_array_equal(got[: s.n], nw[: s.n].astype(np.float32), err_msg=f"commit {name}")
            assert np.all(got[s.n:] == SENTINEL), f"commit wrote inactive slots of {name}"
    time = wp.array([0.125], dtype=wp.float64, device=device)
    step = wp.array([7], dtype=wp.int32, device=device)
    t_end = wp.array([1.0], dtype=wp.float64, device=device)
    x_new = wp.array(np.arange(3 * s.cap, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    v_new = wp.array(-np.arange(3 * s.cap, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    trip_xv = wp.zeros(2, dtype=wp.vec3, device=device)
    trip_dt = wp.zeros(1, dtype=float, device=device)
    clock = lambda dt, te: terms.launch_advance_clock(s.model, key, wp.array(dt, dtype=float, device=device), te, x_new, v_new,  # noqa: E731
                                                    time, step, trip_xv, trip_dt)
    clock([2.5e-3, 2.5e-3], t_end)
    if tripped:  # the step that tripped records the tripping slot's new x, v and its dt
        slot = int(key.numpy()[0]) % (1 << 28)
        np.testing.assert_array_equal(trip_xv.numpy(), np.stack([x_new.numpy()[slot], v_new.numpy()[slot]]))
        assert float(trip_dt.numpy()[0]) == float(np.float32(2.5e-3))
    assert int(step.numpy()[0]) == (7 if tripped else 8)
    assert float(time.numpy()[0]) == (0.125 if tripped else 0.125 + float(np.float32(2.5e-3)))
    # a zero step does not advance the clock
    clock([0.0, 2.5e-3], t_end)
    assert int(step.numpy()[0]) == (7 if tripped else 8)
    # a step clipped at the output time (dt[0] < dt[1]) lands on it exactly
    t_out = wp.array([0.1285], dtype=wp.float64, device=device)
    clock([1.0e-3, 2.5e-3], t_out)
    if not tripped:
        assert float(time.numpy()[0]) == 0.1285 and int(step.numpy()[0]) == 9

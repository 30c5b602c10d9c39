"""The particle collision kernel (terms.launch_collision: pairs closer than alpha d_ij, restitution e)
against tests/support/reference.py: new velocities and positions within RTOL_SUM of their scale,
inactive slots copied through.

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warpmps import terms
from warpmps.config import SolverConfig

from support import reference as ref
from support import assert_close, make_grid, sentinel_vec3
from support.clouds import C, RTOL_SUM, assert_passthrough, make_cloud, setup


def test_collision(device):
    alpha, e, dt = 0.8, 0.2, 2.0e-3
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(71, thresholds=lambda c: [alpha * 0.5 * (c.d[:, None] + c.d[None, :])])
    s = setup(cloud, device, cfg)
    vel = np.zeros((s.cap, 3), np.float32)
    vel[: s.n] = cloud.v
    vel[s.n:] = 50.0
    x_out, v_out = sentinel_vec3(s.cap, device), sentinel_vec3(s.cap, device)
    dtw = wp.array([dt], dtype=float, device=device)
    vel_w = wp.array(vel, dtype=wp.vec3, device=device)
    terms.launch_collision(s.model, s.grid, s.state.particle_count, alpha, e, dtw, s.x, vel_w, x_out, v_out)
    xw, vw, sx, sv = ref.collision(cloud.x, cloud.v, cloud.d, cloud.kind, cloud.rho, body=cloud.body, alpha=alpha, restitution=e, dt=dt)
    changed = np.abs(vw - cloud.v).max(1) > 0
    assert np.count_nonzero(changed) >= 10
    assert_close(v_out.numpy()[: s.n], vw, sv, RTOL_SUM, "collision v", cloud.kind)
    assert_close(x_out.numpy()[: s.n], xw, sx, RTOL_SUM, "collision x", cloud.kind)
    assert_passthrough(x_out, s.x, s.n, "collision x")
    assert_passthrough(v_out, vel_w, s.n, "collision v")

    # the step queries the grid of x(t), built before the predictor moved the particles: a grid on
    # positions up to two cell sizes from these (so that the cells around a particle need not hold
    # its partners), queried with the radius widened by their largest distance (terms/collision.py),
    # finds the same partners; without the widening it misses some
    rng = np.random.default_rng(5)
    shift = rng.normal(size=(s.cap, 3))
    cell = max(s.model.params.query_radius, s.model.params.lap_query_radius)
    shift *= (2.0 * cell * rng.uniform(0.2, 1.0, s.cap) / np.linalg.norm(shift, axis=1))[:, None]
    x_old = wp.array((s.x.numpy() + shift).astype(np.float32), dtype=wp.vec3, device=device)
    old_grid = make_grid(s.model, x_old)
    for widen in (True, False):
        x2, v2 = sentinel_vec3(s.cap, device), sentinel_vec3(s.cap, device)
        terms.launch_collision(s.model, old_grid, s.state.particle_count, alpha, e, dtw, s.x, vel_w, x2, v2, x_grid=x_old if widen else None)
        if widen:
            assert_close(v2.numpy()[: s.n], vw, sv, RTOL_SUM, "collision v, grid of moved positions", cloud.kind)
            assert_close(x2.numpy()[: s.n], xw, sx, RTOL_SUM, "collision x, grid of moved positions", cloud.kind)
        else:
            assert not np.allclose(v2.numpy()[: s.n], vw, rtol=0, atol=1e-6), "the case must need the widening"

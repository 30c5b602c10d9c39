"""The pressure-gradient acceleration (terms.launch_pressure_gradient: standard, symmetric and
conservative forms, with and without the alpha rho c d0 term q_ij) against tests/support/reference.py,
through grid, list and list overflow (neighbour sums: RTOL_SUM of the per-particle scale).

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import terms
from warpmps.config import SolverConfig

from support import reference as ref
from support import assert_close, assert_untouched, f32, sentinel_vec3
from support.clouds import C, D0, RTOL_SUM, filled_list, make_cloud, padded, random_pressure, setup


@pytest.mark.parametrize("list_size", [0, 1024, 6], ids=["grid", "list", "list_overflow"])
@pytest.mark.parametrize("alpha", [0.0, 0.05])
@pytest.mark.parametrize("mode", [0, 1, 2], ids=["standard", "symmetric", "conservative"])
def test_pressure_gradient(device, mode, alpha, list_size):
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(51, thresholds=lambda c: [cfg.re_ratio * c.d[:, None]])
    s = setup(cloud, device, cfg)
    rng = np.random.default_rng(7)
    p = random_pressure(cloud, rng)
    if mode == 0:
        p_hat = f32(ref.pressure_min(cloud.x, cloud.d, cloud.kind, p, cfg.re_ratio, body=cloud.body))
        p_hat[cloud.kind == "dummy"] = 0.0
    else:
        p_hat = f32(rng.uniform(-1e4, 1e4, s.n))  # unused by the symmetric forms
    arcd = alpha * cfg.rho0 * C * D0
    vel = np.zeros((s.cap, 3), np.float32)
    vel[: s.n] = cloud.v
    vel[s.n:] = 50.0
    args = dict(x=s.x, v=wp.array(vel, dtype=wp.vec3, device=device),
                p=wp.array(padded(p, s.cap, 1e7), dtype=float, device=device),
                p_min=wp.array(padded(p_hat, s.cap, -1e7), dtype=float, device=device))
    a_out = sentinel_vec3(s.cap, device)
    terms.launch_pressure_gradient(s.model, s.grid, s.state.particle_count, mode, arcd, args["x"], args["v"], args["p"], args["p_min"], a_out,
                                 filled_list(s, device, list_size))
    n0, n0_grad, _ = ref.lattice_sums(cfg.re_ratio, cfg.re_lap_ratio)
    want, scale = ref.pressure_gradient(cloud.x, cloud.v, cloud.d, cloud.kind, cloud.rho, p, p_hat, body=cloud.body, mode=mode, alpha_rho_c_d=arcd, d0=D0,
                                        re_ratio=cfg.re_ratio, n0=n0, n0_grad=n0_grad)
    pushed = np.isin(cloud.kind, ("fluid", "rigid"))  # small particles are in no MPS sum
    fluid = cloud.kind == "fluid"  # rigid particles feel water only (and here some have none near)
    assert np.all(np.linalg.norm(want[fluid], axis=1) > 0) and np.all(want[~pushed] == 0)
    assert np.count_nonzero(np.linalg.norm(want[cloud.kind == "rigid"], axis=1) > 0) >= 5
    if alpha > 0:  # q_ij changes the answer
        base, _ = ref.pressure_gradient(cloud.x, cloud.v, cloud.d, cloud.kind, cloud.rho, p, p_hat, body=cloud.body, mode=mode, alpha_rho_c_d=0.0, d0=D0,
                                        re_ratio=cfg.re_ratio, n0=n0, n0_grad=n0_grad)
        assert np.max(np.abs(base - want).max(1) / np.maximum(scale, 1e-30)) > 1e-2
    assert_close(a_out.numpy()[: s.n], want, scale, RTOL_SUM, f"pressure_gradient mode={mode} alpha={alpha}", cloud.kind)
    assert_untouched(a_out, s.n, "pressure_gradient")

"""The viscous acceleration (terms.launch_viscosity, the Laplacian model at re_lap) against
tests/support/reference.py, through grid, list and list overflow (neighbour sums: RTOL_SUM of the
per-particle scale).

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import terms
from warpmps.config import SolverConfig

from support import reference as ref
from support import assert_close, assert_untouched, sentinel_vec3
from support.clouds import C, RTOL_SUM, filled_list, make_cloud, setup


@pytest.mark.parametrize("list_size", [0, 1024, 6], ids=["grid", "list", "list_overflow"])
def test_viscosity(device, list_size):
    cfg = SolverConfig(sound_speed=C, nu=1.0e-3, re_ratio=2.1, re_lap_ratio=3.1)
    cloud = make_cloud(61, thresholds=lambda c: [cfg.re_lap_ratio * c.d[:, None]])
    s = setup(cloud, device, cfg)
    vel = np.zeros((s.cap, 3), np.float32)
    vel[: s.n] = cloud.v
    vel[s.n:] = 50.0
    a_out = sentinel_vec3(s.cap, device)
    terms.launch_viscosity(s.model, s.grid, s.state.particle_count, s.x, wp.array(vel, dtype=wp.vec3, device=device), a_out,
                         filled_list(s, device, list_size))
    lap_norm = ref.lattice_sums(cfg.re_ratio, cfg.re_lap_ratio)[2]
    want, scale = ref.viscosity(cloud.x, cloud.v, cloud.d, cloud.kind, body=cloud.body, nu=cfg.nu, re_lap_ratio=cfg.re_lap_ratio, lap_norm=lap_norm)
    fluid = cloud.kind == "fluid"  # rigid particles feel water only (and here some have none near)
    assert np.all(np.linalg.norm(want[fluid], axis=1) > 0)
    assert_close(a_out.numpy()[: s.n], want, scale, RTOL_SUM, "viscosity", cloud.kind)
    assert_untouched(a_out, s.n, "viscosity")

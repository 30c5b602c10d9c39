"""Pressure: the equation of state (terms.launch_pressure; linear and Tait, with and without tension; a
point-wise formula, checked with RTOL_POINT of its scale) and p_hat, the neighbourhood pressure minimum
(terms.launch_pressure_min through grid, list and list overflow; exact, a minimum of float32 values),
against tests/support/reference.py.

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import terms
from warpmps.config import SolverConfig

from support import reference as ref
from support import assert_close, assert_untouched, f32
from support.clouds import C, RTOL_POINT, filled_list, make_cloud, padded, random_pressure, sentinel_scalar, setup


@pytest.mark.parametrize("eos", ["linear", "tait"])
@pytest.mark.parametrize("allow_tension", [False, True])
def test_pressure_eos(device, eos, allow_tension):
    cfg = SolverConfig(sound_speed=C, eos=eos, tait_gamma=6.5, allow_tension=allow_tension, beta=0.95)
    cloud = make_cloud(31, shape=(6, 6, 4))
    s = setup(cloud, device, cfg)
    n0 = ref.lattice_sums(cfg.re_ratio, cfg.re_lap_ratio)[0]
    rng = np.random.default_rng(5)
    n = n0 * rng.uniform(0.88, 1.12, s.n)
    n = f32(np.where(np.abs(n - cfg.beta * n0) < 1e-4 * n0, n + 3e-4 * n0, n))  # clear of the free-surface cut
    live = cloud.kind != "dummy"
    assert np.any(live & (n < cfg.beta * n0)) and np.any(live & (n >= cfg.beta * n0) & (n < n0)) and np.any(live & (n > n0))
    nw = wp.array(padded(n, s.cap, 2 * n0), dtype=float, device=device)
    p_out = sentinel_scalar(s.cap, device)
    terms.launch_pressure(s.model, s.state.particle_count, nw, p_out)
    want, scale = ref.eos_pressure(n, cloud.kind, n0=n0, rho0=cfg.rho0, c=C, eos=eos, gamma=cfg.tait_gamma, beta=cfg.beta,
                                   allow_tension=allow_tension)
    assert np.any(want > 0) and (np.any(want < 0) == allow_tension)
    assert_close(p_out.numpy()[: s.n], want, scale, RTOL_POINT, f"pressure_eos {eos} tension={allow_tension}", cloud.kind)
    assert_untouched(p_out, s.n, "pressure_eos")


@pytest.mark.parametrize("list_size", [0, 1024, 6], ids=["grid", "list", "list_overflow"])
def test_pressure_min(device, list_size):
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(41, thresholds=lambda c: [cfg.re_ratio * c.d[:, None]])
    s = setup(cloud, device, cfg)
    p = random_pressure(cloud, np.random.default_rng(6))
    pw = wp.array(padded(p, s.cap, -1e6), dtype=float, device=device)  # inactive slots: lowest of all
    out = sentinel_scalar(s.cap, device)
    terms.launch_pressure_min(s.model, s.grid, s.state.particle_count, s.x, pw, out, filled_list(s, device, list_size))
    want = ref.pressure_min(cloud.x, cloud.d, cloud.kind, p, cfg.re_ratio, body=cloud.body)
    live = cloud.kind != "dummy"
    assert np.count_nonzero(want[live] < p[live]) > s.n // 4
    got = out.numpy()[: s.n].astype(np.float64)
    bad = np.nonzero(live & (got != want))[0]  # a minimum of float32 values is exact
    assert len(bad) == 0, f"pressure_min off at {bad[:8]}: kernel {got[bad[:8]]}, reference {want[bad[:8]]}"
    assert_untouched(out, s.n, "pressure_min")

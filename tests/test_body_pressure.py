"""Body pressure (terms.launch_body_pressure): a rigid particle's pressure as the weighted mean of the
water pressures in range, against tests/support/reference.py (a weighted mean of few float32 terms:
1e-5 of the largest pressure in range); non-body particles and inactive slots are not written.

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from warpmps import terms
from warpmps.config import SolverConfig

from support import reference as ref
from support import SENTINEL, assert_untouched
from support.clouds import C, make_cloud, padded, random_pressure, setup


def test_body_pressure(device):
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(131, thresholds=lambda c: [cfg.re_ratio * c.d[:, None]])
    s = setup(cloud, device, cfg)
    p = random_pressure(cloud, np.random.default_rng(9))
    pw = wp.array(padded(p, s.cap, SENTINEL), dtype=float, device=device)
    terms.launch_body_pressure(s.model, s.grid, s.state.particle_count, s.x, pw)
    want, scale = ref.body_pressure(cloud.x, cloud.d, cloud.kind, p, cfg.re_ratio)
    rigid = cloud.kind == "rigid"
    assert np.count_nonzero(want[rigid] != 0) >= 5  # some rigid particles have water in range
    got = pw.numpy()[: s.n].astype(np.float64)
    assert np.array_equal(got[~rigid], p[~rigid].astype(np.float32))  # only body particles are written
    # a weighted mean of float32 values: 1e-5 of the largest pressure in range (few terms)
    assert np.all(np.abs(got[rigid] - want[rigid]) <= 1e-5 * np.maximum(scale[rigid], 1e-30))
    assert_untouched(pw, s.n, "body_pressure")

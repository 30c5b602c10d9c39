"""The lattice constants n0, n0_grad and lap_norm (warpmps.model.lattice_constants): against the
direct sums over the cubic lattice of tests/support/reference.py and hand-counted shells (float64 on
both sides: rtol 1e-12), and as the model carries them into the kernels' float32 constants (rtol 1e-6).

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from warpmps.config import SolverConfig
from warpmps.model import lattice_constants

from support import reference as ref
from support.clouds import C, make_cloud, setup


def test_lattice_constants(device):
    # direct sum over the cubic lattice, for several radii
    for re, re_lap in [(2.1, 2.1), (2.1, 3.1), (3.1, 2.1), (1.5, 4.0)]:
        got = lattice_constants(re, re_lap)
        want = ref.lattice_sums(re, re_lap)
        np.testing.assert_allclose(got, want, rtol=1e-12, err_msg=f"re={re}, re_lap={re_lap}")
    # re = 2.1: neighbours at 1 (6), sqrt 2 (12), sqrt 3 (8), 2 (6); sqrt 5 > 2.1
    shells = [(1.0, 6), (math.sqrt(2.0), 12), (math.sqrt(3.0), 8), (2.0, 6)]
    n0 = sum(c * (2.1 / r - 1.0) for r, c in shells)
    n0_grad = sum(c * 2.1 / r for r, c in shells)
    lap = sum(c * r * r * (2.1 / r - 1.0) for r, c in shells)
    assert abs(n0 - 14.4185) < 1e-4
    np.testing.assert_allclose(lattice_constants(2.1, 2.1), (n0, n0_grad, lap), rtol=1e-12)
    np.testing.assert_allclose(ref.lattice_sums(2.1, 2.1), (n0, n0_grad, lap), rtol=1e-12)
    # the model carries them into the kernels' constants (float32 struct)
    cloud = make_cloud(0, shape=(2, 2, 2))
    s = setup(cloud, device, SolverConfig(sound_speed=C), spare=0)
    assert s.model.n0 == pytest.approx(n0, rel=1e-12)
    np.testing.assert_allclose([s.model.params.n0, s.model.params.n0_grad, s.model.params.lap_norm], [n0, n0_grad, lap], rtol=1e-6)

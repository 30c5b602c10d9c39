"""Number density (eq. 7/8, terms.launch_number_density) against tests/support/reference.py:
hand-computed pair values (rtol 1e-5: a few float32 terms) and mixed clouds at two radii, through the
grid, the neighbour list and the list's overflow fallback (neighbour sums: RTOL_SUM of the per-particle
scale).

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from warpmps import terms
from warpmps.config import SolverConfig

from support import reference as ref
from support import assert_close, assert_untouched, f32
from support.clouds import C, CENTRE, Cloud, RTOL_SUM, filled_list, make_cloud, sentinel_scalar, setup


def test_number_density_pair_values(device):
    """Hand-computed eq. 7/8 values: two unequal fluid particles, a dummy, a small particle, a far rigid one."""
    a = CENTRE
    x = np.array([a, a + [0.12, 0, 0], a + [-0.15, 0, 0], a + [0.12, 0.05, 0], a + [0, 0, -0.3]])
    kind = ["fluid", "fluid", "dummy", "small_rigid", "rigid"]
    d = np.array([0.1, 0.07, 0.1, 0.029, 0.13])
    cloud = Cloud(f32(x), np.array(kind), f32(d), f32([1000, 1000, 1000, 700, 700]), np.zeros((5, 3)))
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    assert ref.weight(0.12, 0.21) == pytest.approx(0.75) and ref.weight(0.12, 0.147) == pytest.approx(0.225)
    assert ref.weight(0.15, 0.21) == pytest.approx(0.4) and ref.weight(0.25, 0.21) == 0.0
    va, vb = 0.1**3, 0.07**3
    want = np.array([
        (vb * 0.75 + va * 0.225) / (2 * va) + 0.4,  # B (eq. 8, unequal sizes) + dummy at r = 0.15; small particle unseen
        (va * 0.225 + vb * 0.75) / (2 * vb),  # A only (dummy at 0.27 > 0.21, small particle unseen)
        0.0,  # dummy: n = 0
        0.0,  # small particle: no MPS sums (contact only)
        0.0,  # rigid particle: nobody within 0.273 m
    ])
    n_out = sentinel_scalar(s.cap, device)
    terms.launch_number_density(s.model, s.grid, s.state.particle_count, s.x, n_out)
    got = n_out.numpy()
    np.testing.assert_allclose(got[:5], want, rtol=1e-5, atol=0)  # a few float32 terms
    np.testing.assert_allclose(ref.number_density(cloud.x, cloud.d, cloud.kind, 2.1)[0], want, rtol=1e-6)
    assert_untouched(n_out, 5, "number_density")


@pytest.mark.parametrize("list_size", [0, 1024, 6], ids=["grid", "list", "list_overflow"])
@pytest.mark.parametrize("re_ratio", [2.1, 3.0])
def test_number_density(device, re_ratio, list_size):
    cloud = make_cloud(21, thresholds=lambda c: [re_ratio * c.d[:, None]])
    s = setup(cloud, device, SolverConfig(sound_speed=C, re_ratio=re_ratio))
    n_out = sentinel_scalar(s.cap, device)
    terms.launch_number_density(s.model, s.grid, s.state.particle_count, s.x, n_out, filled_list(s, device, list_size))
    want, scale = ref.number_density(cloud.x, cloud.d, cloud.kind, re_ratio, body=cloud.body)
    assert np.count_nonzero(want) > s.n // 2 and np.all(want[cloud.kind == "dummy"] == 0)
    # a body's own particles count in its density: without the body ids some rigid particles differ
    no_body, _ = ref.number_density(cloud.x, cloud.d, cloud.kind, re_ratio, body=None)
    assert np.max(np.abs(no_body - want) / np.maximum(scale, 1e-30)) > 1e-2
    assert_close(n_out.numpy()[: s.n], want, scale, RTOL_SUM, f"number_density re_ratio={re_ratio}", cloud.kind)
    assert_untouched(n_out, s.n, "number_density")

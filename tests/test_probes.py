"""Pressure probes (kernels/probes.py, ops.launch_probe_pressure) against a brute-force float64
Shepard average over the water particles, with both weights: eq. 7's within r_e and the Wendland
C2 sensor weight. Clouds, BAND and the inactive slots: tests/support/clouds.py. The probe's value
is a ratio of two neighbour sums of positive weights, so it is checked to RTOL_SUM of the largest
|p| among the particles it averages (the scale of either sum divided by the weights' sum)."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import ops
from warpmps.config import SolverConfig

from support import f32
from support.clouds import C, CENTRE, D0, RTOL_SUM, make_cloud, padded, random_pressure, setup

RE_RATIO = 2.1  # SolverConfig's default r_e / d


def reference_probe(points, x, d, kind, p, radius):
    """Shepard average of p over fluid particles: W = r_e/r - 1 (r < r_e = 2.1 d_j) or Wendland C2."""
    out, scale = [], []
    for xk in points:
        r = np.linalg.norm(x - xk, axis=1)
        if radius > 0:
            q = r / radius
            w = np.where(q < 1, (1 - q) ** 4 * (1 + 4 * q), 0.0)
        else:
            re = RE_RATIO * d
            w = np.where((r < re) & (r > 0), re / np.maximum(r, 1e-300) - 1, 0.0)
        w = np.where(kind == "fluid", w, 0.0)
        out.append((w * p).sum() / w.sum())
        scale.append(np.abs(p[w > 0]).max())
    return np.array(out), np.array(scale)


def clear_points(cloud, rng, n, radius):
    """n probe points inside the cloud, none within BAND of a cut-off (or on a particle, for eq. 7)."""
    pts = []
    while len(pts) < n:
        xk = f32(CENTRE + rng.uniform(-0.8 * D0, 0.8 * D0, 3))
        r = np.linalg.norm(cloud.x - xk, axis=1)
        cut = np.full_like(r, radius) if radius > 0 else RE_RATIO * cloud.d
        if np.all(np.abs(r - cut) > 1e-6 + 1e-6 * cut) and r.min() > 1e-3:
            pts.append(xk)
    return np.array(pts)


@pytest.mark.parametrize("radius", [0.0, 0.25], ids=["mps_weight", "wendland"])
def test_probe_pressure(device, radius):
    cloud = make_cloud(31)
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    rng = np.random.default_rng(5)
    p = random_pressure(cloud, rng)
    pts = clear_points(cloud, rng, 6, radius)
    want, scale = reference_probe(pts, cloud.x, cloud.d, cloud.kind, p, radius)
    p_dev = wp.array(padded(p, s.cap, 1e9), dtype=float, device=device)  # inactive slots: huge pressures
    probe_x = wp.array(pts, dtype=wp.vec3, device=device)
    total = wp.zeros(len(pts), dtype=float, device=device)
    weight = wp.zeros(len(pts), dtype=float, device=device)
    dt = wp.array([2.5e-4], dtype=float, device=device)
    for _ in range(2):  # two steps accumulate dt p and dt
        ops.launch_probe_pressure(s.model, s.grid, s.state.particle_count, probe_x, dt, s.x, p_dev, total, weight, radius=radius)
    np.testing.assert_allclose(weight.numpy(), 5e-4, rtol=1e-6)  # two float32 additions of 2.5e-4
    got = total.numpy() / weight.numpy()
    assert np.all(np.abs(got - want) <= RTOL_SUM * scale), f"probes {got} vs {want} (scale {scale})"
    # the two weights differ by far more than the tolerance on these clouds (the test tells them apart)
    other, _ = reference_probe(pts, cloud.x, cloud.d, cloud.kind, p, 0.25 if radius == 0 else 0.0)
    assert np.max(np.abs(other - want) / scale) > 1e-2
    # a step of dt = 0 adds nothing
    dt.assign(wp.array([0.0], dtype=float, device=device))
    ops.launch_probe_pressure(s.model, s.grid, s.state.particle_count, probe_x, dt, s.x, p_dev, total, weight, radius=radius)
    np.testing.assert_array_equal(weight.numpy(), np.float32(5e-4))


def test_wendland_probe_on_a_particle_is_finite(device):
    """A probe exactly on a particle: the Wendland weight is 1 there (eq. 7's would be infinite)."""
    cloud = make_cloud(32)
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    p = random_pressure(cloud, np.random.default_rng(6))
    i = int(np.nonzero(cloud.kind == "fluid")[0][0])
    pts = cloud.x[i:i + 1]
    want, scale = reference_probe(pts, cloud.x, cloud.d, cloud.kind, p, 0.25)
    probe_x = wp.array(pts, dtype=wp.vec3, device=device)
    total = wp.zeros(1, dtype=float, device=device)
    weight = wp.zeros(1, dtype=float, device=device)
    dt = wp.array([1.0], dtype=float, device=device)
    ops.launch_probe_pressure(s.model, s.grid, s.state.particle_count, probe_x, dt, s.x,
                              wp.array(padded(p, s.cap, 1e9), dtype=float, device=device), total, weight, radius=0.25)
    assert np.isfinite(total.numpy()[0]) and abs(total.numpy()[0] - want[0]) <= RTOL_SUM * scale[0]


def test_probe_radius_must_be_positive():
    from warpmps.config import ConfigError
    from warpmps.diagnostics import ProbePressure
    with pytest.raises(ConfigError, match="radius"):
        ProbePressure([(0, 0, 0)], [0.1], radius=0.0)

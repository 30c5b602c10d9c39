"""Pressure probes (kernels/probes.py, ops.launch_probe_pressure) against a brute-force float64
Shepard average over the water particles, with both weights: eq. 7's within r_e and the Wendland
C2 sensor weight of radius R. Clouds and the inactive slots: tests/support/clouds.py. A probe's
value is a ratio of two neighbour sums of positive weights, so it is checked to RTOL_SUM of the
largest |p| among the particles it averages (the scale of either sum over the weights' sum).
Both weights are continuous (zero) at their cut-off, so no cut-off band needs keeping clear; a
probe sits at least 1e-3 m from every particle (eq. 7's weight is 0 at r = 0 and steep near it).

The sensor is tested where its radius exceeds the grid's query radius, on a grid of cells much
smaller than R (so a query shorter than R misses particles), and with the grid built on other
positions than the kernel's, within the slack it is given."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import ops
from warpmps.config import ConfigError, SolverConfig
from warpmps.diagnostics import ProbePressure

from support import f32
from support.clouds import C, CENTRE, D0, RTOL_SUM, make_cloud, padded, random_pressure, setup

CELL = 0.05  # m: the tests' own hash-grid cell, a fraction of every radius


def weights(r, d, kind, radius, re_ratio):
    """The kernel's weight over fluid particles: eq. 7's within re_ratio d_j (radius 0) or Wendland C2."""
    if radius > 0:
        q = r / radius
        w = np.where(q < 1, (1 - q) ** 4 * (1 + 4 * q), 0.0)
    else:
        re = re_ratio * d
        w = np.where((r < re) & (r > 0), re / np.maximum(r, 1e-300) - 1, 0.0)
    return np.where(kind == "fluid", w, 0.0)


def reference_probe(points, x, d, kind, p, radius, re_ratio):
    out, scale = [], []
    for xk in points:
        w = weights(np.linalg.norm(x - xk, axis=1), d, kind, radius, re_ratio)
        out.append((w * p).sum() / w.sum())
        scale.append(np.abs(p[w > 0]).max())
    return np.array(out), np.array(scale)


def fine_grid(x, device, cell=CELL, dim=32):
    """A hash grid whose period (dim cells) exceeds a query's box plus the cloud, so that no cell
    outside a query's box aliases one inside it (a missed particle is not found through the hash)."""
    grid = wp.HashGrid(dim, dim, dim, device=device)
    grid.reserve(x.shape[0])
    grid.build(x, cell)
    return grid


def launch(s, grid, points, p, radius, dt_value=2.5e-4, steps=2, x=None, slack=0.0):
    device = s.model.device
    probe_x = wp.array(points, dtype=wp.vec3, device=device)
    total = wp.zeros(len(points), dtype=float, device=device)
    weight = wp.zeros(len(points), dtype=float, device=device)
    dt = wp.array([dt_value], dtype=float, device=device)
    p_dev = wp.array(padded(p, s.cap, 1e9), dtype=float, device=device)  # inactive slots: huge pressures
    for _ in range(steps):
        ops.launch_probe_pressure(s.model, grid, s.state.particle_count, probe_x, dt, s.x if x is None else x, p_dev, total, weight,
                                  grid_slack=wp.array([slack], dtype=float, device=device), radius=radius)
    return total, weight, dt, (probe_x, p_dev)


@pytest.mark.parametrize("sensor", [False, True], ids=["mps_weight", "wendland"])
def test_probe_pressure(device, sensor):
    cloud = make_cloud(31, shape=(10, 10, 10))
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    re_ratio = s.model.params.re_ratio
    radius = 1.5 * s.model.params.query_radius if sensor else 0.0  # the sensor reaches past the grid's query radius
    rng = np.random.default_rng(5)
    p = random_pressure(cloud, rng)
    pts = []
    while len(pts) < 6:
        xk = f32(CENTRE + rng.uniform(-0.8 * D0, 0.8 * D0, 3))
        if np.linalg.norm(cloud.x - xk, axis=1).min() > 1e-3:
            pts.append(xk)
    pts = np.array(pts)
    want, scale = reference_probe(pts, cloud.x, cloud.d, cloud.kind, p, radius, re_ratio)
    total, weight, dt, (probe_x, p_dev) = launch(s, fine_grid(s.x, device), pts, p, radius)
    np.testing.assert_allclose(weight.numpy(), 5e-4, rtol=1e-6)  # two float32 additions of 2.5e-4
    got = total.numpy() / weight.numpy()
    assert np.all(np.abs(got - want) <= RTOL_SUM * scale), f"probes {got} vs {want} (scale {scale})"
    # the two weights differ by far more than the tolerance here (the test tells them apart)
    other, _ = reference_probe(pts, cloud.x, cloud.d, cloud.kind, p, 0.0 if sensor else 1.5 * s.model.params.query_radius, re_ratio)
    assert np.max(np.abs(other - want) / scale) > 1e-2
    # a step of dt = 0 adds nothing
    before = total.numpy().copy()
    dt.assign(wp.array([0.0], dtype=float, device=device))
    ops.launch_probe_pressure(s.model, fine_grid(s.x, device), s.state.particle_count, probe_x, dt, s.x, p_dev, total, weight, radius=radius)
    np.testing.assert_array_equal(weight.numpy(), np.float32(5e-4))
    np.testing.assert_array_equal(total.numpy(), before)


@pytest.mark.parametrize("sensor", [False, True], ids=["mps_weight", "wendland"])
def test_probe_reach_and_slack(device, sensor):
    """The particles that carry pressure are all within reach of the probe, but their grid positions
    are not: those are shifted by 0.2 m (on a grid of 0.04 m cells), and the kernel is told the
    slack (0.205 m). A probe whose query were shorter than its radius, or not widened by the slack,
    reads 0."""
    cloud = make_cloud(33, shape=(10, 10, 10))
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    re_ratio = s.model.params.re_ratio
    radius = 1.5 * s.model.params.query_radius if sensor else 0.0
    reach = radius if sensor else s.model.params.query_radius
    xk = f32(CENTRE - [0.1, 0.0, 0.0])
    shift, cell = np.array([0.2, 0.0, 0.0]), 0.04
    x = s.x.numpy()
    grid = fine_grid(wp.array(x + shift.astype(np.float32), dtype=wp.vec3, device=device), device, cell, dim=64)
    slack = 0.205  # the shift, and float32 rounding to spare
    r = np.linalg.norm(cloud.x - xk, axis=1)
    box_grid = np.abs(cloud.x + shift - xk).max(axis=1)  # a query visits the cells of a box around the probe
    w = weights(r, cloud.d, cloud.kind, radius, re_ratio)
    # in reach, but outside the cells that a query of the bare reach visits, and (for the sensor)
    # outside those of the grid's query radius widened by the slack
    missed = reach + cell
    if sensor:
        missed = max(missed, s.model.params.query_radius + slack + cell)
    far = (w > 0) & (box_grid > missed)
    assert np.count_nonzero(far) >= 5
    p = np.where(far, f32(np.random.default_rng(7).uniform(500.0, 3000.0, cloud.n)), 0.0)
    want, scale = reference_probe(xk[None], cloud.x, cloud.d, cloud.kind, p, radius, re_ratio)
    assert want[0] > 3 * RTOL_SUM * scale[0]  # a probe that missed them reads 0: three tolerances off
    total, weight, _, _ = launch(s, grid, xk[None], p, radius, dt_value=1.0, steps=1, slack=slack)
    got = total.numpy() / weight.numpy()
    assert abs(got[0] - want[0]) <= RTOL_SUM * scale[0], f"probe {got[0]} vs {want[0]} (scale {scale[0]})"


@pytest.mark.parametrize("sensor", [False, True], ids=["mps_weight", "wendland"])
def test_probe_ignores_a_non_finite_particle(device, sensor):
    """A water particle with a NaN position (made by a blow-up, removed by the guard after the
    step) in the probe's grid cell is in no probe sum: the probes read what they read without it
    (before, its NaN weight turned the probe's sample of that step into 0)."""
    cloud = make_cloud(35, shape=(10, 10, 10))
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    radius = 1.5 * s.model.params.query_radius if sensor else 0.0
    rng = np.random.default_rng(9)
    p = f32(rng.uniform(500.0, 3000.0, cloud.n))
    fluid = np.nonzero(cloud.kind == "fluid")[0]
    xk = f32(cloud.x[fluid[0]] + [0.3 * D0, 0.2 * D0, 0.1 * D0])  # near a water particle
    victim = fluid[np.argsort(np.linalg.norm(cloud.x[fluid] - xk, axis=1))[1]]  # its second-nearest water particle
    keep = np.ones(cloud.n, dtype=bool)
    keep[victim] = False
    want, scale = reference_probe(xk[None], cloud.x[keep], cloud.d[keep], cloud.kind[keep], p[keep], radius, s.model.params.re_ratio)
    x = s.x.numpy()
    grid = fine_grid(s.x, device)  # built on the finite positions, as the step's grid of x(t)
    x[victim] = (np.nan, 0.0, 0.0)
    total, weight, _, _ = launch(s, grid, xk[None], p, radius, dt_value=1.0, steps=1, x=wp.array(x, dtype=wp.vec3, device=device))
    got = total.numpy() / weight.numpy()
    assert np.isfinite(got[0]) and abs(got[0] - want[0]) <= RTOL_SUM * scale[0], f"probe {got[0]} vs {want[0]} (scale {scale[0]})"


def test_wendland_probe_on_a_particle(device):
    """A probe exactly on a particle: the Wendland weight is 1 there and the particle counts
    (eq. 7's weight is 0 at r = 0: the kernel drops a coincident particle)."""
    cloud = make_cloud(32, shape=(10, 10, 10))
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    p = random_pressure(cloud, np.random.default_rng(6))
    i = int(np.nonzero(cloud.kind == "fluid")[0][0])
    pts = cloud.x[i:i + 1]
    radius = 0.25
    want, scale = reference_probe(pts, cloud.x, cloud.d, cloud.kind, p, radius, s.model.params.re_ratio)
    total, weight, _, _ = launch(s, fine_grid(s.x, device), pts, p, radius, dt_value=1.0, steps=1)
    assert np.isfinite(total.numpy()[0]) and abs(total.numpy()[0] - want[0]) <= RTOL_SUM * scale[0]


@pytest.mark.parametrize("bad", [0.0, -0.1, float("nan")])
def test_probe_radius_must_be_positive(bad):
    with pytest.raises(ConfigError, match="radius"):
        ProbePressure([(0, 0, 0)], [0.1], radius=bad)

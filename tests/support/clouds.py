"""Particle clouds and helpers shared by the MPS kernel tests (test_lattice_constants.py,
test_neighbors.py, test_number_density.py, test_pressure.py, test_pressure_gradient.py,
test_viscosity.py, test_collision.py, test_integration.py, test_body_pressure.py, test_probes.py,
test_builder_checks.py): every kernel launched through warpmps.ops against the brute-force float64
NumPy references of tests/support/reference.py (written from the kernels' docstring equations).

Particle clouds: a jittered lattice (spacing 0.5 d0, jitter +-0.1 d0 per axis, so no pair is
closer than 0.3 d0) centred at (-0.3, -1.2, -0.05) so that it straddles z = 0 and sits at negative
x, y; diameters drawn from {0.29, 0.35, 0.7, 1.0, 1.3} d0 with d0 = 0.1 m; kinds mixed (fluid,
wall, dummy, rigid, small_rigid, small_wall). Unless a test says otherwise the model has spare
capacity, and the inactive slots are moved INTO the cloud (with huge pressures / velocities), so a
kernel that used or wrote them would fail.

Tolerances. Each reference returns, per particle, ``scale`` = the sum of the magnitudes of what
the float32 kernel adds up (weights counted as the re/r they are computed from). Float32 rounding
of a sum of N <= ~250 terms is bounded by N * 6e-8 * scale (~1.5e-5 * scale) and is typically
far smaller, so neighbour sums are checked with |kernel - reference| <= RTOL_SUM * scale,
RTOL_SUM = 1e-4. Point-wise kernels (EOS, predictor, corrector) do fewer than ~10 float32
operations per value and are checked with RTOL_POINT = 1e-5 of their scale (~100 ulp). A wrong
radius, factor, neighbour or sign gives errors of order 1e-2 .. 1 of the scale.

Discontinuities (a pair exactly at a cut-off radius, n exactly at beta n0) would make the float32
and float64 answers differ legitimately, so every cloud is checked to have no pair within
BAND = 1e-6 m + 1e-6 r of any cut-off the test depends on (positions are float32, |x| < 1.4 m:
the float32 error of a distance is ~1e-7 m); if a random draw violates that, the next seed is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from warpmps import terms
from warpmps.builder import SceneBuilder

from . import SENTINEL, clear_of, f32, make_grid


D0 = 0.1
C = 20.0
FACTORS = np.array([0.29, 0.35, 0.7, 1.0, 1.3])
KINDS = np.array(["fluid", "wall", "dummy", "rigid", "small_rigid", "small_wall"])
KIND_P = np.array([0.35, 0.15, 0.15, 0.15, 0.12, 0.08])
CENTRE = np.array([-0.3, -1.2, -0.05])
RTOL_SUM = 1e-4  # float32 neighbour sums, relative to the per-particle magnitude scale (see module doc)
RTOL_POINT = 1e-5  # float32 point-wise formulas (<10 operations), relative to their scale
NO_TRIP = 2147483647  # guard key meaning "no trip" (warpmps.kernels.common.NO_TRIP)


@dataclass
class Cloud:
    x: np.ndarray  # [N, 3] float32-exact, m
    kind: np.ndarray  # [N] names
    d: np.ndarray  # [N] float32-exact, m
    rho: np.ndarray  # [N] float32-exact, kg/m^3
    v: np.ndarray  # [N, 3] float32-exact, m/s
    body: np.ndarray = None  # [N] rigid body index (-1: none); rigid and small_rigid particles are split among 3 bodies

    def __post_init__(self):
        if self.body is None:
            self.body = np.full(len(self.x), -1, np.int32)

    @property
    def n(self):
        return len(self.x)


def make_cloud(seed, shape=(6, 6, 6), centres=(CENTRE,), thresholds=None, all_move=False):
    """Jittered lattice(s) of mixed sizes and kinds; ``thresholds(cloud)`` lists the cut-off matrices
    that no pair may sit at (the seed is advanced until none does)."""
    for attempt in range(100):
        rng = np.random.default_rng(seed + 7919 * attempt)
        idx = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1).reshape(-1, 3)
        base = (idx - (np.asarray(shape) - 1) / 2.0) * (0.5 * D0)
        x = np.concatenate([np.asarray(c) + base + rng.uniform(-0.1 * D0, 0.1 * D0, base.shape) for c in centres])
        n = len(x)
        kind = rng.choice(KINDS, size=n, p=KIND_P)
        d = D0 * rng.choice(FACTORS, size=n)
        rho = np.where(np.isin(kind, ("rigid", "small_rigid")), rng.uniform(500.0, 900.0, n), 1000.0)
        v = rng.normal(0.0, 0.5, (n, 3))
        if not all_move:
            v[np.isin(kind, ("wall", "dummy", "small_wall"))] = 0.0  # boundaries are at rest
        body = np.where(np.isin(kind, ("rigid", "small_rigid")), rng.integers(0, 3, n), -1).astype(np.int32)
        cloud = Cloud(f32(x), kind, f32(d), f32(rho), f32(v), body)
        if thresholds is None or clear_of(cloud.x, thresholds(cloud)):
            return cloud
    raise RuntimeError("no clear cloud found")


@dataclass
class Setup:
    model: object
    state: object
    x: wp.array  # positions passed to the kernels (inactive slots moved into the cloud)
    grid: wp.HashGrid
    n: int
    cap: int


def setup(cloud, device, config, spare=24, seed=1):
    b = SceneBuilder(D0, rho0=config.rho0)
    for i in range(cloud.n):
        b.add_particles(cloud.x[i], str(cloud.kind[i]), diameter=cloud.d[i], density=cloud.rho[i], velocity=cloud.v[i],
                       body=int(cloud.body[i]))
    model, state = b.finalize(config, C, device, capacity=cloud.n + spare, require_bodies=False,
                                overlap_fraction=None)  # MPS kernels only; the random cloud's pairs overlap by design
    n, cap = cloud.n, model.capacity
    assert cap == n + spare and int(state.particle_count.numpy()[0]) == n
    # the inputs the kernels see are exactly the cloud's (float32) values
    assert np.array_equal(model.particle_diameter.numpy()[:n], cloud.d.astype(np.float32))
    assert np.array_equal(model.particle_density.numpy()[:n], cloud.rho.astype(np.float32))
    x = state.particle_x.numpy()
    assert np.array_equal(x[:n], cloud.x.astype(np.float32))
    if spare:
        rng = np.random.default_rng(seed)
        x[n:] = cloud.x[rng.integers(0, n, spare)] + rng.uniform(-0.2 * D0, 0.2 * D0, (spare, 3))
    xw = wp.array(x, dtype=wp.vec3, device=device)
    grid = make_grid(model, xw)
    return Setup(model, state, xw, grid, n, cap)


def padded(values, cap, fill, dtype=np.float32):
    values = np.asarray(values)
    out = np.full((cap,) + values.shape[1:], fill, dtype=dtype)
    out[: len(values)] = values
    return out


def sentinel_scalar(cap, device):
    return wp.full(cap, SENTINEL, dtype=float, device=device)


def assert_passthrough(out, src, n, what):
    """Kernels that advance positions copy inactive slots through unchanged (parked particles stay parked)."""
    a = out.numpy()[n:]
    b = (src.numpy() if hasattr(src, "numpy") else np.asarray(src))[n:]
    assert np.array_equal(a, b), f"{what}: inactive slots were not copied through"


def random_pressure(cloud, rng):
    p = rng.uniform(-500.0, 3000.0, cloud.n)
    p[cloud.kind == "dummy"] = rng.uniform(-1e5, 1e5, np.count_nonzero(cloud.kind == "dummy"))  # must never count
    return f32(p)


LIST_SKIN = 0.2 * D0  # a skin for the kernel tests' lists: pairs out to the largest radius + 0.2 d0


def filled_list(s, device, size, radius=None):
    """The step's neighbour list of s's cloud, built on its positions (None: size 0, no list)."""
    if not size:
        return None
    p = s.model.params
    r = radius if radius is not None else max(p.query_radius, p.lap_query_radius) + LIST_SKIN
    nbr = terms.neighbor_list(s.cap, size, r, 0.5 * LIST_SKIN, device)
    terms.launch_build_neighbor_list(s.model, s.grid, s.state.particle_count, s.x, nbr)
    count = nbr.count.numpy()[: s.n]
    if size >= 1024:  # the test's cloud is dense: with room for all, every particle takes the list path
        assert np.all(count <= size) and np.count_nonzero(count) > s.n // 2
    else:  # overflow variant: most particles take the grid fallback, some (few neighbours) the list
        assert np.count_nonzero(count > size) > s.n // 2
    return nbr

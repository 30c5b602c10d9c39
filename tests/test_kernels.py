"""Kernel tests: every kernel launched through warpmps.ops against the brute-force float64 NumPy
references of tests/reference.py (written from the kernels' docstring equations).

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

import math
import pathlib
import sys
from dataclasses import dataclass

import numpy as np
import pytest
import warp as wp

from warpmps import ops
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.model import lattice_constants

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from helpers import SENTINEL, assert_close, assert_untouched, clear_of, f32, make_grid, sentinel_vec3  # noqa: E402
import reference as ref  # noqa: E402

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


# ============================================================================= lattice constants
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


# ============================================================================= neighbour search
@pytest.mark.parametrize("grid_dim", [128, 8])
def test_collect_neighbors(device, grid_dim):
    cfg = SolverConfig(sound_speed=C, grid_dim=grid_dim)
    cell = cfg.re_ratio * FACTORS.max() * D0  # = max(query_radius, lap_query_radius) for this cloud
    centres = [CENTRE]
    if grid_dim == 8:
        # a second cluster exactly one hash period away: it falls in the same hash cells
        centres.append(CENTRE + np.array([grid_dim * cell, 0.0, -grid_dim * cell]))
    radii = [cell, 0.12, 0.061]
    cloud = make_cloud(11, shape=(6, 5, 6), centres=centres, thresholds=lambda c: radii)
    # the largest diameter is drawn (so the cell size is the one assumed above)
    assert cloud.d.max() == f32(1.3 * D0)
    s = setup(cloud, device, cfg, spare=40)
    assert s.model.params.query_radius == pytest.approx(cell, rel=1e-6)
    count = s.state.particle_count
    for radius in radii:
        nc = wp.full(s.cap, -7, dtype=wp.int32, device=device)
        ni = wp.full((s.cap, s.cap), -1, dtype=wp.int32, device=device)
        ops.launch_collect_neighbors(s.model, s.grid, count, s.x, radius, s.cap, nc, ni)
        nc_h, ni_h = nc.numpy(), ni.numpy()
        want = ref.neighbour_sets(cloud.x, radius)
        assert np.all(nc_h[s.n:] == -7), "inactive slots got a neighbour count"
        assert np.all(ni_h[s.n:] == -1), "inactive slots got neighbours"
        for i in range(s.n):
            k = int(nc_h[i])
            got = ni_h[i, :k].tolist()
            assert len(got) == len(set(got)), f"radius {radius}: particle {i} lists a neighbour twice"
            assert set(got) == want[i], (f"radius {radius}: particle {i} at {cloud.x[i]}: missing {sorted(want[i] - set(got))}, "
                                         f"extra {sorted(set(got) - want[i])}")
            assert np.all(ni_h[i, k:] == -1)
        assert sum(len(w) for w in want) > 4 * s.n  # the sets are not trivially empty
    if grid_dim == 8:
        # precondition of the aliasing case: the two clusters fall into the same (periodic) hash cells,
        # yet are 2.2 m apart, so no neighbour set mixes them
        half = s.n // 2
        keys = [set(map(tuple, np.floor(cloud.x[sl] / cell).astype(int) % grid_dim)) for sl in (slice(0, half), slice(half, None))]
        assert len(keys[0] & keys[1]) >= len(keys[0]) // 2
        assert all(j < half for i, w in enumerate(ref.neighbour_sets(cloud.x, cell)[:half]) for j in w)


# ============================================================================= number density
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
    ops.launch_number_density(s.model, s.grid, s.state.particle_count, s.x, n_out)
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
    ops.launch_number_density(s.model, s.grid, s.state.particle_count, s.x, n_out, filled_list(s, device, list_size))
    want, scale = ref.number_density(cloud.x, cloud.d, cloud.kind, re_ratio, body=cloud.body)
    assert np.count_nonzero(want) > s.n // 2 and np.all(want[cloud.kind == "dummy"] == 0)
    # a body's own particles count in its density: without the body ids some rigid particles differ
    no_body, _ = ref.number_density(cloud.x, cloud.d, cloud.kind, re_ratio, body=None)
    assert np.max(np.abs(no_body - want) / np.maximum(scale, 1e-30)) > 1e-2
    assert_close(n_out.numpy()[: s.n], want, scale, RTOL_SUM, f"number_density re_ratio={re_ratio}", cloud.kind)
    assert_untouched(n_out, s.n, "number_density")


# ============================================================================= equation of state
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
    ops.launch_pressure(s.model, s.state.particle_count, nw, p_out)
    want, scale = ref.eos_pressure(n, cloud.kind, n0=n0, rho0=cfg.rho0, c=C, eos=eos, gamma=cfg.tait_gamma, beta=cfg.beta,
                                   allow_tension=allow_tension)
    assert np.any(want > 0) and (np.any(want < 0) == allow_tension)
    assert_close(p_out.numpy()[: s.n], want, scale, RTOL_POINT, f"pressure_eos {eos} tension={allow_tension}", cloud.kind)
    assert_untouched(p_out, s.n, "pressure_eos")


# ============================================================================= p_hat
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
    nbr = ops.neighbor_list(s.cap, size, r, 0.5 * LIST_SKIN, device)
    ops.launch_build_neighbor_list(s.model, s.grid, s.state.particle_count, s.x, nbr)
    count = nbr.count.numpy()[: s.n]
    if size >= 1024:  # the test's cloud is dense: with room for all, every particle takes the list path
        assert np.all(count <= size) and np.count_nonzero(count) > s.n // 2
    else:  # overflow variant: most particles take the grid fallback, some (few neighbours) the list
        assert np.count_nonzero(count > size) > s.n // 2
    return nbr


@pytest.mark.parametrize("list_size", [64, 6], ids=["list", "list_overflow"])
def test_neighbor_list_matches_brute_force(device, list_size):
    """The step's list is, for every non-dummy particle, exactly the set of j != i it sees within
    the list radius (brute force); a particle with more neighbours than the list holds keeps its
    true count (and its first slots). The build marks the list valid."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(43, thresholds=lambda c: [np.full((1, 1), cfg.re_ratio * c.d.max() + LIST_SKIN)])
    s = setup(cloud, device, cfg)
    radius = cfg.re_ratio * cloud.d.max() + LIST_SKIN
    r = np.linalg.norm(cloud.x[:, None, :] - cloud.x[None, :, :], axis=-1)
    s.grid.build(s.x, radius)
    nbr = filled_list(s, device, list_size, radius)
    want = ref.sees(cloud.kind, cloud.body) & (r < radius) & ~np.eye(cloud.n, dtype=bool)
    count, index = nbr.count.numpy(), nbr.index.numpy()
    live = np.nonzero(cloud.kind != "dummy")[0]
    assert int(nbr.ok.numpy()[0]) == 1 and np.any(count[live] > 6)
    for i in live:
        assert count[i] == np.count_nonzero(want[i]), f"particle {i}"
        got = set(index[: min(count[i], list_size), i].tolist())
        assert got <= set(np.nonzero(want[i])[0].tolist()) and len(got) == min(count[i], list_size)


def test_neighbor_list_check(device):
    """The list is given up as soon as one particle moves more than half the skin (or is non-finite)."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(44)
    s = setup(cloud, device, cfg)
    for shift, ok in ((0.49 * LIST_SKIN, 1), (0.51 * LIST_SKIN, 0), (math.nan, 0)):
        nbr = filled_list(s, device, 64)
        x = s.x.numpy().copy()  # (on the CPU numpy() is a view)
        x[5, 1] += shift
        moved = wp.array(x, dtype=wp.vec3, device=device)
        ops.launch_check_neighbor_list(s.model, s.state.particle_count, moved, nbr)
        assert int(nbr.ok.numpy()[0]) == ok, f"shift {shift}"


@pytest.mark.parametrize("moved", [0.45, 3.0], ids=["within_half_skin", "past_the_skin"])
def test_neighbor_list_on_moved_positions(device, moved):
    """The skin: a list built on x serves positions moved by up to half the skin with the same
    pairs as the grid on the moved positions (number density, p_hat, pressure gradient); moved
    further, the check gives the list up and the passes take the grid, with the same result."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(47)
    s = setup(cloud, device, cfg)
    nbr = filled_list(s, device, 1024)  # built on the cloud's positions
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(s.n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    x = s.x.numpy().copy()
    x[: s.n] += (moved * 0.5 * LIST_SKIN * dirs).astype(np.float32)
    xm = wp.array(x, dtype=wp.vec3, device=device)
    ops.launch_check_neighbor_list(s.model, s.state.particle_count, xm, nbr)
    assert int(nbr.ok.numpy()[0]) == (1 if moved < 1 else 0)
    grid = wp.HashGrid(16, 16, 16, device=device)
    grid.build(xm, cfg.re_ratio * float(cloud.d.max()))
    p = wp.array(padded(random_pressure(cloud, rng), s.cap, 1e7), dtype=float, device=device)
    v = wp.zeros(s.cap, dtype=wp.vec3, device=device)
    outs = []
    for lst in (nbr, None):
        n_out, pm_out, a_out = sentinel_scalar(s.cap, device), sentinel_scalar(s.cap, device), sentinel_vec3(s.cap, device)
        ops.launch_number_density(s.model, grid, s.state.particle_count, xm, n_out, lst)
        ops.launch_pressure_min(s.model, grid, s.state.particle_count, xm, p, pm_out, lst)
        ops.launch_pressure_gradient(s.model, grid, s.state.particle_count, 1, 0.0, xm, v, p, pm_out, a_out, lst)
        outs.append([o.numpy()[: s.n] for o in (n_out, pm_out, a_out)])
    (n1, pm1, a1), (n2, pm2, a2) = outs
    assert np.any(n2 > 0)
    assert np.array_equal(pm1, pm2)  # a minimum over the same pairs is exact
    # sums over the same pairs in another order: float32 round-off of a few dozen terms
    np.testing.assert_allclose(n1, n2, rtol=1e-5, atol=1e-6 * np.abs(n2).max())
    np.testing.assert_allclose(a1, a2, rtol=1e-4, atol=1e-5 * np.abs(a2).max())


@pytest.mark.parametrize("list_size", [0, 1024, 6], ids=["grid", "list", "list_overflow"])
def test_pressure_min(device, list_size):
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(41, thresholds=lambda c: [cfg.re_ratio * c.d[:, None]])
    s = setup(cloud, device, cfg)
    p = random_pressure(cloud, np.random.default_rng(6))
    pw = wp.array(padded(p, s.cap, -1e6), dtype=float, device=device)  # inactive slots: lowest of all
    out = sentinel_scalar(s.cap, device)
    ops.launch_pressure_min(s.model, s.grid, s.state.particle_count, s.x, pw, out, filled_list(s, device, list_size))
    want = ref.pressure_min(cloud.x, cloud.d, cloud.kind, p, cfg.re_ratio, body=cloud.body)
    live = cloud.kind != "dummy"
    assert np.count_nonzero(want[live] < p[live]) > s.n // 4
    got = out.numpy()[: s.n].astype(np.float64)
    bad = np.nonzero(live & (got != want))[0]  # a minimum of float32 values is exact
    assert len(bad) == 0, f"pressure_min off at {bad[:8]}: kernel {got[bad[:8]]}, reference {want[bad[:8]]}"
    assert_untouched(out, s.n, "pressure_min")


# ============================================================================= pressure gradient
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
    ops.launch_pressure_gradient(s.model, s.grid, s.state.particle_count, mode, arcd, args["x"], args["v"], args["p"], args["p_min"], a_out,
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


# ============================================================================= viscosity
@pytest.mark.parametrize("list_size", [0, 1024, 6], ids=["grid", "list", "list_overflow"])
def test_viscosity(device, list_size):
    cfg = SolverConfig(sound_speed=C, nu=1.0e-3, re_ratio=2.1, re_lap_ratio=3.1)
    cloud = make_cloud(61, thresholds=lambda c: [cfg.re_lap_ratio * c.d[:, None]])
    s = setup(cloud, device, cfg)
    vel = np.zeros((s.cap, 3), np.float32)
    vel[: s.n] = cloud.v
    vel[s.n:] = 50.0
    a_out = sentinel_vec3(s.cap, device)
    ops.launch_viscosity(s.model, s.grid, s.state.particle_count, s.x, wp.array(vel, dtype=wp.vec3, device=device), a_out,
                         filled_list(s, device, list_size))
    lap_norm = ref.lattice_sums(cfg.re_ratio, cfg.re_lap_ratio)[2]
    want, scale = ref.viscosity(cloud.x, cloud.v, cloud.d, cloud.kind, body=cloud.body, nu=cfg.nu, re_lap_ratio=cfg.re_lap_ratio, lap_norm=lap_norm)
    fluid = cloud.kind == "fluid"  # rigid particles feel water only (and here some have none near)
    assert np.all(np.linalg.norm(want[fluid], axis=1) > 0)
    assert_close(a_out.numpy()[: s.n], want, scale, RTOL_SUM, "viscosity", cloud.kind)
    assert_untouched(a_out, s.n, "viscosity")


# ============================================================================= collision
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
    ops.launch_collision(s.model, s.grid, s.state.particle_count, alpha, e, dtw, s.x, vel_w, x_out, v_out)
    xw, vw, sx, sv = ref.collision(cloud.x, cloud.v, cloud.d, cloud.kind, cloud.rho, body=cloud.body, alpha=alpha, restitution=e, dt=dt)
    changed = np.abs(vw - cloud.v).max(1) > 0
    assert np.count_nonzero(changed) >= 10
    assert_close(v_out.numpy()[: s.n], vw, sv, RTOL_SUM, "collision v", cloud.kind)
    assert_close(x_out.numpy()[: s.n], xw, sx, RTOL_SUM, "collision x", cloud.kind)
    assert_passthrough(x_out, s.x, s.n, "collision x")
    assert_passthrough(v_out, vel_w, s.n, "collision v")


# ============================================================================= initial overlap check
@pytest.mark.parametrize("fraction", [0.4, 0.7])
def test_overlap(device, fraction):
    """The overlap kernel flags exactly the particles with a partner closer than fraction (d_i + d_j) / 2,
    ignores inactive slots (moved into the cloud by setup) and reports the lowest flagged slot."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(83, thresholds=lambda c: [fraction * 0.5 * (c.d[:, None] + c.d[None, :])])
    s = setup(cloud, device, cfg)
    want = ref.overlapping(cloud.x, cloud.d, fraction)
    assert 5 <= np.count_nonzero(want) < s.n  # some flagged, some not (a real test of the cut)
    hits = wp.zeros(1, dtype=wp.int32, device=device)
    first = wp.array([s.cap], dtype=wp.int32, device=device)
    ops.launch_overlap(s.model.device, s.cap, s.grid, s.state.particle_count, fraction, float(cloud.d.max()),
                       s.model.particle_diameter, s.x, hits, first)
    assert int(hits.numpy()[0]) == np.count_nonzero(want)
    assert int(first.numpy()[0]) == int(np.argmax(want))


def test_finalize_refuses_overlapping_particles(device):
    """A water particle placed 0.2 d0 from another is bad input: finalize refuses it, naming both, before
    any Model exists; the same scene without it builds."""
    def scene(extra):
        b = SceneBuilder(D0)
        b.add_fluid_block((0, 0, 0), (0.4, 0.4, 0.4))
        b.add_tank((0, 0, 0), (0.4, 0.4, 0.6))
        if extra:
            b.add_particles([[0.25 + 0.2 * D0, 0.25, 0.25]], "fluid")  # 0.2 d0 from the block particle at (0.25, 0.25, 0.25)
        return b

    cfg = SolverConfig(sound_speed=C)
    model, _ = scene(False).finalize(cfg, C, device)
    n = model.capacity
    with pytest.raises(ValueError, match=r"initial particles \d+ and \d+ overlap: distance 0.02 m < 0.05 m") as e:
        scene(True).finalize(cfg, C, device)
    msg = str(e.value)
    assert "min_fraction = 0.5" in msg and "2 particles have an overlapping partner" in msg
    assert f"and {n} overlap" in msg  # the added particle is the last one, its partner is named first
    with pytest.raises(ValueError, match="min_fraction = 1.5 is out of range: allowed \\(0, 1\\]"):
        scene(True).check_overlaps(1.5)


@pytest.mark.parametrize("kw, words", [
    ({"x": [[0.0, float("nan"), 0.0]]}, "x of particle 0 of this call = [0.0, nan, 0.0]: allowed finite"),
    ({"diameter": 0.0}, "diameter of particle 0 of this call = 0.0: allowed finite and > 0"),
    ({"diameter": [0.1, -0.1]}, "diameter of particle 1 of this call = -0.1: allowed finite and > 0"),
    ({"density": float("inf")}, "density of particle 0 of this call = inf: allowed finite and > 0"),
    ({"velocity": [[0.0, 0.0, 0.0], [1.0, float("nan"), 0.0]]}, "velocity of particle 1 of this call = [1.0, nan, 0.0]: allowed finite"),
])
def test_add_particles_rejects_bad_values(kw, words):
    b = SceneBuilder(D0)
    args = {"x": [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]], "kind": "fluid", **kw}
    with pytest.raises(ValueError) as e:
        b.add_particles(**args)
    assert words in str(e.value)
    assert b.count == 0  # nothing half-added


# ============================================================================= integration
@pytest.mark.parametrize("t", [0.03, 0.2], ids=["ramp", "full_gravity"])
def test_predictor(device, t):
    cfg = SolverConfig(sound_speed=C, gravity=(1.0, -2.0, -9.81), gravity_ramp=0.1)
    dt = 2.0e-3
    cloud = make_cloud(81, shape=(5, 5, 5), all_move=True)
    s = setup(cloud, device, cfg)
    rng = np.random.default_rng(8)
    a_visc = f32(rng.normal(0.0, 3.0, (s.n, 3)))
    vec = lambda a, fill: wp.array(padded(a, s.cap, fill), dtype=wp.vec3, device=device)  # noqa: E731
    xs, vs = sentinel_vec3(s.cap, device), sentinel_vec3(s.cap, device)
    v_in = vec(cloud.v, 50.0)
    ops.launch_predictor(s.model, s.state.particle_count, wp.array([dt], dtype=float, device=device),
                         wp.array([t], dtype=wp.float64, device=device), s.x, v_in, vec(a_visc, 50.0), xs, vs)
    wx, wv, sx, sv = ref.predictor(cloud.x, cloud.v, cloud.kind, a_visc, dt=dt, t=t, gravity=cfg.gravity, ramp=cfg.gravity_ramp)
    assert_close(vs.numpy()[: s.n], wv, sv, RTOL_POINT, "predictor v*", cloud.kind)
    assert_close(xs.numpy()[: s.n], wx, sx, RTOL_POINT, "predictor x*", cloud.kind)
    assert_passthrough(xs, s.x, s.n, "predictor x*")
    assert_passthrough(vs, v_in, s.n, "predictor v*")


def test_corrector(device):
    dt = 2.0e-3
    cloud = make_cloud(91, shape=(5, 5, 5), all_move=True)
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    rng = np.random.default_rng(9)
    a_p = f32(rng.normal(0.0, 30.0, (s.n, 3)))
    vec = lambda a, fill: wp.array(padded(a, s.cap, fill), dtype=wp.vec3, device=device)  # noqa: E731
    xn, vn = sentinel_vec3(s.cap, device), sentinel_vec3(s.cap, device)
    v_in = vec(cloud.v, 50.0)
    ops.launch_corrector(s.model, s.state.particle_count, wp.array([dt], dtype=float, device=device), s.x, v_in,
                         vec(a_p, 50.0), xn, vn)
    wx, wv, sx, sv = ref.corrector(cloud.x, cloud.v, cloud.kind, a_p, dt=dt)
    assert_close(vn.numpy()[: s.n], wv, sv, RTOL_POINT, "corrector v", cloud.kind)
    assert_close(xn.numpy()[: s.n], wx, sx, RTOL_POINT, "corrector x", cloud.kind)
    assert_passthrough(xn, s.x, s.n, "corrector x")
    assert_passthrough(vn, v_in, s.n, "corrector v")


@pytest.mark.parametrize("tripped", [False, True])
def test_commit_and_clock(device, tripped):
    """commit copies the new state over the old one unless the guard tripped; the clock then advances."""
    cloud = make_cloud(101, shape=(4, 4, 4))
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    rng = np.random.default_rng(10)
    vec = lambda a: wp.array(a.astype(np.float32), dtype=wp.vec3, device=device)  # noqa: E731
    sca = lambda a: wp.array(a.astype(np.float32), dtype=float, device=device)  # noqa: E731
    new = [rng.normal(size=(s.cap, 3)), rng.normal(size=(s.cap, 3)), rng.normal(size=s.cap), rng.normal(size=s.cap)]
    old = [np.full((s.cap, 3), SENTINEL), np.full((s.cap, 3), SENTINEL), np.full(s.cap, SENTINEL), np.full(s.cap, SENTINEL)]
    new_w = [vec(new[0]), vec(new[1]), sca(new[2]), sca(new[3])]
    old_w = [vec(old[0]), vec(old[1]), sca(old[2]), sca(old[3])]
    key = wp.array([5 if tripped else NO_TRIP], dtype=wp.int32, device=device)
    ops.launch_commit(s.model, s.state.particle_count, key, *new_w, *old_w)
    for name, o, nw in zip(("x", "v", "n", "p"), old_w, new):
        got = o.numpy()
        if tripped:
            assert np.all(got == SENTINEL), f"commit after a trip changed {name}"
        else:
            np.testing.assert_array_equal(got[: s.n], nw[: s.n].astype(np.float32), err_msg=f"commit {name}")
            assert np.all(got[s.n:] == SENTINEL), f"commit wrote inactive slots of {name}"
    time = wp.array([0.125], dtype=wp.float64, device=device)
    step = wp.array([7], dtype=wp.int32, device=device)
    t_end = wp.array([1.0], dtype=wp.float64, device=device)
    x_new = wp.array(np.arange(3 * s.cap, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    v_new = wp.array(-np.arange(3 * s.cap, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    trip_xv = wp.zeros(2, dtype=wp.vec3, device=device)
    trip_dt = wp.zeros(1, dtype=float, device=device)
    clock = lambda dt, te: ops.launch_advance_clock(s.model, key, wp.array(dt, dtype=float, device=device), te, x_new, v_new,  # noqa: E731
                                                    time, step, trip_xv, trip_dt)
    clock([2.5e-3, 2.5e-3], t_end)
    if tripped:  # the step that tripped records the tripping slot's new x, v and its dt
        slot = int(key.numpy()[0]) % (1 << 28)
        np.testing.assert_array_equal(trip_xv.numpy(), np.stack([x_new.numpy()[slot], v_new.numpy()[slot]]))
        assert float(trip_dt.numpy()[0]) == float(np.float32(2.5e-3))
    assert int(step.numpy()[0]) == (7 if tripped else 8)
    assert float(time.numpy()[0]) == (0.125 if tripped else 0.125 + float(np.float32(2.5e-3)))
    # a zero step does not advance the clock
    clock([0.0, 2.5e-3], t_end)
    assert int(step.numpy()[0]) == (7 if tripped else 8)
    # a step clipped at the output time (dt[0] < dt[1]) lands on it exactly
    t_out = wp.array([0.1285], dtype=wp.float64, device=device)
    clock([1.0e-3, 2.5e-3], t_out)
    if not tripped:
        assert float(time.numpy()[0]) == 0.1285 and int(step.numpy()[0]) == 9


# ============================================================================= body pressure
def test_body_pressure(device):
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(131, thresholds=lambda c: [cfg.re_ratio * c.d[:, None]])
    s = setup(cloud, device, cfg)
    p = random_pressure(cloud, np.random.default_rng(9))
    pw = wp.array(padded(p, s.cap, SENTINEL), dtype=float, device=device)
    ops.launch_body_pressure(s.model, s.grid, s.state.particle_count, s.x, pw)
    want, scale = ref.body_pressure(cloud.x, cloud.d, cloud.kind, p, cfg.re_ratio)
    rigid = cloud.kind == "rigid"
    assert np.count_nonzero(want[rigid] != 0) >= 5  # some rigid particles have water in range
    got = pw.numpy()[: s.n].astype(np.float64)
    assert np.array_equal(got[~rigid], p[~rigid].astype(np.float32))  # only body particles are written
    # a weighted mean of float32 values: 1e-5 of the largest pressure in range (few terms)
    assert np.all(np.abs(got[rigid] - want[rigid]) <= 1e-5 * np.maximum(scale[rigid], 1e-30))
    assert_untouched(pw, s.n, "body_pressure")

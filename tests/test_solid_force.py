"""Force and moment on a solid (kernels/deck_force.py through ops.launch_deck_force, and the
SolidForce / DeckForce diagnostics).

1. The kernel against a brute-force float64 NumPy reference written from the kernel's docstring,
   on a tiny shuffled cloud: a 3 x 3 x 2 block of boundary particles (the solid: walls, plus dummy
   and small-wall particles that no water pair may use), a floor of walls that is not the solid,
   water above and beside the block, and rigid-body particles pressed against its side; inactive
   slots with huge pressures inside the cloud. The reference builds the list of pair forces
   F_ij on the solid particles j, so it checks that the force is their sum and the moment is
   sum (x_j - ref) x F_ij. Tolerance: RTOL_SUM = 1e-4 of the sum of the magnitudes of the terms
   (float32 sums of a few hundred terms round to at most N * 6e-8 ~ 2e-5 of that scale; a wrong
   factor, sign, member, lever arm or radius gives errors of order 1e-2 .. 1 of it), and no pair
   sits within 1e-6 m of a cut-off (so float32 and float64 pick the same pairs).
2. Physics: a horizontal plate (one wall layer over two dummy layers, the tank boundary of
   SceneBuilder.add_tank) under still water, with the hydrostatic pressure p = rho g (h - z) set
   directly (no time step): the vertical force of the water on the plate against the continuum
   rho g (h - z_s) A (z_s the plate surface, half a particle above the wall layer's centres).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest
import warp as wp

import warpmps
from warpmps import ops
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.diagnostics import Blockage, DeckForce, LogsNearDeck, SolidForce
from warpmps.model import KIND_NAMES
from warpmps.terms import contact_params

from support import clear_of, f32, make_grid

D0 = 0.1
C = 20.0
RTOL_SUM = 1e-4  # float32 sums, relative to the sum of the terms' magnitudes (module doc)
MODES = ["standard", "symmetric", "conservative"]
BODY = ("rigid", "small_rigid")


# ============================================================================= reference
def reference(x, d, kind, p, p_min, solid, ref_pt, *, mode, re_ratio, n0, n0_grad, pressure_scale, area_factor, dim=3.0):
    """The kernel's docstring in float64. Water i, solid j (not dummy, not small wall), r < r_e,i =
    re_ratio d_i: the pair force on j is +(D / n0) P_ij V_j w r_ij / r^2 (minus the force F_ij on i),
    P_ij = p_j - p_min_i (mode 0) or p_i + p_j, w = r_e / r - 1 (modes 0, 1) or r_e / r with n0_grad
    (mode 2). Body particle i, solid j (any kind), r < d_ij: p_c A e_ij, p_c = pressure_scale
    (d_ij / r - 1), A = area_factor d_ij^2. Returns (pairs: list of (part 0 water / 1 bodies, j,
    force on j [3])), out [4, 3] (forces, moments about ref_pt), scale [4] (sums of |terms|))."""
    x, d, p, p_min = (np.asarray(a, np.float64) for a in (x, d, p, p_min))
    ref_pt = np.asarray(ref_pt, np.float64)
    norm = n0_grad if mode == 2 else n0
    pairs = []
    for i in range(len(x)):
        water = kind[i] == "fluid"
        if not (water or kind[i] in BODY):
            continue
        re = re_ratio * d[i]
        for j in np.nonzero(solid)[0]:
            rij = x[j] - x[i]
            r = float(np.linalg.norm(rij))
            if r <= 0.0:
                continue
            if water:
                if kind[j] in ("dummy", "small_wall") or r >= re:
                    continue
                pij = p[j] - p_min[i] if mode == 0 else p[i] + p[j]
                w = re / r if mode == 2 else re / r - 1.0
                pairs.append((0, j, dim / norm * pij * d[j] ** 3 * w / r**2 * rij, dim / norm * abs(pij) * d[j] ** 3 * (re / r) / r))
            else:
                dij = 0.5 * (d[i] + d[j])
                if r >= dij:
                    continue
                area = area_factor * dij * dij
                pairs.append((1, j, pressure_scale * (dij / r - 1.0) * area / r * rij, pressure_scale * (dij / r) * area))
    out = np.zeros((4, 3))
    scale = np.zeros(4)
    for part, j, f, mag in pairs:
        arm = x[j] - ref_pt
        out[part] += f
        out[2 + part] += np.cross(arm, f)
        scale[part] += mag
        scale[2 + part] += np.linalg.norm(arm) * mag
    return pairs, out, scale


@dataclass
class Case:
    model: object
    state: object
    cfg: object
    x: np.ndarray
    d: np.ndarray
    kind: np.ndarray
    solid: np.ndarray
    ids: tuple
    n: int
    p: np.ndarray
    p_min: np.ndarray


def kernel_case(device, mode):
    """The cloud of the module doc (units of D0, lattice spacing 0.6 D0, jitter +-0.08 D0)."""
    cfg = SolverConfig(sound_speed=C, pressure_gradient=mode)
    s = 0.6
    block = [(i, j, k) for i in range(3) for j in range(3) for k in range(2)]
    floor = [(i, j, -1) for i in range(-1, 4) for j in range(-1, 4)]
    water = [(i, j, k) for i in range(-1, 4) for j in range(-1, 4) for k in (2, 3)] + [(-1, j, k) for j in range(3) for k in range(2)]
    bodies = [(3, j, k) for j in range(3) for k in range(2)]
    cells = np.array(block + floor + water + bodies, np.float64)
    kinds = np.array(["wall"] * len(block) + ["wall"] * len(floor) + ["fluid"] * len(water) + ["rigid", "small_rigid"] * (len(bodies) // 2))
    kinds[[1, 6]] = "dummy"  # lower-layer block particles: in the solid, but in no water pair
    kinds[[9, 14]] = "small_wall"
    solid = np.zeros(len(cells), bool)
    solid[: len(block)] = True
    n = len(cells)
    for attempt in range(100):
        rng = np.random.default_rng(5 + 7919 * attempt)
        x = f32((cells * s + rng.uniform(-0.08, 0.08, cells.shape)) * D0 + np.array([0.31, -0.22, 0.07]))
        d = f32(D0 * rng.choice([0.8, 1.0, 1.2], n))
        if clear_of(x, [np.broadcast_to((cfg.re_ratio * d)[:, None], (n, n)), 0.5 * (d[:, None] + d[None, :])]):
            break
    else:
        raise RuntimeError("no clear case found")
    order = rng.permutation(n)  # shuffled slots
    x, d, kinds, solid = x[order], d[order], kinds[order], solid[order]
    spare = 4
    b = SceneBuilder(D0)
    for i in range(n):
        b.add_particles(x[i], str(kinds[i]), diameter=d[i], body=0 if kinds[i] in BODY else -1)
    model, state = b.finalize(cfg, C, device, capacity=n + spare, require_bodies=False, overlap_fraction=None)
    # ids: the solid (and 2 inactive walls) get [id_lo, id_hi) shuffled, the rest the other ids
    id_lo, cap = 17, n + spare
    solid_slots = np.r_[np.nonzero(solid)[0], [n, n + 1]]
    id_hi = id_lo + len(solid_slots)
    ids = np.empty(cap, np.int64)
    ids[solid_slots] = id_lo + rng.permutation(len(solid_slots))
    other = np.setdiff1d(np.arange(cap), solid_slots)
    ids[other] = rng.permutation(np.r_[np.arange(id_lo), np.arange(id_hi, id_hi + len(other) - id_lo)])
    model.particle_id.assign(ids.astype(np.int32))
    # inactive slots inside the cloud: 2 solid walls, a water and a rigid particle, huge pressures
    kind = model.particle_kind.numpy()
    kind[n:] = [KIND_NAMES["wall"], KIND_NAMES["wall"], KIND_NAMES["fluid"], KIND_NAMES["rigid"]]
    model.particle_kind.assign(kind)
    xs = state.particle_x.numpy()
    xs[n:] = x[np.nonzero(solid)[0][:spare]] + 0.05 * D0
    state.particle_x.assign(xs)
    p = f32(rng.uniform(500.0, 5000.0, cap))
    p_min = f32(rng.uniform(0.0, 3000.0, cap))
    p[n:] = 1.0e9
    return Case(model, state, cfg, x, d, kinds, solid, (id_lo, id_hi), n, p, p_min)


def launch(case, mode, ref_pt, size=4):
    m, s = case.model, case.state
    out = wp.full(size, wp.vec3(7.0, 7.0, 7.0), dtype=wp.vec3, device=m.device)  # the launcher zeroes it
    grid = make_grid(m, s.particle_x)
    cp = contact_params(m, case.cfg)
    pw = wp.array(case.p, dtype=float, device=m.device)
    pmw = wp.array(case.p_min, dtype=float, device=m.device)
    ops.launch_deck_force(m, grid, s.particle_count, cp, mode, *case.ids, s.particle_x, pw, pmw, out, ref=ref_pt)
    consts = dict(mode=mode, re_ratio=case.cfg.re_ratio, n0=m.n0, n0_grad=m.n0_grad, pressure_scale=f32(cp.pressure_scale),
                  area_factor=f32(cp.area_factor))
    return out.numpy().astype(np.float64), consts


# ============================================================================= kernel tests
@pytest.mark.parametrize("mode", [0, 1, 2], ids=MODES)
def test_force_and_moment_against_reference(device, mode):
    """out[0..3] = water force, bodies' force, their moments about ref, against the pair sums."""
    case = kernel_case(device, MODES[mode])
    ref_pt = f32([0.05, 0.13, -0.04])
    got, consts = launch(case, mode, ref_pt)
    n = case.n
    pairs, want, scale = reference(case.x, case.d, case.kind, case.p[:n], case.p_min[:n], case.solid, ref_pt, **consts)
    n_water = sum(1 for q in pairs if q[0] == 0)
    n_body = len(pairs) - n_water
    assert n_water >= 40 and n_body >= 10, f"too few water ({n_water}) or body ({n_body}) pairs on the solid"
    for k, what in enumerate(("water force", "bodies' force", "water moment", "bodies' moment")):
        err = np.abs(got[k] - want[k]).max()
        assert err <= RTOL_SUM * scale[k], f"{what}: kernel {got[k]}, reference {want[k]} (|err| {err:.3g}, scale {scale[k]:.4g})"
        assert np.linalg.norm(want[k]) > 50 * RTOL_SUM * scale[k], f"{what} is too close to zero to test anything"
    # not vacuous: the moment about another point, or with the lever arm from the water particle
    # instead of the solid one, differs far beyond the tolerance
    _, other, _ = reference(case.x, case.d, case.kind, case.p[:n], case.p_min[:n], case.solid, ref_pt + 0.1, **consts)
    assert np.abs(other[2] - want[2]).max() > 100 * RTOL_SUM * scale[2]


@pytest.mark.parametrize("mode", [1], ids=["symmetric"])
def test_moment_is_of_the_pair_forces(device, mode):
    """M(ref) = sum_j (x_j - ref) x F_ij: the kernel's moments about two points differ by
    (ref_a - ref_b) x F (a force system's moment transport), the forces do not depend on ref, and
    an ``out`` of 2 entries (the old layout) gets the two forces bit for bit."""
    case = kernel_case(device, MODES[mode])
    a, b = f32([0.0, 0.0, 0.0]), f32([0.4, -0.3, 0.25])
    got_a, _ = launch(case, mode, a)
    got_b, _ = launch(case, mode, b)
    got_2, _ = launch(case, mode, a, size=2)
    assert np.array_equal(got_a[:2], got_b[:2]) and np.array_equal(got_a[:2], got_2)
    for k in (0, 1):
        moved = got_a[2 + k] + np.cross(a - b, got_a[k])
        tol = 1e-5 * (np.abs(got_a[2 + k]).max() + np.linalg.norm(a - b) * np.abs(got_a[k]).max())  # float32 outputs, ~100 ulp
        assert np.abs(got_b[2 + k] - moved).max() <= tol, f"part {k}: M(b) {got_b[2 + k]} vs M(a) + (a - b) x F {moved}"


# ============================================================================= the plate in still water
G = 9.81
RHO = 1000.0


@dataclass(frozen=True)
class PlateParams:
    """A water block (nw x nw cells across, depth cells deep, plate surface at z = 0) over a
    plate that reaches 3 cells beyond it on every side, water under the plate too."""

    d0: float = 0.02
    nw: int = 8
    depth: int = 10


class Plate(warpmps.Scene):
    name = "solid_force_plate"
    description = "a horizontal plate under still water"
    Params = PlateParams
    average = "instant"  # the SolidForce's filter
    run_defaults = {"duration": 0.01, "output_interval": 0.01}

    def reference_speed(self, p, solver):
        return math.sqrt(2.0 * G * p.depth * p.d0)

    def build(self, b, p, solver):
        d = p.d0
        L, H, e = p.nw * d, p.depth * d, 3 * d
        b.add_fluid_block((0, 0, 0), (L, L, H))
        plate = b.add_particles(b.lattice((-e, -e, -d), (L + e, L + e, 0)), "wall")  # the plate: surface z = 0
        b.add_particles(b.lattice((-e, -e, -3 * d), (L + e, L + e, -d)), "dummy")
        b.add_fluid_block((0, 0, -5 * d), (L, L, -3 * d))  # water under the plate: it sees only dummies
        b.solids["plate"] = (plate.start, plate.stop)
        force = SolidForce("plate", moment_about=(0.5 * L, 0.5 * L, 0.0), average=self.average)
        b.add_diagnostic(*force.series())
        b.attrs.update(surface=H, area=L * L)


_PLATES = {}


def plate_sim(device, mode):
    """The plate scene with p = rho g (h - z) on every particle (and p_min = 0, the standard
    gradient's local minimum before any step), cached per device and mode."""
    key = (device, mode)
    if key not in _PLATES:
        sim = warpmps.Simulation(Plate(), device=device, pressure_gradient=mode, gravity=(0.0, 0.0, -G))
        x = sim.state.particle_x.numpy()
        sim.state.particle_p.assign((RHO * G * (sim.attrs["surface"] - x[:, 2])).astype(np.float32))
        _PLATES[key] = sim
    return _PLATES[key]


def diag(sim, name):
    return next(d for d in sim.diagnostics if d.name == name)


def lattice_plate_force(mode, re_ratio, n0, n0_grad, h, d0):
    """The exact discrete answer per unit plate area (Pa, downward): on the ideal lattice each
    offset s (units of d0, |s| < re_ratio, s_z < 0) gives one water-wall pair per plate cell: the
    water particle at z = (|s_z| - 1/2) d0 over the wall particle at -d0/2 (the pairs reaching the
    dummy layers are in no sum), force (D / n0) (p_i + p_j) w s_z / |s|^2 per cell area."""
    m = int(math.ceil(re_ratio))
    norm = n0_grad if mode == "conservative" else n0
    total = 0.0
    for s in itertools.product(range(-m, m + 1), range(-m, m + 1), range(-m, 0)):
        r = math.sqrt(sum(c * c for c in s))
        if r >= re_ratio:
            continue
        w = re_ratio / r if mode == "conservative" else re_ratio / r - 1.0
        zi, zj = (abs(s[2]) - 0.5) * d0, -0.5 * d0
        pij = RHO * G * (h - zi) + RHO * G * (h - zj)
        total += 3.0 / norm * pij * w * abs(s[2]) / r**2
    return total


@pytest.mark.parametrize("mode", ["symmetric", "conservative"])
def test_plate_force_is_the_lattice_sum(device, mode):
    """The plate's vertical force is exactly the discrete lattice sum (float32 rounding aside), its
    horizontal force and its moment about the plate's centre vanish by symmetry, and the moment
    about another point is (centre - point) x F (the pressure acts at the centre)."""
    sim = plate_sim(device, mode)
    L2, h, d0 = sim.attrs["area"], sim.attrs["surface"], sim.case.scene.d0
    F = diag(sim, "force_plate").sample(sim)
    M = diag(sim, "force_plate_moment").sample(sim)
    want = -L2 * lattice_plate_force(mode, sim.case.solver.re_ratio, sim.model.n0, sim.model.n0_grad, h, d0)
    assert abs(F[2] - want) <= 1e-4 * abs(want), f"F_z = {F[2]:.6g} N, lattice sum {want:.6g} N"
    assert np.abs(F[:2]).max() <= 1e-4 * abs(want)
    L = math.sqrt(L2)
    assert np.abs(M).max() <= 1e-4 * abs(want) * L, f"moment about the centre {M} N m"
    # the same pass about the origin: M = (c - 0) x F, c = (L/2, L/2, 0)
    about0 = SolidForce("plate", name="p0")
    M0 = diag_pass_moment(sim, about0)
    assert np.allclose(M0, np.cross([0.5 * L, 0.5 * L, 0.0], F), rtol=0, atol=2e-4 * abs(want) * L), M0


def diag_pass_moment(sim, force):
    s = force.series()
    s[0].sample(sim)
    return s[1].sample(sim)


@pytest.mark.parametrize("mode", ["symmetric", pytest.param("conservative", marks=pytest.mark.xfail(
    strict=True, reason="one wall layer over dummies: the water-dummy pairs (one of the two pairs of the offset 2 d0 straight "
                        "down, gradient weight r_e / r = 1.05 at r = 2 d0) are in no gradient sum, so the pair forces carry "
                        "7.1 % less than rho g h A (lattice sum and kernel: -7.13 %)"))])
def test_plate_force_vs_hydrostatics(device, mode):
    """F_z = -rho g (h - z_s) A within 3 %: the discrete pair sum against the continuum integral
    of the pressure over the plate. On the ideal lattice with a full half-space of boundary
    particles the pair sum is exact (sum_s w s_z^2 / |s|^2 = n0 / (2 D)); the only loss is the
    offset 2 d0 straight down, whose pair from the second water layer reaches the wall layer but
    whose pair from the first layer reaches a dummy particle, in no gradient sum: the lattice sum
    (test above) is 1.09 % below rho g h A for the symmetric weight (w = 0.05 there) and 7.13 %
    below for the conservative one (w_g = 1.05), which therefore fails this test (xfail, strict). The force is what the solver's pressure gradient exerts on
    the water; in water settled by the solver the near-wall pressure adjusts so that it carries
    the weight, this test instead imposes the exact continuum field."""
    sim = plate_sim(device, mode)
    F = diag(sim, "force_plate").sample(sim)
    exact = -RHO * G * (sim.attrs["surface"] - 0.0) * sim.attrs["area"]
    err = F[2] / exact - 1.0
    assert abs(err) <= 0.03, f"{mode}: F_z = {F[2]:.5g} N, rho g h A = {exact:.5g} N, error {100 * err:+.2f} %"


class PlateInterval(Plate):
    name = "solid_force_plate_interval"
    average = "interval"


def test_interval_average_is_the_mean_of_the_steps_forces(device):
    """average = "interval": a sample is sum_k dt_k F_k / sum_k dt_k over the steps since the last
    sample, F_k the pair forces of step k (at x* with p(n*), the step's own buffers), against the
    float64 reference of this file evaluated on each step's buffers. The water starts moving onto
    the plate at 0.3 m/s, so the force grows from step to step and the mean differs from every
    single step's force. Tolerance RTOL_SUM of the sum of the terms' magnitudes (module doc).
    Also: the moment series reads the same mean, a sample with no step since the last is zero,
    the sums survive state() / load_state() (checkpoints), and a batch refuses the case."""
    from warpmps.batch import check_members
    from warpmps.config import ConfigError

    sim = warpmps.Simulation(PlateInterval(), device=device, pressure_gradient="symmetric", gravity=(0.0, 0.0, -G))
    assert "sum_force_plate" in sim.stages
    force, moment = diag(sim, "force_plate"), diag(sim, "force_plate_moment")
    assert force.attrs["instantaneous"] == 0 and "time average" in force.attrs["filter"]
    v = sim.state.particle_v.numpy()
    fluid = sim.model.particle_kind.numpy() == KIND_NAMES["fluid"]
    v[fluid] = (0.0, 0.0, -0.3)
    sim.state.particle_v.assign(v)
    sim.solver.buffers.time_end.fill_(1.0e9)  # no landing on an output time
    m, b = sim.model, sim.solver.buffers
    names = np.array([{c: n for n, c in KIND_NAMES.items()}[int(k)] for k in m.particle_kind.numpy()])
    ids = m.particle_id.numpy()
    lo, hi = sim.solids["plate"]
    solid = (ids >= lo) & (ids < hi)
    cp = contact_params(m, sim.case.solver)
    consts = dict(mode=1, re_ratio=sim.case.solver.re_ratio, n0=m.n0, n0_grad=m.n0_grad, pressure_scale=f32(cp.pressure_scale),
                  area_factor=f32(cp.area_factor))
    ref_pt = f32(force.moment_about)
    steps, total, mags, weight = [], np.zeros((4, 3)), np.zeros(4), 0.0
    for _ in range(4):
        sim.solver.simulate(1)
        h = float(sim.state.dt.numpy()[0])
        x, p = b.particle_x_star.numpy(), b.particle_p_new.numpy()
        _, out, scale = reference(x, m.particle_diameter.numpy(), names, p, p, solid, ref_pt, **consts)
        steps.append(out[0] + out[1])
        total += h * out
        mags += h * scale
        weight += h
    want, tol = total / weight, RTOL_SUM * mags / weight
    st = force.state()
    F, M = force.sample(sim), moment.sample(sim)
    assert np.abs(F - (want[0] + want[1])).max() <= tol[0] + tol[1], f"mean force {F} N, reference {want[0] + want[1]} N"
    assert np.abs(M - (want[2] + want[3])).max() <= tol[2] + tol[3], f"mean moment {M} N m, reference {want[2] + want[3]} N m"
    spread = min(abs(s[2] - want[0][2]) for s in steps)
    assert spread > 100 * tol[0], f"every step's F_z within {spread:.3g} N of the mean: the test would not tell a mean from one step"
    assert abs(want[0][2]) > 100 * tol[0], "the mean force is too close to zero to test anything"
    assert np.all(force.sample(sim) == 0.0), "a sample with no step since the last is zero"
    force.load_state(st)
    assert np.array_equal(force.sample(sim), F), "the interval's sums restored from state()"
    fresh = warpmps.Simulation(PlateInterval(), device=device, pressure_gradient="symmetric", gravity=(0.0, 0.0, -G))
    with pytest.raises(ConfigError, match="force_plate.*adds a stage"):
        check_members([fresh, fresh])
    with pytest.raises(ValueError, match="average = 'peak'"):
        SolidForce("plate", average="peak")


# ============================================================================= diagnostics API
def test_solid_force_series_and_shared_pass(device):
    """Named series, units, one kernel pass per sample time shared by all four series whatever
    their order, parts summing to the total, DeckForce's names and values, slope rotation, and a
    missing solid's error naming the known ones."""
    sim = plate_sim(device, "symmetric")
    names = [d.name for d in sim.diagnostics]
    assert names == ["force_plate", "force_plate_moment", "force_plate_water", "force_plate_logs", "particles_escaped", "escaped_mass"]
    assert [d.units for d in sim.diagnostics][:4] == ["N", "N m", "N", "N"]
    f = diag(sim, "force_plate")
    before = f._pass._count
    vals = {d.name: d.sample(sim) for d in reversed(sim.diagnostics)}
    assert f._pass._count == before + 1, "one kernel pass for the four series"
    assert np.array_equal(vals["force_plate"], vals["force_plate_water"] + vals["force_plate_logs"])
    assert np.all(vals["force_plate_logs"] == 0.0)
    assert len(sim.series["force_plate"]) == 1 and np.asarray(sim.series["force_plate_moment"][0]).shape == (3,)

    lo, hi = sim.solids["plate"]
    deck = DeckForce(lo, hi, 0.0)
    parts = deck.parts()
    assert [deck.name] + [p.name for p in parts] == ["deck_force", "deck_force_water", "deck_force_logs"]
    assert np.array_equal(deck.sample(sim), vals["force_plate"])
    assert np.array_equal(parts[0].sample(sim), vals["force_plate_water"]) and np.array_equal(parts[1].sample(sim), vals["force_plate_logs"])
    assert np.array_equal(DeckForce(lo, hi, 0.0, "water").sample(sim), vals["force_plate_water"])
    assert SolidForce((lo, hi)).name == f"force_{lo}_{hi}" and len(SolidForce("plate", parts=False).series()) == 2

    th = 0.3
    tilted = SolidForce("plate", slope_angle=th, moment_about=(0.08, 0.08, 0.0)).series()
    Ft, Mt = tilted[0].sample(sim), tilted[1].sample(sim)
    rot = np.array([[math.cos(th), 0.0, math.sin(th)], [0.0, 1.0, 0.0], [-math.sin(th), 0.0, math.cos(th)]])
    assert np.allclose(Ft, rot @ vals["force_plate"], rtol=1e-12, atol=0) and np.allclose(Mt, rot @ vals["force_plate_moment"], rtol=1e-12, atol=1e-12)

    with pytest.raises(ValueError, match="'deck'.*'plate'"):
        SolidForce("deck").sample(sim)
    # ids that hold no particle, or only water, used to give a force of exactly 0 at every sample
    n = sim.particle_count
    with pytest.raises(ValueError, match=rf"ids \(100000, 100010\) hold no particle of this scene .*id_hi <= {n}\)"):
        SolidForce((100000, 100010)).sample(sim)
    with pytest.raises(ValueError, match=r"ids \(0, 10\) are water particles only"):
        SolidForce((0, 10)).sample(sim)  # the scene's first particles are its water block
    with pytest.raises(ValueError, match=r"allowed 0 <= id_lo < id_hi"):
        SolidForce((lo, lo))
    with pytest.raises(ValueError, match="name = 'a/b'"):
        SolidForce("plate", name="a/b")  # '/' would nest HDF5 groups in the run file's series


def test_blockage_names():
    """Blockage takes its series names; LogsNearDeck keeps the bridge's names and range."""
    b = Blockage(2.0, 0.5, -0.1, 1.1, 0.6, 0.02, 0.3, ratio_name="ratio_a", count_name="count_a")
    assert [d.name for d in b.series()] == ["ratio_a", "count_a"] and (b.x0, b.x1) == (1.5, 2.0)
    old = LogsNearDeck(2.0, 0.5, -0.25, 1.0, 0.5, 0.25, 0.3)
    assert [d.name for d in old.diagnostics()] == ["projected_area_ratio", "logs_in_range"]
    assert (old.x0, old.x1, old.y0, old.ny, old.nz, old.d, old.flow_area) == (1.5, 2.0, -0.25, 5, 2, 0.25, 0.3)

"""Kernel tests for solid contact, eq. 9 friction and the rigid-body stages (warpmps/kernels/contact.py,
friction.py, rigid.py), every kernel launched through warpmps.ops, against the brute-force float64
NumPy references of tests/reference_rigid.py (written from the kernels' docstring equations).

Contact / friction clouds: as in tests/test_kernels.py, a jittered lattice (spacing 0.5 d0, jitter
+-0.1 d0 per axis, so no pair is closer than 0.3 d0) at (-0.3, -1.2, -0.05), diameters drawn from
{0.29, 0.35, 0.7, 1.0, 1.3} d0 (d0 = 0.1 m), kinds mixed (fluid, wall, dummy, rigid, small_rigid,
small_wall), the rigid and small_rigid particles split among 3 bodies (one density each, registered
with SceneBuilder.add_body at random orientations, so that the model has the body masses M_b, rest
offsets s_i and pseudo-inverse inertias I_body^+ that the contact mass
m_i(t) = 1 / (N_b (1/M_b + (r_i x t) . I_w^+ (r_i x t))), r_i = R_b s_i, I_w^+ = R_b I_body^+ R_b^T needs,
passed as ops.body_arrays), random velocities for every particle (the docstrings use u_j of boundary
particles too). Most pairs with a large particle overlap (r < d_ij = (d_i + d_j) / 2). The model
has spare capacity, and the inactive slots are moved INTO the cloud with huge velocities (they are
of kind dummy, so a kernel that used them would add contacts); outputs are pre-filled with a
sentinel, which inactive slots must keep. The contact and friction kernels get the reference N_b
(contact_count is checked on its own, exactly), so that each kernel is tested apart. The references
take the kernels' float32 body inputs (rest offsets, poses, masses, inertias); the tests show that
dropping the rotation term, ignoring R_b, or taking friction's cap mass along e_ij instead of the slip
would each change the answer far beyond the tolerance.

Rigid-body scenes: bodies made with SceneBuilder.add_body (a box, a collinear line, a small log with
small_rigid root particles) at random orientations and velocities, non-body particles between them
in the slot order, and a last body whose particles all sit in slots >= particle_count (inactive).

Tolerances (same convention as tests/test_kernels.py). Each reference returns per particle (or per
body) ``scale`` = the sum of the magnitudes of what the float32 kernel adds up (the contact weight
d_ij / r - 1 counted as the d_ij / r it is computed from). Float32 rounding of a sum of N <= ~250
terms is bounded by N * 6e-8 * scale (~1.5e-5 * scale), so sums are checked with
|kernel - reference| <= RTOL_SUM * scale, RTOL_SUM = 1e-4. Point-wise formulas (the per-body update,
the scatter: fewer than ~50 float32 operations, each output a short dot product) are checked with
RTOL_POINT = 1e-5 of their scale. A wrong factor, sign, neighbour or order gives errors of order
1e-2 .. 1 of the scale (every test also asserts that its answer is far from trivial). The damping
term makes the contact force jump at r = d_ij, so every cloud is checked to have no pair within
BAND = 1e-6 m + 1e-6 r of d_ij (float32 distance error ~1e-7 m).

test_friction_no_reversal_body[line_end] (formerly a strict xfail: the cap ignored the rotation an
off-centre contact gives its body) passes with the effective contact mass. test_finalize_requires_bodies
checks that SceneBuilder.finalize rejects rigid / small_rigid particles of no registered body.

Known bug, kept as a strict xfail: test_friction_no_reversal_multi_contact[yaw] (friction.py's claim
that a body's N_b contacts together never reverse a slip fails for a turning body with several
contacts; see the test).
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
from warpmps.bodies import BodyShape, LogParams, box_shape, line_shape, log_shape
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.solver import contact_params as solver_contact_params
from warpmps.model import KIND_NAMES

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from helpers import SENTINEL, assert_close, assert_untouched, clear_of, f32, make_grid, sentinel_vec3  # noqa: E402
import reference_rigid as ref  # noqa: E402

D0 = 0.1
C = 20.0
FACTORS = np.array([0.29, 0.35, 0.7, 1.0, 1.3])
KINDS = np.array(["fluid", "wall", "dummy", "rigid", "small_rigid", "small_wall"])
KIND_P = np.array([0.2, 0.15, 0.1, 0.3, 0.15, 0.1])
CENTRE = np.array([-0.3, -1.2, -0.05])
RTOL_SUM = 1e-4  # float32 sums (neighbour sums, atomic per-body reductions), relative to their magnitude scale
RTOL_POINT = 1e-5  # float32 point-wise formulas (< ~50 operations), relative to their scale (~100 ulp)
NO_TRIP = 2147483647  # guard key meaning "no trip" (warpmps.kernels.common.NO_TRIP)


def solver_config():
    """The contact constants are set here, not taken from the defaults, so that the tests keep their
    meaning when a default changes; zeta = 0.5 makes the normal damping a large part of the force."""
    return SolverConfig(sound_speed=C, contact_stiffness=1.0, contact_damping=0.5, friction_mu=0.25, friction_gamma=0.2)


# ============================================================================= clouds (contact, friction)
@dataclass
class Cloud:
    x: np.ndarray  # [N, 3] float32-exact, m
    kind: np.ndarray  # [N] names
    d: np.ndarray  # [N] float32-exact, m
    rho: np.ndarray  # [N] float32-exact, kg/m^3 (one density per body)
    v: np.ndarray  # [N, 3] float32-exact, m/s
    body: np.ndarray  # [N] body index 0 .. K-1 for body particles, -1 for the others

    @property
    def n(self):
        return len(self.x)

    @property
    def m(self):
        return ref.masses(self.d, self.rho)

    @property
    def body_count(self):
        return int(self.body.max()) + 1 if np.any(self.body >= 0) else 0

    @property
    def body_mass(self):
        """M_b = sum of its particles' masses rho d^3 (kg)."""
        return np.array([self.m[self.body == k].sum() for k in range(self.body_count)])

    def take(self, idx):
        return Cloud(self.x[idx], self.kind[idx], self.d[idx], self.rho[idx], self.v[idx], self.body[idx])


def contact_distance(c):
    return 0.5 * (c.d[:, None] + c.d[None, :])


def make_cloud(seed, shape=(5, 5, 5), kinds=KINDS, kind_p=KIND_P, v_scale=1.0, bodies=3):
    """Jittered lattice of mixed sizes and kinds, the body particles split among ``bodies`` bodies (one
    density each), random velocities for all; no pair within BAND of its contact distance (the seed is
    advanced until none is)."""
    for attempt in range(100):
        rng = np.random.default_rng(seed + 7919 * attempt)
        idx = np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1).reshape(-1, 3)
        base = (idx - (np.asarray(shape) - 1) / 2.0) * (0.5 * D0)
        x = CENTRE + base + rng.uniform(-0.1 * D0, 0.1 * D0, base.shape)
        n = len(x)
        kind = rng.choice(kinds, size=n, p=kind_p)
        d = D0 * rng.choice(FACTORS, size=n)
        is_body = np.isin(kind, ref.BODY)
        body = np.where(is_body, rng.integers(0, bodies, n), -1).astype(np.int32)
        rho = np.where(is_body, rng.uniform(500.0, 900.0, bodies)[np.maximum(body, 0)], 1000.0)
        v = rng.normal(0.0, v_scale, (n, 3))
        cloud = Cloud(f32(x), kind, f32(d), f32(rho), f32(v), body)
        if clear_of(cloud.x, [contact_distance(cloud)]) and len(set(body[is_body])) == bodies:
            return cloud
    raise RuntimeError("no clear cloud found")


@dataclass
class Setup:
    model: object
    state: object
    cloud: Cloud  # the cloud in the model's slot order
    perm: np.ndarray  # slot s holds particle perm[s] of the cloud as given
    x: wp.array  # positions passed to the kernels (inactive slots moved into the cloud)
    v: wp.array  # velocities passed to the kernels (inactive slots: huge)
    grid: wp.HashGrid
    n: int
    cap: int
    bodies: ref.Bodies  # the kernels' BodyArrays inputs (float32 values) for the references


def setup(cloud, device, config, spare=24, seed=1, orient=True):
    """Model of the cloud: non-body particles with add_particles, each body with add_body, so that the
    model knows the body masses, rest offsets and inertias the contact mass needs. With ``orient`` each
    body gets a random orientation R_b (its shape is R_b^T (x - c), placed at c with R_b, so that its
    particles sit at the cloud's positions): the contact mass must then rotate s_i and I_body^+."""
    b = SceneBuilder(D0, rho0=config.rho0)
    rng_q = np.random.default_rng(seed + 1000)
    order = []
    for i in np.nonzero(cloud.body < 0)[0]:
        b.add_particles(cloud.x[i], str(cloud.kind[i]), diameter=cloud.d[i], density=cloud.rho[i], velocity=cloud.v[i])
        order.append(i)
    for k in range(cloud.body_count):
        sel = np.nonzero(cloud.body == k)[0]
        assert len(sel) and np.all(cloud.rho[sel] == cloud.rho[sel[0]])
        q = random_quat(rng_q) if orient else np.array([0.0, 0.0, 0.0, 1.0])
        c = cloud.x[sel].mean(0)
        shape = BodyShape((cloud.x[sel] - c) @ ref.quat_to_matrix(q), cloud.kind[sel], cloud.d[sel], float(cloud.rho[sel[0]]))
        assert b.add_body(shape, position=c, orientation=q) == k
        for name in np.unique(cloud.kind[sel]):  # add_body appends a shape's particles kind by kind
            order += list(sel[cloud.kind[sel] == name])
    perm = np.array(order)
    mc = cloud.take(perm)
    model, state = b.finalize(config, C, device, capacity=cloud.n + spare, overlap_fraction=None)  # the cloud overlaps by design
    n, cap = cloud.n, model.capacity
    assert cap == n + spare and int(state.particle_count.numpy()[0]) == n and model.body_count == cloud.body_count
    # the inputs the kernels see are exactly the cloud's (float32) values
    assert np.array_equal(model.particle_kind.numpy()[:n], [KIND_NAMES[k] for k in mc.kind])
    assert np.array_equal(model.particle_diameter.numpy()[:n], mc.d.astype(np.float32))
    assert np.array_equal(model.particle_density.numpy()[:n], mc.rho.astype(np.float32))
    assert np.array_equal(model.particle_body.numpy()[:n], mc.body)
    np.testing.assert_allclose(model.body_mass, mc.body_mass, rtol=1e-12)
    x = state.particle_x.numpy()
    np.testing.assert_allclose(x[:n], mc.x, rtol=0, atol=1e-6)  # the rotated shape is placed back (float32)
    x[:n] = mc.x  # the kernels see exactly the cloud's positions
    K = model.body_count
    bodies = ref.Bodies(rest=model.particle_rest.numpy()[:n].astype(np.float64), q=state.body_q.numpy()[:K].astype(np.float64),
                        mass=model.body_mass_array.numpy()[:K].astype(np.float64),
                        inv_inertia=model.body_inv_inertia.numpy()[:K].astype(np.float64))
    # the poses and rest offsets describe the cloud: x_i = p_b + R_b s_i (float32 storage)
    for k in range(K):
        sel = mc.body == k
        np.testing.assert_allclose(bodies.q[k, :3] + bodies.rest[sel] @ ref.quat_to_matrix(bodies.q[k, 3:]).T, mc.x[sel], rtol=0, atol=2e-6)
        if orient:
            assert np.linalg.norm(ref.quat_to_matrix(bodies.q[k, 3:]) - np.eye(3)) > 0.5  # far from the identity
    v = np.full((cap, 3), 50.0, np.float32)
    v[:n] = mc.v
    if spare:
        rng = np.random.default_rng(seed)
        x[n:] = mc.x[rng.integers(0, n, spare)] + rng.uniform(-0.2 * D0, 0.2 * D0, (spare, 3))
    xw = wp.array(x, dtype=wp.vec3, device=device)
    vw = wp.array(v, dtype=wp.vec3, device=device)
    return Setup(model, state, mc, perm, xw, vw, make_grid(model, xw), n, cap, bodies)


def contact_params(model, cfg):
    """ContactParams exactly as the solver fills them."""
    return solver_contact_params(model, cfg)


def ref_constants(model, cfg):
    """The same constants in float64 for the references."""
    return dict(pressure_scale=cfg.contact_stiffness * cfg.rho0 * model.sound_speed**2, area_factor=cfg.friction_gamma * math.pi,
                damping_ratio=cfg.contact_damping)


def relative_change(a, b, scale):
    """Largest |a - b| of a particle relative to its scale (to show a variant of the reference differs)."""
    return float(np.max(np.abs(a - b).max(1) / np.maximum(scale, 1e-30)))


def assert_not_variant(got, want, scale, variants, what):
    """Each wrong variant of the reference (name -> its answer) differs from the reference by more than
    10 times the tolerance RTOL_SUM of the scale, and the kernel's answer (already checked against the
    reference) lies at least 20 times closer to the reference than to the variant: the check sees the
    difference."""
    err = relative_change(got, want, scale)
    for name, other in variants.items():
        change = relative_change(other, want, scale)
        assert change > 10 * RTOL_SUM, f"{what}: variant '{name}' changes the answer by only {change:.3g} of the scale"
        assert err < 0.05 * change, f"{what}: kernel error {err:.3g} not far below variant '{name}' change {change:.3g}"


def ref_counts(s):
    """The kernels' BodyArrays (ops.body_arrays) with N_b of the reference, as the int32 array the contact
    and friction kernels take (so that they are tested apart from contact_count, which test_contact_count
    checks), and the state's poses. Returns (BodyArrays, the N_b array it holds)."""
    c = s.cloud
    nb = ref.contact_counts(c.x, c.d, c.kind, c.body, s.model.body_count)
    counts = wp.array(nb.astype(np.int32), dtype=wp.int32, device=s.model.device)
    return ops.body_arrays(s.model, s.state.body_q, counts), counts


def run_contact(s, cfg, device):
    out = sentinel_vec3(s.cap, device)
    bodies, _counts = ref_counts(s)  # _counts keeps the array alive during the launch
    ops.launch_contact(s.model, s.grid, s.state.particle_count, contact_params(s.model, cfg), bodies, s.x, s.v, out)
    return out


def run_friction(s, cfg, device, dt):
    out = sentinel_vec3(s.cap, device)
    bodies, _counts = ref_counts(s)
    ops.launch_friction(s.model, s.grid, s.state.particle_count, contact_params(s.model, cfg), wp.array([dt, dt], dtype=float, device=device),
                        bodies, s.x, s.v, out)
    return out


def ref_contact(s, cfg, **kw):
    c = s.cloud
    return ref.contact(c.x, c.v, c.d, c.kind, c.rho, c.body, s.bodies, **ref_constants(s.model, cfg), **kw)


def ref_friction(s, cfg, dt, **kw):
    c = s.cloud
    return ref.friction(c.x, c.v, c.d, c.kind, c.rho, c.body, s.bodies, dt=float(np.float32(dt)), mu=cfg.friction_mu,
                        **ref_constants(s.model, cfg), **kw)


# ============================================================================= contact
def test_contact_count(device):
    """N_b, the number of contact pairs of each body (an atomic sum), against the reference: exact."""
    cfg = solver_config()
    s = setup(make_cloud(13), device, cfg)
    counts = wp.full(s.model.body_count, 777, dtype=wp.int32, device=device)  # launch_contact_count zeroes it first
    ops.launch_contact_count(s.model, s.grid, s.state.particle_count, contact_params(s.model, cfg), s.x, counts)
    c = s.cloud
    want = ref.contact_counts(c.x, c.d, c.kind, c.body, s.model.body_count)
    assert np.all(want >= 20)
    np.testing.assert_array_equal(counts.numpy(), want)
    # pairs of one body and fluid neighbours do not count
    for variant in ("same_body", "fluid"):
        assert np.any(ref.contact_counts(c.x, c.d, c.kind, c.body, s.model.body_count, **{variant: True}) != want), variant


def test_contact_pair_values(device):
    """Hand-computed contact forces of isolated pairs (1 m apart), which also check the reference,
    including contact masses with the rotation term (bodies at random orientations: the hand values are
    world-frame geometry, which the orientation must not change)."""
    cfg = solver_config()
    P = cfg.contact_stiffness * cfg.rho0 * C**2  # 4e5 Pa
    A = cfg.friction_gamma * math.pi * 0.1**2  # d_ij = 0.1 m
    kn = P * A / 0.1
    zeta = cfg.contact_damping
    o = np.array([0.25, 0.375, 0.125])  # positions and distances exact in binary, so float32 changes nothing
    ex = np.array([1.0, 0.0, 0.0])
    r1, r5, r6 = 0.078125, 0.03125, 0.109375
    # pair 1: rigid of body 0 approaching a wall at r = r1 at 1 m/s
    # pair 2: the same, separating at 10 m/s: the damped force would pull, so it is zero
    # pair 3: rigid of body 0 against rigid of body 1 (0.5 kg) at r1, at rest
    # pair 4: two particles of body 2 at r1, and a fluid particle at 0.0625 m: no contact
    # pair 5: a small_rigid (d = 0.03, body 3) against a small_wall (d = 0.05) at r5 < d_ij = 0.04
    # pair 6: rigid of body 0 against a dummy at r6 > d_ij = 0.1: no contact
    # (body 0's particles lie on the x axis, the normal of its contacts: r_i x e = 0, no rotation term)
    # pair 7: particle A of body 4, a dumbbell along y (two 0.7 kg particles at +-0.25 m from its centre),
    #         approaching a wall along x at 1 m/s: r_A x e = 0.25 z, so the rotation term counts
    # pair 8: particle C of dumbbell body 5 (along y, 0.5 kg particles) against particle E of dumbbell body 6
    #         (along z, 0.7 kg particles), approaching each other at 2 m/s along x
    x = [o, o + r1 * ex,
         o + [1, 0, 0], o + [1 + r1, 0, 0],
         o + [2, 0, 0], o + [2 + r1, 0, 0],
         o + [3, 0, 0], o + [3 + r1, 0, 0], o + [3, 0.0625, 0],
         o + [4, 0, 0], o + [4, r5, 0],
         o + [5, 0, 0], o + [5 + r6, 0, 0],
         o + [6, 0, 0], o + [6, 0.5, 0], o + [6 + r1, 0, 0],
         o + [7, 0, 0], o + [7, 0.5, 0], o + [7 + r1, 0, 0], o + [7 + r1, 0, 0.5]]
    kind = ["rigid", "wall", "rigid", "wall", "rigid", "rigid", "rigid", "rigid", "fluid", "small_rigid", "small_wall", "rigid", "dummy",
            "rigid", "rigid", "wall", "rigid", "rigid", "rigid", "rigid"]
    d = [0.1] * 9 + [0.03, 0.05] + [0.1] * 9
    rho = [700, 1000, 700, 1000, 700, 500, 700, 700, 1000, 800, 1000, 700, 1000, 700, 700, 1000, 500, 500, 700, 700]
    body = [0, -1, 0, -1, 0, 1, 2, 2, -1, 3, -1, 0, -1, 4, 4, -1, 5, 5, 6, 6]
    N = len(x)
    v = np.zeros((N, 3))
    v[0] = [1.0, 0, 0]
    v[2] = [-10.0, 0, 0]
    v[8] = [0, -3.0, 0]
    v[13] = [1.0, 0, 0]
    v[16] = [1.0, 0, 0]
    v[18] = [-1.0, 0, 0]
    cloud = Cloud(f32(x), np.array(kind), f32(d), f32(rho), f32(v), np.array(body, np.int32))
    s = setup(cloud, device, cfg, spare=4)
    # contact masses: body 0 (4 particles of 0.7 kg) has 3 contacts, body 1 (0.5 kg) 1, body 3 1
    s0, s1 = 4 * 0.7 / 3, 0.5
    fa = P * (0.1 / r1 - 1) * A  # 703.7 N
    f1 = fa + 2 * zeta * math.sqrt(kn * s0) * 1.0  # approaching: u_n = -1 m/s adds damping
    assert fa - 2 * zeta * math.sqrt(kn * s0) * 10.0 < 0  # separating fast: would pull
    d5, A5 = 0.04, cfg.friction_gamma * math.pi * 0.04**2
    f5 = P * (d5 / r5 - 1) * A5
    m5 = 800 * 0.03**3
    # dumbbells: 1/m = 1/M + (r x e)^2 / I with |r x e| = 0.25 m, I = 2 m_p 0.25^2 about the axis r x e
    m_a = 1 / (1 / 1.4 + 0.25**2 / (2 * 0.7 * 0.25**2))  # = 0.7 kg (1.4 kg without the rotation term)
    m_c = 1 / (1 / 1.0 + 0.25**2 / (2 * 0.5 * 0.25**2))  # = 0.5 kg
    m_e = 1 / (1 / 1.4 + 0.25**2 / (2 * 0.7 * 0.25**2))  # = 0.7 kg
    m_ce = m_c * m_e / (m_c + m_e)
    f7 = fa + 2 * zeta * math.sqrt(kn * m_a) * 1.0
    f8 = fa + 2 * zeta * math.sqrt(kn * m_ce) * 2.0
    want = np.zeros((N, 3))
    want[0] = -f1 / 0.7 * ex  # the force acts on the particle: a = F / m_i
    want[4] = -fa / 0.7 * ex  # at rest: no damping, so the contact masses s0, s1 do not enter
    want[5] = fa / s1 * ex
    want[9] = -f5 / m5 * np.array([0, 1.0, 0])
    want[13] = -f7 / 0.7 * ex
    want[16] = -f8 / 0.5 * ex
    want[18] = f8 / 0.7 * ex
    np.testing.assert_array_equal(ref.contact_counts(cloud.x, cloud.d, cloud.kind, cloud.body, 7), [3, 1, 0, 1, 1, 1, 1])
    # the reference itself (on the model's float32 rest offsets, poses, inertias)
    sc = s.cloud
    res = ref.contact(sc.x, sc.v, sc.d, sc.kind, sc.rho, sc.body, s.bodies, **ref_constants(s.model, cfg))
    got_ref = np.empty((N, 3))
    got_ref[s.perm] = res["a"]
    np.testing.assert_allclose(got_ref, want, rtol=1e-6, atol=1e-3)
    # without the rotation term the dumbbells' damping would differ by sqrt(2) (body 0's pairs not at all)
    flat = np.empty((N, 3))
    flat[s.perm] = ref.contact(sc.x, sc.v, sc.d, sc.kind, sc.rho, sc.body, s.bodies, rotation=False, **ref_constants(s.model, cfg))["a"]
    for i, mrot, mflat in ((13, m_a, 1.4), (16, m_ce, 1.0 * 1.4 / 2.4), (18, m_ce, 1.0 * 1.4 / 2.4)):
        un = 1.0 if i == 13 else 2.0
        diff = 2 * zeta * math.sqrt(kn) * un * (math.sqrt(mflat) - math.sqrt(mrot)) / (0.7 if i != 16 else 0.5)
        assert np.abs(flat[i] - got_ref[i]).max() == pytest.approx(diff, rel=1e-5) and diff > 20.0
    np.testing.assert_allclose(flat[[0, 4, 5, 9]], got_ref[[0, 4, 5, 9]], rtol=1e-9)
    out = run_contact(s, cfg, device)
    got = np.empty((N, 3))
    got[s.perm] = out.numpy()[:N]  # back to the order above
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-3)  # a few float32 operations
    assert np.all(got[[1, 2, 3, 6, 7, 8, 10, 11, 12, 14, 15, 17, 19]] == 0.0)
    assert_untouched(out, N, "contact")


def test_contact(device):
    cfg = solver_config()
    s = setup(make_cloud(3, v_scale=2.0), device, cfg)
    cloud = s.cloud
    out = run_contact(s, cfg, device)
    res = ref_contact(s, cfg)
    want, scale = res["a"], res["scale"]
    is_body = np.isin(cloud.kind, ref.BODY)
    # the cloud is not trivial: many contacts, some with the normal force clamped at zero (separating fast)
    touch = res["touch"]
    assert np.count_nonzero(touch) >= 100 and np.count_nonzero(touch & (res["raw"] < 0)) >= 5
    assert np.count_nonzero(np.linalg.norm(want, axis=1) > 0) >= 0.8 * np.count_nonzero(is_body)
    for kj in ("wall", "dummy", "small_wall", "rigid", "small_rigid"):  # every kind of partner takes part
        assert np.any(touch[:, cloud.kind == kj]), kj
    # pairs inside one body and fluid neighbours are left out: including either would change the answer
    for variant in ("same_body", "fluid"):
        other = ref_contact(s, cfg, **{variant: True})["a"]
        assert relative_change(other, want, scale) > 1e-2, variant
    got = out.numpy()
    assert np.all(got[: s.n][~is_body] == 0.0), "non-body particles must get a zero contact acceleration"
    assert_close(got[: s.n], want, scale, RTOL_SUM, "contact", cloud.kind)
    # the contact mass's rotation term, and its world frame (R_b s_i, R_b I^+ R_b^T), matter (through the
    # normal damping): dropping the term, or ignoring the bodies' orientations, would be seen
    assert_not_variant(got[: s.n], want, scale, {"no rotation term": ref_contact(s, cfg, rotation=False)["a"],
                                                 "body frame": ref_contact(s, cfg, frame="body")["a"]}, "contact")
    assert_untouched(out, s.n, "contact")
    # momentum: body-body forces cancel, so the net force on the bodies is the sum of the boundary forces
    m = cloud.m
    net = (m[:, None] * got[: s.n]).sum(0)
    boundary = np.isin(cloud.kind, ref.BOUNDARY)
    from_walls = res["F"][:, boundary].sum((0, 1))
    body_body = res["F"][:, is_body].sum((0, 1))
    mag = (m * scale).sum()  # float32 sum of sums: RTOL_SUM of the total magnitude
    assert np.abs(from_walls).max() > 30 * RTOL_SUM * mag  # the boundaries push the bodies: far above the tolerance below
    assert np.abs(body_body).max() < 1e-9 * mag  # antisymmetry of the reference (float64)
    np.testing.assert_allclose(net, from_walls, rtol=0, atol=RTOL_SUM * mag)


def test_contact_friction_momentum(device):
    """A scene of body particles (3 bodies) and fluid, no boundary particles: contact and friction
    forces are antisymmetric, so sum_i m_i a_i = 0 (to float32 round-off of the magnitude)."""
    cfg = solver_config()
    s = setup(make_cloud(5, kinds=np.array(["fluid", "rigid", "small_rigid"]), kind_p=np.array([0.3, 0.5, 0.2])), device, cfg)
    m = s.cloud.m
    dt = 2.0e-3
    for name, out, res in [("contact", run_contact(s, cfg, device), ref_contact(s, cfg)),
                           ("friction", run_friction(s, cfg, device, dt), ref_friction(s, cfg, dt))]:
        got = out.numpy()[: s.n]
        mag = (m * res["scale"]).sum()
        f_abs = np.abs(m[:, None] * got).sum()
        assert f_abs > 100 * RTOL_SUM * mag, name  # the forces are far above the tolerance of their sum
        net = (m[:, None] * got).sum(0)
        assert np.abs(net).max() <= RTOL_SUM * mag, f"{name}: net force {net} N, magnitude {mag:.4g} N"  # float32 sums
        assert_close(got, res["a"], res["scale"], RTOL_SUM, name, s.cloud.kind)


# ============================================================================= friction
@pytest.mark.parametrize("regime", ["mixed", "capped", "uncapped"])
def test_friction(device, regime):
    """Eq. 9 with the no-reversal cap min(mu N, m_ij |xi| / dt): regime "mixed" (both), "capped"
    (tiny slip, 1e-4 m/s: the cap binds at every pair), "uncapped" (dt = 1e-7 s: mu N binds)."""
    cfg = solver_config()
    dt = {"mixed": 2.0e-3, "capped": 2.0e-3, "uncapped": 1.0e-7}[regime]
    s = setup(make_cloud(7, v_scale=1.0e-4 if regime == "capped" else 1.0), device, cfg)
    out = run_friction(s, cfg, device, dt)
    res = ref_friction(s, cfg, dt)
    want, scale = res["a"], res["scale"]
    live = res["touch"] & (np.linalg.norm(res["slip"], axis=2) > 0) & (res["F"] != 0).any(2)
    n_capped, n_live = np.count_nonzero(res["capped"]), np.count_nonzero(live)
    assert n_live >= 100
    if regime == "mixed":
        assert 10 <= n_capped <= n_live - 10
    elif regime == "capped":
        assert n_capped == n_live
    else:
        assert n_capped == 0
    is_body = np.isin(s.cloud.kind, ref.BODY)
    for variant in ("same_body", "fluid"):
        other = ref_friction(s, cfg, dt, **{variant: True})["a"]
        assert relative_change(other, want, scale) > 1e-2, variant
    if regime != "uncapped":  # the cap matters: without it the answer differs
        assert relative_change(ref_friction(s, cfg, 1e-30)["a"], want, scale) > 1e-2
    got = out.numpy()
    assert np.all(got[: s.n][~is_body] == 0.0), "non-body particles must get a zero friction acceleration"
    assert_close(got[: s.n], want, scale, RTOL_SUM, f"friction {regime}", s.cloud.kind)
    # the contact masses matter: with the rotation term, in the world frame, and (where the cap binds) the
    # cap's along the slip; where mu N binds, through the normal force's damping
    variants = {"no rotation term": dict(rotation=False), "body frame": dict(frame="body")}
    if regime != "uncapped":
        variants["cap mass along the normal"] = dict(cap_direction="normal")
    assert_not_variant(got[: s.n], want, scale, {k: ref_friction(s, cfg, dt, **kw)["a"] for k, kw in variants.items()}, f"friction {regime}")
    assert_untouched(out, s.n, "friction")


def test_friction_no_reversal(device):
    """Isolated pairs (0.5 m apart) of one-particle bodies (so that particle and body move alike) against a
    wall particle or against another one-particle body, with slips from 1e-6 to 10 m/s. One step of the
    friction impulse dt a never reverses the tangential slip; where the cap binds it stops it; elsewhere
    it reduces it by dt mu N / m_ij."""
    cfg = solver_config()
    dt = 2.0e-3
    rng = np.random.default_rng(12)
    slips = np.geomspace(1e-6, 10.0, 16)
    x, kind, d, rho, v, body = [], [], [], [], [], []
    nb = 0
    for k, slip in enumerate(slips):
        for partner in ("wall", "rigid"):
            o = np.array([-2.0 + 0.5 * k, 1.0 if partner == "wall" else -1.0, 0.3])
            e = rng.normal(size=3)
            e /= np.linalg.norm(e)
            t = np.cross(e, rng.normal(size=3))
            t /= np.linalg.norm(t)
            xi = slip * t + 0.2 * slip * e  # relative velocity u_j - u_i: tangential slip plus a normal part
            dj = rng.choice([0.07, 0.1])
            r = rng.uniform(0.6, 0.95) * 0.5 * (0.1 + dj)  # in contact
            x += [o, o + r * e]
            kind += ["rigid", partner]
            d += [0.1, dj]
            if partner == "wall":
                rho += [700.0, 1000.0]
                v += [-xi, np.zeros(3)]
                body += [nb, -1]
                nb += 1
            else:
                rho += [700.0, 500.0]
                v += [-0.5 * xi, 0.5 * xi]
                body += [nb, nb + 1]
                nb += 2
    s = setup(Cloud(f32(x), np.array(kind), f32(d), f32(rho), f32(v), np.array(body, np.int32)), device, cfg, spare=0)
    cloud = s.cloud
    out = run_friction(s, cfg, device, dt)
    res = ref_friction(s, cfg, dt)
    a = out.numpy().astype(np.float64)
    assert np.all(a[cloud.kind == "wall"] == 0)
    v_new = cloud.v + float(np.float32(dt)) * a
    _, r = ref.pairs(cloud.x)
    np.fill_diagonal(r, np.inf)
    n_capped = 0
    for i in range(cloud.n):
        j = int(np.argmin(r[i]))  # the partner
        if cloud.kind[i] != "rigid" or (cloud.kind[j] == "rigid" and j < i):
            continue  # each pair once, from its first body particle
        e = (cloud.x[j] - cloud.x[i]) / r[i, j]
        tang = lambda u: u - np.dot(u, e) * e  # noqa: E731
        before = tang(cloud.v[j] - cloud.v[i])
        after = tang(v_new[j] - v_new[i])
        sl = np.linalg.norm(before)
        tol = 1e-5 * sl  # float32 rounding of a stopped slip (the pair's velocities are of the slip's size)
        along = np.dot(after, before) / sl
        assert along >= -tol, f"pair {i}: slip {sl:.3g} m/s reversed to {along:.3g} m/s"
        assert np.linalg.norm(after) <= sl + tol, f"pair {i}: slip grew"
        assert np.linalg.norm(after - along * before / sl) <= tol  # friction acts along the slip only
        if res["capped"][i, j]:
            n_capped += 1
            assert np.linalg.norm(after) <= tol, f"pair {i}: capped friction should stop the slip, left {np.linalg.norm(after):.3g}"
        else:
            fn = np.linalg.norm(res["F"][i, j])
            assert along == pytest.approx(sl - float(np.float32(dt)) * fn / res["mij"][i, j], rel=1e-4, abs=tol)
            assert along > 0
    assert 4 <= n_capped <= len(slips) * 2 - 4  # both regimes occur (26 of the 32 pairs are capped)


OBLIQUE_DIR = np.array([1.0, -0.4, 0.7]) / np.linalg.norm([1.0, -0.4, 0.7])


def body_step(model, state, cfg, dt, a_contact=None):
    """One step of the body stages with friction: contact_count -> friction -> rigid_sum -> rigid_update
    (no contact force unless ``a_contact``), from the state's particle velocities (the rigid ones).
    Returns (N_b, a_friction [cap, 3], U' [K, 3], L' [K, 3], q' [K, 7])."""
    dev, cap, K = model.device, model.capacity, model.body_count
    x, v = state.particle_x, state.particle_v
    grid = make_grid(model, x)
    cp = contact_params(model, cfg)
    dtw = wp.array([dt, dt], dtype=float, device=dev)
    counts = wp.zeros(K, dtype=wp.int32, device=dev)
    ops.launch_contact_count(model, grid, state.particle_count, cp, x, counts)
    a_f = sentinel_vec3(cap, dev)
    ops.launch_friction(model, grid, state.particle_count, cp, dtw, ops.body_arrays(model, state.body_q, counts), x, v, a_f)
    a_c = wp.zeros(cap, dtype=wp.vec3, device=dev) if a_contact is None else a_contact
    M, P, L = wp.zeros(K, dtype=float, device=dev), wp.zeros(K, dtype=wp.vec3, device=dev), wp.zeros(K, dtype=wp.vec3, device=dev)
    ops.launch_rigid_sum(model, state.particle_count, dtw, state.body_q, state.body_v, state.body_w, v, a_c, a_f, M, P, L)
    new = [wp.zeros(K, dtype=wp.transform, device=dev)] + [wp.zeros(K, dtype=wp.vec3, device=dev) for _ in range(3)]
    ops.launch_rigid_update(model, dtw, state.body_q, state.body_v, state.body_w, state.body_L, M, P, L, *new)
    return (counts.numpy(), a_f.numpy().astype(np.float64), new[1].numpy().astype(np.float64), new[3].numpy().astype(np.float64),
            new[0].numpy().astype(np.float64))


def rigid_point_velocity(q, U, L, inv_inertia, r):
    """U + omega x r with omega = R I_body^+ R^T L at the pose q (the body's velocity at the world offset r)."""
    R = ref.quat_to_matrix(q[3:])
    return U + np.cross(R @ inv_inertia @ R.T @ L, r)


@pytest.mark.parametrize("shape", ["particle", "line_end", "oblique"])
def test_friction_no_reversal_body(device, shape):
    """The docstring's claim at body level: a body touching one wall particle (N_b = 1) and sliding along it
    at 0.01 m/s (the cap binds), one step of contact_count -> friction -> rigid_sum -> rigid_update
    (friction only). The cap's impulse m_i(t) |xi| (t the slip direction) changes the contact point's
    velocity along t by exactly |xi|: the slip along t stops, never reverses. "particle": a one-particle
    body (it stops). "line_end": a 5-particle line along x touching the wall with its end particle
    (s = 2 d0, I = 10 m d0^2, M = 5 m: 1/M + s^2/I = 3/M, so m_i = M/3): the translation drops by a third
    and the body turns; with the translational mass M the slip would reverse to twice its size (the
    former bug). "oblique": the line at an oblique direction and orientation, the slip not along a
    principal axis: the impulse also changes the slip across t (by the effective-mass matrix K), which
    the test computes; the slip along t still stops. The contact point's new velocity is the body's new
    rigid velocity U' + omega' x r_i at the contact point r_i (the impulse's effect, before the pose moves)."""
    cfg = solver_config()
    slip, dt = 0.01, 2.0e-3
    b = SceneBuilder(D0, rho0=cfg.rho0)
    centre = np.array([0.25, 0.5, 0.125])
    rng = np.random.default_rng(31)
    if shape == "particle":
        body_shape, q, end = box_shape((D0, D0, D0), D0, 700.0), (0.0, 0.0, 0.0, 1.0), np.zeros(3)
    elif shape == "line_end":
        body_shape, q, end = line_shape(5, D0, 700.0), (0.0, 0.0, 0.0, 1.0), 2.0 * D0 * np.array([1.0, 0.0, 0.0])
    else:
        q = random_quat(rng)
        body_shape = line_shape(5, D0, 700.0, direction=OBLIQUE_DIR)
        end = ref.quat_to_matrix(q) @ (2.0 * D0 * OBLIQUE_DIR)
    if shape != "oblique":
        normal, vel = np.array([0.0, 0.0, -1.0]), np.array([0.0, slip, 0.0])
    else:  # the wall off a principal direction, the slip across it
        normal = np.array([0.3, -0.5, -0.8]) / np.linalg.norm([0.3, -0.5, -0.8])
        vel = np.cross(normal, [1.0, 0.0, 0.0])
        vel *= slip / np.linalg.norm(vel)
    b.add_body(body_shape, position=centre, orientation=q, velocity=vel)
    tip = centre + end
    wall = b.add_particles(tip + 0.09 * normal, "wall")  # r = 0.09 m < d_ij = 0.1 m from the contact particle
    model, state = b.finalize(cfg, C, device, capacity=b.count + 4)
    counts, a_f, U1, L1, _ = body_step(model, state, cfg, dt)
    assert int(counts[0]) == 1
    xs, v0 = state.particle_x.numpy().astype(np.float64), state.particle_v.numpy().astype(np.float64)
    j = wall.start
    i = int(np.argmin(np.linalg.norm(xs[:j] - tip, axis=1)))  # the contact particle
    e = (xs[j] - xs[i]) / np.linalg.norm(xs[j] - xs[i])
    tang = lambda u: u - np.dot(u, e) * e  # noqa: E731
    before = tang(v0[j] - v0[i])  # the wall is at rest: xi = -(u_i tangential)
    assert np.linalg.norm(before) == pytest.approx(slip, rel=1e-5)
    t = before / np.linalg.norm(before)
    q0 = state.body_q.numpy()[0].astype(np.float64)
    r_i = xs[i] - q0[:3]
    inv_i = model.body_inv_inertia.numpy()[0].astype(np.float64)
    R = ref.quat_to_matrix(q0[3:])
    Kmat = ref.effective_mass_matrix(r_i, R @ inv_i @ R.T, model.body_mass[0])
    m_eff = 1.0 / (t @ Kmat @ t)  # m_i(t), N_b = 1
    M = model.body_mass[0]
    # the friction impulse is the cap m_i(t) |xi| along t (mu N is far larger)
    res_mag = np.linalg.norm(a_f[i]) * float(model.particle_density.numpy()[i]) * float(model.particle_volume.numpy()[i]) * float(np.float32(dt))
    assert res_mag == pytest.approx(m_eff * slip, rel=1e-4)
    J = m_eff * slip * t
    np.testing.assert_allclose(U1[0], vel + J / M, rtol=0, atol=1e-5 * slip)  # the translation changes by J / M
    hand = {"particle": M, "line_end": M / 3.0}
    if shape in hand:
        assert m_eff == pytest.approx(hand[shape], rel=1e-5)
    u_new = rigid_point_velocity(q0, U1[0], L1[0], inv_i, r_i)
    after = tang(v0[j] - u_new)
    along = np.dot(after, t)
    assert along >= -1e-5 * slip, f"friction reversed the contact point's slip: {slip:.3g} -> {along:.3g} m/s along it"
    assert abs(along) <= 1e-4 * slip, f"the capped impulse should stop the slip along t, left {along:.3g} m/s"
    # the whole change of the contact point's velocity is K J (the slip across t included)
    np.testing.assert_allclose(v0[j] - u_new, v0[j] - v0[i] - Kmat @ J, rtol=0, atol=1e-4 * slip)
    across = np.linalg.norm(after - along * t)
    if shape == "oblique":
        assert across > 0.05 * slip  # K t is not along t here: the test sees the slip across t
    else:
        assert across <= 1e-4 * slip  # aligned with the principal axes: the slip stops entirely
    # the test is not vacuous: the translational mass M (the former cap) would reverse the slip of a line
    along_flat = slip - M * slip * (t @ Kmat @ t)
    if shape == "particle":
        assert along_flat == pytest.approx(0.0, abs=1e-9)
    elif shape == "line_end":
        assert along_flat == pytest.approx(-2.0 * slip, rel=1e-5)  # 1 - M (3/M)
    else:
        assert along_flat < -0.2 * slip


@pytest.mark.parametrize("motion", [
    "translate",
    pytest.param("yaw", marks=pytest.mark.xfail(strict=True, reason=(
        "BUG (friction.py docstring claim): 'the N_b contacts of a body together at most stop it, so friction never "
        "reverses the slip within a step' fails for a turning body with several contacts: each contact's cap "
        "m_i(t_i) |xi_i| / dt is sized by its own slip, and the impulses of the contacts with large slips also change "
        "the velocity at a contact with a small slip (through the body's translation and rotation), which they can "
        "reverse: here the end contact's slip 0.001 m/s becomes -0.0014 m/s"))),
])
def test_friction_no_reversal_multi_contact(device, motion):
    """A 5-particle line (along x, spacing d0, 0.7 kg particles: M = 3.5 kg, I = 10 m d0^2) lying on a row of
    5 wall particles (one below each, r = 0.09 m: N_b = 5), sliding along y at 0.01 m/s; one step of
    contact_count -> friction -> rigid_sum -> rigid_update (the cap binds everywhere). "translate": every
    contact has the same slip; its share m_i = 1 / (5 (1/M + s_i^2 / I)) sums to 0.6 M, so each contact's
    slip drops to 0.4 of itself (hand value), no reversal. "yaw": the body also turns at 0.045 rad/s about z,
    so the slips are 0.001 .. 0.019 m/s; the docstring's claim is that no contact's slip reverses."""
    cfg = solver_config()
    slip, dt = 0.01, 2.0e-3
    wz = 0.0 if motion == "translate" else 0.045
    centre = np.array([0.25, 0.5, 0.125])
    b = SceneBuilder(D0, rho0=cfg.rho0)
    b.add_body(line_shape(5, D0, 700.0), position=centre, velocity=(0.0, slip, 0.0), angular_velocity=(0.0, 0.0, wz))
    wall = b.add_particles(centre + np.array([[(k - 2) * D0, 0.0, -0.09] for k in range(5)]), "wall")
    model, state = b.finalize(cfg, C, device, capacity=b.count + 4)
    counts, a_f, U1, L1, _ = body_step(model, state, cfg, dt)
    assert int(counts[0]) == 5
    xs, v0 = state.particle_x.numpy().astype(np.float64), state.particle_v.numpy().astype(np.float64)
    q0 = state.body_q.numpy()[0].astype(np.float64)
    inv_i = model.body_inv_inertia.numpy()[0].astype(np.float64)
    e = np.array([0.0, 0.0, -1.0])
    tang = lambda u: u - np.dot(u, e) * e  # noqa: E731
    slips, alongs = [], []
    for j in range(wall.start, wall.stop):
        i = int(np.argmin(np.linalg.norm(xs[: wall.start] - (xs[j] - 0.09 * e), axis=1)))
        before = tang(v0[j] - v0[i])
        after = tang(v0[j] - rigid_point_velocity(q0, U1[0], L1[0], inv_i, xs[i] - q0[:3]))
        sl = np.linalg.norm(before)
        slips.append(sl)
        alongs.append(np.dot(after, before) / sl)
    slips, alongs = np.array(slips), np.array(alongs)
    if motion == "translate":
        np.testing.assert_allclose(slips, slip, rtol=1e-5)
        np.testing.assert_allclose(alongs, 0.4 * slip, rtol=0, atol=1e-5 * slip)  # hand value (see the docstring)
        np.testing.assert_allclose(U1[0], [0.0, 0.4 * slip, 0.0], rtol=0, atol=1e-5 * slip)
        # each contact's impulse is its share m_i |xi| (s_i = -2 .. 2 d0); without the rotation term the
        # shares would be M / 5 each, summing to M: every slip would stop exactly, not drop to 0.4
        M, inertia = 3.5, 10 * 0.7 * D0**2
        share = np.array([1.0 / (5 * (1 / M + (k * D0) ** 2 / inertia)) for k in range(-2, 3)])
        assert share.sum() == pytest.approx(0.6 * M)
        m_p = 700.0 * D0**3
        order = np.argsort(xs[: wall.start, 0])  # the line's particles from -x to +x
        impulse = np.linalg.norm(a_f[order], axis=1) * m_p * float(np.float32(dt))
        np.testing.assert_allclose(impulse, share * slip, rtol=1e-4)
    else:
        assert slips.min() == pytest.approx(0.001, rel=1e-3) and slips.max() == pytest.approx(0.019, rel=1e-3)
    assert np.all(alongs >= -1e-5 * slips), f"friction reversed a contact's slip: {slips} -> {alongs} m/s along each slip"


def test_friction_zero_dt(device):
    """dt = 0 (a batch after a guard trip): zero friction everywhere, inactive slots untouched."""
    cfg = solver_config()
    s = setup(make_cloud(9), device, cfg)
    out = run_friction(s, cfg, device, 0.0)
    assert np.all(out.numpy()[: s.n] == 0.0)
    assert_untouched(out, s.n, "friction dt = 0")
    # the same cloud with dt > 0 has friction (so the zero is the dt = 0 rule)
    assert np.abs(run_friction(s, cfg, device, 2.0e-3).numpy()[: s.n]).max() > 1.0


# ============================================================================= rigid bodies
def random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


@dataclass
class RigidScene:
    model: object
    state: object
    n: int  # active particles
    cap: int
    line: int  # index of the collinear body
    line_axis: np.ndarray  # its axis in the body frame
    inactive: int  # index of the body in inactive slots
    cfg: SolverConfig


LINE_DIR = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])


def rigid_scene(device, seed=0, spare=16):
    """Box, collinear line, small log (with small_rigid roots), non-body particles in between, and a last
    body in slots >= particle_count."""
    rng = np.random.default_rng(seed)
    cfg = solver_config()
    b = SceneBuilder(D0, rho0=cfg.rho0)
    b.add_particles(rng.uniform(-1.0, 1.0, (6, 3)), "fluid", velocity=rng.normal(size=(6, 3)))
    shapes = [box_shape((0.3, 0.2, 0.2), D0, 600.0), line_shape(5, D0, 800.0, direction=LINE_DIR),
              log_shape(LogParams(d0=D0, trunk_length=0.6, root_length=0.3), rho0=cfg.rho0)]
    for k, shape in enumerate(shapes):
        b.add_body(shape, position=rng.uniform(-1.0, 1.0, 3) + [2.0 * k, 0, 0], orientation=random_quat(rng),
                   velocity=rng.normal(0.0, 1.0, 3), angular_velocity=rng.normal(0.0, 2.0, 3))
        b.add_particles(rng.uniform(-1.0, 1.0, (3, 3)) + [2.0 * k, 3.0, 0], "wall")
    parked = box_shape((0.2, 0.2, 0.1), D0, 500.0)
    inactive = b.add_body(parked, position=(9.0, 0.0, 0.0), orientation=random_quat(rng), velocity=(0.3, -0.2, 0.1),
                          angular_velocity=(0.5, 1.0, -0.7))
    total = b.count
    n = total - len(parked.points)
    model, state = b.finalize(cfg, C, device, capacity=total + spare)
    state.particle_count.assign(np.array([n], np.int32))
    body = model.particle_body.numpy()
    assert np.all(body[n:total] == inactive) and np.all(body[:n] != inactive) and np.all(body[total:] == -1)
    kinds = model.particle_kind.numpy()[:n]
    assert np.any(kinds == 4) and np.any(body[:n] < 0)  # small_rigid particles and non-body particles are active
    return RigidScene(model, state, n, model.capacity, 1, LINE_DIR, inactive, cfg)


def particle_inputs(sc, rng, perturb=0.3, accel=5.0):
    """Particle velocities = rigid velocity at t + a random perturbation; random a_contact, a_friction;
    inactive slots: huge values (a kernel that summed them would fail)."""
    cap, n = sc.cap, sc.n
    v = sc.state.particle_v.numpy().astype(np.float64)  # the builder's rigid velocities (non-body: their own)
    v[:n] += rng.normal(0.0, perturb, (n, 3))
    v[n:] = 1.0e3
    a_c = rng.normal(0.0, accel, (cap, 3))
    a_f = rng.normal(0.0, accel, (cap, 3))
    a_c[n:] = 1.0e4
    a_f[n:] = -3.0e4
    return f32(v), f32(a_c), f32(a_f)


def body_arrays(sc):
    s = sc.state
    return [a.numpy().astype(np.float64) for a in (s.body_q, s.body_v, s.body_w, s.body_L)]


def vec3(a, device):
    return wp.array(np.asarray(a, np.float32), dtype=wp.vec3, device=device)


def run_rigid_sum(sc, device, dt, v, a_c, a_f):
    K = sc.model.body_count
    s = sc.state
    M = wp.full(K, SENTINEL, dtype=float, device=device)  # launch_rigid_sum zeroes its outputs first
    P = vec3(np.full((K, 3), SENTINEL), device)
    L = vec3(np.full((K, 3), SENTINEL), device)
    ops.launch_rigid_sum(sc.model, s.particle_count, wp.array([dt, dt], dtype=float, device=device), s.body_q, s.body_v, s.body_w,
                         vec3(v, device), vec3(a_c, device), vec3(a_f, device), M, P, L)
    return M, P, L


def test_rigid_sum(device):
    sc = rigid_scene(device, seed=1)
    rng = np.random.default_rng(2)
    dt = 0.02
    v, a_c, a_f = particle_inputs(sc, rng)
    M, P, L = run_rigid_sum(sc, device, dt, v, a_c, a_f)
    m = sc.model
    q, U, W, _ = body_arrays(sc)
    mass = ref.masses(m.particle_diameter.numpy(), m.particle_density.numpy())
    want = ref.rigid_sum(m.particle_body.numpy(), mass, m.particle_rest.numpy(), q, U, W, v, a_c, a_f, dt=float(np.float32(dt)), count=sc.n,
                         body_count=m.body_count)
    wM, wP, wL, sM, sP, sL = want
    K = m.body_count
    active = np.arange(K) != sc.inactive
    # the sums are far from zero (the perturbations and accelerations change each body's motion)
    assert np.all(np.abs(wP[active]).max(1) > 30 * RTOL_SUM * sP[active]) and np.all(np.abs(wL[active]).max(1) > 30 * RTOL_SUM * sL[active])
    assert_close(M.numpy(), wM, sM, RTOL_SUM, "rigid_sum mass")
    assert_close(P.numpy(), wP, sP, RTOL_SUM, "rigid_sum momentum change")
    assert_close(L.numpy(), wL, sL, RTOL_SUM, "rigid_sum angular momentum change")
    np.testing.assert_allclose(M.numpy()[active], m.body_mass[active], rtol=RTOL_SUM)  # = the builder's body mass
    # the body in inactive slots gets nothing (its sums stay exactly zero)
    assert M.numpy()[sc.inactive] == 0.0 and np.all(P.numpy()[sc.inactive] == 0) and np.all(L.numpy()[sc.inactive] == 0)
    # docstring: L + dL is eq. 13's sum m_i r_i x u_i and M U + dP the total momentum (rest offsets are about the centre of mass)
    body = m.particle_body.numpy()[: sc.n]
    u = v[: sc.n] + dt * (a_c[: sc.n] + a_f[: sc.n])
    for k in np.nonzero(active)[0]:
        sel = body == k
        r = m.particle_rest.numpy()[: sc.n][sel] @ ref.quat_to_matrix(q[k, 3:]).T
        mk = mass[: sc.n][sel]
        np.testing.assert_allclose(wM[k] * U[k] + wP[k], (mk[:, None] * u[sel]).sum(0), rtol=0, atol=1e-5 * sP[k])
        L_k = ref.quat_to_matrix(q[k, 3:]) @ ref.inertia_body(mk, m.particle_rest.numpy()[: sc.n][sel]) @ ref.quat_to_matrix(q[k, 3:]).T @ W[k]
        np.testing.assert_allclose(L_k + wL[k], (mk[:, None] * np.cross(r, u[sel])).sum(0), rtol=0, atol=1e-5 * sL[k])


def update_inputs(sc, device, dt, rng):
    """rigid_sum outputs (from the kernel) plus the state's body arrays; the line's L gets a component along
    its axis, which its pseudo-inverse inertia must ignore."""
    v, a_c, a_f = particle_inputs(sc, rng)
    M, P, L = run_rigid_sum(sc, device, dt, v, a_c, a_f)
    q, U, W, Lb = body_arrays(sc)
    axis = ref.quat_to_matrix(q[sc.line, 3:]) @ sc.line_axis
    Lb[sc.line] += 0.5 * np.linalg.norm(Lb[sc.line]) * axis + 0.01 * axis
    W[sc.inactive] = rng.normal(size=3)  # a body without particles keeps whatever it has
    return dict(q=f32(q), U=f32(U), W=f32(W), L=f32(Lb), M=f32(M.numpy()), P=f32(P.numpy()), dL=f32(L.numpy()))


def run_rigid_update(sc, device, dt, inp):
    K = sc.model.body_count
    q_new = wp.array(np.full((K, 7), SENTINEL, np.float32), dtype=wp.transform, device=device)
    U_new, W_new, L_new = (vec3(np.full((K, 3), SENTINEL), device) for _ in range(3))
    ops.launch_rigid_update(sc.model, wp.array([dt, dt], dtype=float, device=device),
                            wp.array(inp["q"].astype(np.float32), dtype=wp.transform, device=device), vec3(inp["U"], device),
                            vec3(inp["W"], device), vec3(inp["L"], device), wp.array(inp["M"].astype(np.float32), dtype=float, device=device),
                            vec3(inp["P"], device), vec3(inp["dL"], device), q_new, U_new, W_new, L_new)
    return [a.numpy().astype(np.float64) for a in (q_new, U_new, W_new, L_new)]


def test_rigid_update(device):
    sc = rigid_scene(device, seed=3)
    rng = np.random.default_rng(4)
    dt = 0.02
    inp = update_inputs(sc, device, dt, rng)
    inv_i = sc.model.body_inv_inertia.numpy().astype(np.float64)
    # the builder's I^+ is the pseudo-inverse of the point-mass inertia of the rest shape
    m = sc.model
    mass = ref.masses(m.particle_diameter.numpy(), m.particle_density.numpy())
    body, rest = m.particle_body.numpy(), m.particle_rest.numpy().astype(np.float64)
    for k in range(m.body_count):
        inertia = ref.inertia_body(mass[body == k], rest[body == k])
        np.testing.assert_allclose(inv_i[k], np.linalg.pinv(inertia, rcond=1e-6, hermitian=True), rtol=0,
                                   atol=1e-5 * np.abs(inv_i[k]).max())  # float32 matrix, float32-rounded rest offsets
    got = run_rigid_update(sc, device, dt, inp)
    dt = float(np.float32(dt))
    q2, U2, W2, L2, scl = ref.rigid_update(dt=dt, inv_inertia=inv_i, body_q=inp["q"], body_v=inp["U"], body_w=inp["W"], body_L=inp["L"],
                                           mass=inp["M"], dP=inp["P"], dL=inp["dL"])
    # the reference's rotation is the rotation by theta = dt |omega| about omega (Rodrigues), applied after R(t)
    for k in range(m.body_count):
        if k == sc.inactive:
            continue
        R = ref.quat_to_matrix(inp["q"][k, 3:])
        w = R @ inv_i[k] @ R.T @ (inp["L"][k] + inp["dL"][k])
        th, ax = dt * np.linalg.norm(w), w / np.linalg.norm(w)
        kx = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
        rot = np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx
        np.testing.assert_allclose(ref.quat_to_matrix(q2[k, 3:]), rot @ R, atol=1e-12)
    # the rotations are large enough that order errors (q q_inc for q_inc q, R(t+dt) for R(t)) show:
    theta = [dt * np.linalg.norm(W2[k]) for k in range(m.body_count)]
    assert min(theta[k] for k in range(m.body_count) if k != sc.inactive) > 0.01
    assert_close(got[0][:, :3], q2[:, :3], scl["x"], RTOL_POINT, "rigid_update centre of mass")
    assert_close(got[0][:, 3:], q2[:, 3:], scl["q"], RTOL_POINT, "rigid_update quaternion")
    assert_close(got[1], U2, scl["U"], RTOL_POINT, "rigid_update velocity")
    assert_close(got[3], L2, scl["L"], RTOL_POINT, "rigid_update angular momentum")
    assert_close(got[2], W2, scl["w"], RTOL_POINT, "rigid_update angular velocity")
    np.testing.assert_allclose(np.linalg.norm(got[0][:, 3:], axis=1), 1.0, atol=1e-6)  # unit quaternions (float32)
    # collinear body: finite, and no spin about its own axis although L has a component along it
    k = sc.line
    axis_t = ref.quat_to_matrix(inp["q"][k, 3:]) @ sc.line_axis
    axis_new = ref.quat_to_matrix(got[0][k, 3:]) @ sc.line_axis
    assert abs(np.dot(got[3][k], axis_t)) > 0.3 * np.linalg.norm(got[3][k])
    assert np.all(np.isfinite(got[2][k])) and np.linalg.norm(got[2][k]) > 0.1
    assert abs(np.dot(got[2][k], axis_new)) <= RTOL_POINT * scl["w"][k]  # I^+ drops the axial component (float32 I^+)
    # the body in inactive slots (mass 0) keeps its pose and velocities exactly
    j = sc.inactive
    for g, name in zip(got, ("q", "U", "W", "L")):
        np.testing.assert_array_equal(g[j], inp[name][j], err_msg=f"inactive body changed {name}")
    # dt = 0: every body keeps its pose and velocities exactly
    got0 = run_rigid_update(sc, device, 0.0, inp)
    for g, name in zip(got0, ("q", "U", "W", "L")):
        np.testing.assert_array_equal(g, inp[name], err_msg=f"dt = 0 changed {name}")


def test_rigid_scatter(device):
    sc = rigid_scene(device, seed=5)
    rng = np.random.default_rng(6)
    dt = 0.02
    q, U, W, _ = run_rigid_update(sc, device, dt, update_inputs(sc, device, dt, rng))
    q[sc.inactive, :3] = 0.0  # unused: the inactive body's particles are not written
    m = sc.model
    x_out, v_out = sentinel_vec3(sc.cap, device), sentinel_vec3(sc.cap, device)
    ops.launch_rigid_scatter(m, sc.state.particle_count, wp.array(q.astype(np.float32), dtype=wp.transform, device=device), vec3(U, device),
                             vec3(W, device), x_out, v_out)
    body = m.particle_body.numpy()
    wx, wv, sx, sv = ref.rigid_scatter(body, m.particle_rest.numpy(), q, U, W, count=sc.n)
    on = np.zeros(sc.cap, bool)
    on[: sc.n] = body[: sc.n] >= 0
    assert_close(x_out.numpy()[on], wx[on], sx[on], RTOL_POINT, "rigid_scatter x")
    assert_close(v_out.numpy()[on], wv[on], sv[on], RTOL_POINT, "rigid_scatter v")
    # non-body particles (their x, v come from the corrector) and inactive slots are not written
    assert np.all(x_out.numpy()[~on] == SENTINEL) and np.all(v_out.numpy()[~on] == SENTINEL)
    # the bodies are not deformed: distances between their particles are those of the rest shape
    xs = x_out.numpy().astype(np.float64)
    rest = m.particle_rest.numpy().astype(np.float64)
    for k in range(m.body_count):
        sel = np.nonzero(on & (body == k))[0]
        if len(sel):
            _, r_now = ref.pairs(xs[sel])
            _, r_rest = ref.pairs(rest[sel])
            np.testing.assert_allclose(r_now, r_rest, rtol=0, atol=2e-6 * (1 + np.abs(xs[sel]).max()))  # float32 positions


def test_rigid_free_bodies(device):
    """Free bodies through rigid_sum -> rigid_update -> rigid_scatter -> body_commit, 30 steps: particle
    velocities are the rigid ones and no force acts, so U and L stay constant (the docstring's "free
    bodies keep their angular momentum"), the centres move by t U, the line never spins about its
    axis, and the body without active particles does not move."""
    sc = rigid_scene(device, seed=7)
    m, s = sc.model, sc.state
    K, cap, dev = m.body_count, sc.cap, device
    dt = wp.array([0.01, 0.01], dtype=float, device=dev)
    q0, U0, W0, L0 = body_arrays(sc)
    v = wp.clone(s.particle_v)
    x = wp.clone(s.particle_x)
    zero = wp.zeros(cap, dtype=wp.vec3, device=dev)
    M, P, Ls = wp.zeros(K, dtype=float, device=dev), wp.zeros(K, dtype=wp.vec3, device=dev), wp.zeros(K, dtype=wp.vec3, device=dev)
    new = [wp.zeros(K, dtype=wp.transform, device=dev)] + [wp.zeros(K, dtype=wp.vec3, device=dev) for _ in range(3)]
    key = wp.array([NO_TRIP], dtype=wp.int32, device=dev)
    steps = 30
    mass = ref.masses(m.particle_diameter.numpy(), m.particle_density.numpy())
    body = m.particle_body.numpy()[: sc.n]
    rest = m.particle_rest.numpy().astype(np.float64)[: sc.n]
    for _ in range(steps):
        ops.launch_rigid_sum(m, s.particle_count, dt, s.body_q, s.body_v, s.body_w, v, zero, zero, M, P, Ls)
        ops.launch_rigid_update(m, dt, s.body_q, s.body_v, s.body_w, s.body_L, M, P, Ls, *new)
        ops.launch_rigid_scatter(m, s.particle_count, new[0], new[1], new[2], x, v)
        ops.launch_body_commit(m, key, *new, s.body_q, s.body_v, s.body_w, s.body_L)
    q, U, W, L = body_arrays(sc)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(W))
    T = steps * float(np.float32(0.01))
    for k in range(K):
        if k == sc.inactive:
            for a, b, name in ((q, q0, "q"), (U, U0, "U"), (W, W0, "w"), (L, L0, "L")):
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"inactive body changed {name}")
            continue
        sel = body == k
        r = np.linalg.norm(rest[sel], axis=1)
        mk = mass[: sc.n][sel]
        # float32 sums of rigid velocities that cancel, each step: RTOL_SUM of the summed magnitudes
        scale_p = (mk * (np.abs(U0[k]).sum() + np.linalg.norm(W0[k]) * r)).sum()
        np.testing.assert_allclose(U[k], U0[k], rtol=0, atol=RTOL_SUM * scale_p / mk.sum(), err_msg=f"body {k} U")
        np.testing.assert_allclose(L[k], L0[k], rtol=0, atol=RTOL_SUM * (mk * r * (np.abs(U0[k]).sum() + np.linalg.norm(W0[k]) * r)).sum(),
                                   err_msg=f"body {k} L")
        np.testing.assert_allclose(q[k, :3], q0[k, :3] + T * U0[k], rtol=0, atol=1e-5 * (1 + np.abs(q0[k, :3]).max()), err_msg=f"body {k} x")
        assert np.linalg.norm(ref.quat_to_matrix(q[k, 3:]) - ref.quat_to_matrix(q0[k, 3:])) > 0.05  # it turned
    axis = ref.quat_to_matrix(q[sc.line, 3:]) @ sc.line_axis
    assert abs(np.dot(W[sc.line], axis)) <= 1e-5 * np.linalg.norm(W[sc.line])
    # the particles sit on the rest shape at the final pose, moving with the final rigid velocity
    xs, vs = x.numpy()[: sc.n], v.numpy()[: sc.n]
    for k in range(K):
        sel = body == k
        if not np.any(sel):
            continue
        R = ref.quat_to_matrix(q[k, 3:])
        np.testing.assert_allclose(xs[sel], q[k, :3] + rest[sel] @ R.T, rtol=0, atol=1e-5 * (1 + np.abs(q[k, :3]).max()))
        np.testing.assert_allclose(vs[sel], U[k] + np.cross(W[k], rest[sel] @ R.T), rtol=0,
                                   atol=1e-5 * (np.abs(U[k]).max() + np.linalg.norm(W[k]) * np.linalg.norm(rest[sel], axis=1).max()))


# ============================================================================= body commit
@pytest.mark.parametrize("tripped", [False, True])
def test_body_commit(device, tripped):
    """body_commit copies the new body poses and velocities over the old ones unless the guard tripped."""
    sc = rigid_scene(device, seed=9)
    K = sc.model.body_count
    rng = np.random.default_rng(10)
    q_new = rng.normal(size=(K, 7)).astype(np.float32)
    new = [rng.normal(size=(K, 3)).astype(np.float32) for _ in range(3)]
    new_w = [wp.array(q_new, dtype=wp.transform, device=device)] + [vec3(a, device) for a in new]
    old_w = [wp.array(np.full((K, 7), SENTINEL, np.float32), dtype=wp.transform, device=device)] + [vec3(np.full((K, 3), SENTINEL), device)
                                                                                                      for _ in range(3)]
    key = wp.array([(1 << 28) + 17 if tripped else NO_TRIP], dtype=wp.int32, device=device)
    ops.launch_body_commit(sc.model, key, *new_w, *old_w)
    for name, o, nw in zip(("q", "v", "w", "L"), old_w, [q_new] + new):
        got = o.numpy()
        if tripped:
            assert np.all(got == SENTINEL), f"body_commit after a trip changed {name}"
        else:
            np.testing.assert_array_equal(got, nw, err_msg=f"body_commit {name}")


# ============================================================================= builder
@pytest.mark.parametrize("kind", ["rigid", "small_rigid"])
def test_finalize_requires_bodies(kind):
    """SceneBuilder.finalize rejects a rigid / small_rigid particle that belongs to no body added with
    add_body (body = -1, or an index past the registered bodies): the contact mass and the body stages
    need its body. require_bodies=False (kernel-only tests) skips the check; proper bodies pass."""
    cfg = solver_config()

    def builder(loose_body=None):
        b = SceneBuilder(D0, rho0=cfg.rho0)
        b.add_particles([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], "wall")
        b.add_particles([[0.0, 0.3, 0.0]], "fluid")
        b.add_body(box_shape((0.2, 0.1, 0.1), D0, 700.0), position=(0.0, 0.6, 0.0))  # 2 particles, slots 3, 4
        if loose_body is not None:
            b.add_particles([[0.6, 0.0, 0.0]], kind, **({} if loose_body == -1 else dict(body=loose_body)))  # slot 5
        b.add_body(line_shape(3, D0, 600.0), position=(1.0, 0.6, 0.0))  # slots 6..8 (2 bodies registered)
        return b

    model, _ = builder().finalize(cfg, C, "cpu")  # every body particle in a registered body
    assert model.body_count == 2
    for loose in (-1, 2, 7):
        with pytest.raises(ValueError, match=r"particle 5 .*belongs to no body"):
            builder(loose).finalize(cfg, C, "cpu")
    model, _ = builder(-1).finalize(cfg, C, "cpu", require_bodies=False)  # kernel-only tests may skip it
    assert int(model.particle_body.numpy()[5]) == -1 and model.particle_kind.numpy()[5] == KIND_NAMES[kind]
    # a particle added into a registered body (index in range) is accepted
    model, _ = builder(1).finalize(cfg, C, "cpu")
    assert int(model.particle_body.numpy()[5]) == 1

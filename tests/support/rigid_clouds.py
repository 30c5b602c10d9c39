"""Clouds and helpers shared by the solid-contact and friction kernel tests (test_contact.py,
test_friction.py; solver_config also by test_rigid.py and test_builder_checks.py), for
warpmps/kernels/contact.py and friction.py launched through warpmps.ops, against the brute-force
float64 NumPy references of tests/support/reference_rigid.py (written from the kernels' docstring
equations).

Contact / friction clouds: as in support/clouds.py (the MPS kernel tests), a jittered lattice
(spacing 0.5 d0, jitter +-0.1 d0 per axis, so no pair is closer than 0.3 d0) at (-0.3, -1.2, -0.05),
diameters drawn from {0.29, 0.35, 0.7, 1.0, 1.3} d0 (d0 = 0.1 m), kinds mixed (fluid, wall, dummy,
rigid, small_rigid, small_wall), the rigid and small_rigid particles split among 3 bodies (one density
each, registered with SceneBuilder.add_body at random orientations, so that the model has the body
masses M_b, rest offsets s_i and pseudo-inverse inertias I_body^+ that the contact mass
m_i(t) = 1 / (N_b (1/M_b + (r_i x t) . I_w^+ (r_i x t))), r_i = R_b s_i, I_w^+ = R_b I_body^+ R_b^T needs,
passed as terms.body_arrays), random velocities for every particle (the docstrings use u_j of boundary
particles too). Most pairs with a large particle overlap (r < d_ij = (d_i + d_j) / 2). The model
has spare capacity, and the inactive slots are moved INTO the cloud with huge velocities (they are
of kind dummy, so a kernel that used them would add contacts); outputs are pre-filled with a
sentinel, which inactive slots must keep. The contact and friction kernels get the reference N_b
(contact_count is checked on its own, exactly), so that each kernel is tested apart. The references
take the kernels' float32 body inputs (rest offsets, poses, masses, inertias); the tests show that
dropping the rotation term, ignoring R_b, or taking friction's cap mass along e_ij instead of the slip
would each change the answer far beyond the tolerance.

Tolerances (same convention as support/clouds.py; the constants D0, C, FACTORS, KINDS, CENTRE,
RTOL_SUM, RTOL_POINT, NO_TRIP are that module's, re-exported here). Each reference returns per
particle (or per body) ``scale`` = the sum of the magnitudes of what the float32 kernel adds up (the
contact weight d_ij / r - 1 counted as the d_ij / r it is computed from). Float32 rounding of a sum of
N <= ~250 terms is bounded by N * 6e-8 * scale (~1.5e-5 * scale), so sums (neighbour sums, atomic
per-body reductions) are checked with |kernel - reference| <= RTOL_SUM * scale, RTOL_SUM = 1e-4.
Point-wise formulas (the per-body update, the scatter: fewer than ~50 float32 operations, each output
a short dot product) are checked with RTOL_POINT = 1e-5 of their scale (~100 ulp). A wrong factor,
sign, neighbour or order gives errors of order 1e-2 .. 1 of the scale (every test also asserts that
its answer is far from trivial). The damping term makes the contact force jump at r = d_ij, so every
cloud is checked to have no pair within BAND = 1e-6 m + 1e-6 r of d_ij (float32 distance error
~1e-7 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from warpmps import terms
from warpmps.bodies import BodyShape
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.model import KIND_NAMES
from warpmps.terms import contact_params as solver_contact_params

from . import reference_rigid as ref
from . import clear_of, f32, make_grid, sentinel_vec3
# the MPS clouds' lattice, sizes, kinds, tolerances and guard key, re-exported for the contact, friction and rigid tests
from .clouds import C, CENTRE, D0, FACTORS, KINDS, NO_TRIP, RTOL_POINT, RTOL_SUM  # noqa: F401


KIND_P = np.array([0.2, 0.15, 0.1, 0.3, 0.15, 0.1])


def solver_config():
    """The contact constants are set here, not taken from the defaults, so that the tests keep their
    meaning when a default changes; zeta = 0.5 makes the normal damping a large part of the force."""
    return SolverConfig(sound_speed=C, contact_stiffness=1.0, contact_damping=0.5, friction_mu=0.25, friction_gamma=0.2)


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
    """The kernels' BodyArrays (terms.body_arrays) with N_b of the reference, as the int32 array the contact
    and friction kernels take (so that they are tested apart from contact_count, which test_contact_count
    checks), and the state's poses. Returns (BodyArrays, the N_b array it holds)."""
    c = s.cloud
    nb = ref.contact_counts(c.x, c.d, c.kind, c.body, s.model.body_count)
    counts = wp.array(nb.astype(np.int32), dtype=wp.int32, device=s.model.device)
    return terms.body_arrays(s.model, s.state.body_q, counts), counts


def run_contact(s, cfg, device):
    out = sentinel_vec3(s.cap, device)
    bodies, _counts = ref_counts(s)  # _counts keeps the array alive during the launch
    terms.launch_contact(s.model, s.grid, s.state.particle_count, contact_params(s.model, cfg), bodies, s.x, s.v, out)
    return out


def run_friction(s, cfg, device, dt):
    out = sentinel_vec3(s.cap, device)
    bodies, _counts = ref_counts(s)
    terms.launch_friction(s.model, s.grid, s.state.particle_count, contact_params(s.model, cfg), wp.array([dt, dt], dtype=float, device=device),
                        bodies, s.x, s.v, out)
    return out


def ref_contact(s, cfg, **kw):
    c = s.cloud
    return ref.contact(c.x, c.v, c.d, c.kind, c.rho, c.body, s.bodies, **ref_constants(s.model, cfg), **kw)


def ref_friction(s, cfg, dt, **kw):
    c = s.cloud
    return ref.friction(c.x, c.v, c.d, c.kind, c.rho, c.body, s.bodies, dt=float(np.float32(dt)), mu=cfg.friction_mu,
                        **ref_constants(s.model, cfg), **kw)


def random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)

"""Solid contact (warpmps/kernels/contact.py) through warpmps.ops against the float64 references of
tests/support/reference_rigid.py: N_b, the contact pairs of each body (contact_count, exact);
hand-computed forces of isolated pairs (contact masses with the rotation term); the normal force of
mixed clouds (RTOL_SUM of the scale; dropping the rotation term or the world frame of the contact mass
would be seen), whose net force on the bodies is that of the boundaries; and, in a scene without
boundary particles, zero net force from contact and from friction (test_contact_friction_momentum).

Clouds (bodies at random orientations, reference N_b), tolerances (RTOL_SUM, RTOL_POINT) and the BAND
around d_ij: the docstring of tests/support/rigid_clouds.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from warpmps import terms

from support import reference_rigid as ref
from support import assert_close, assert_untouched, f32
from support.rigid_clouds import (
    C, Cloud, RTOL_SUM, assert_not_variant, contact_params, make_cloud, ref_constants, ref_contact, ref_friction,
    relative_change, run_contact, run_friction, setup, solver_config,
)


def test_contact_count(device):
    """N_b, the number of contact pairs of each body (an atomic sum), against the reference: exact."""
    cfg = solver_config()
    s = setup(make_cloud(13), device, cfg)
    counts = wp.full(s.model.body_count, 777, dtype=wp.int32, device=device)  # launch_contact_count zeroes it first
    terms.launch_contact_count(s.model, s.grid, s.state.particle_count, contact_params(s.model, cfg), s.x, counts)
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

"""Eq. 9 friction (warpmps/kernels/friction.py) through warpmps.ops against the float64 references of
tests/support/reference_rigid.py: mixed, capped and uncapped regimes (RTOL_SUM of the scale; the
contact masses' rotation term, world frame and the cap's mass along the slip would each be seen); the
no-reversal cap for isolated pairs, for a body with one contact (body_step: contact_count -> friction
-> rigid_sum -> rigid_update) and for a body with several contacts; dt = 0.

test_friction_no_reversal_body[line_end] (formerly a strict xfail: the cap ignored the rotation an
off-centre contact gives its body) passes with the effective contact mass.

Known bug, kept as a strict xfail: test_friction_no_reversal_multi_contact[yaw] (friction.py's claim
that a body's N_b contacts together never reverse a slip fails for a turning body with several
contacts; see the test).

Clouds (bodies at random orientations, reference N_b), tolerances (RTOL_SUM, RTOL_POINT) and the BAND
around d_ij: the docstring of tests/support/rigid_clouds.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import terms
from warpmps.bodies import box_shape, line_shape
from warpmps.builder import SceneBuilder

from support import reference_rigid as ref
from support import assert_close, assert_untouched, f32, make_grid, sentinel_vec3
from support.rigid_clouds import (
    C, Cloud, D0, RTOL_SUM, assert_not_variant, contact_params, make_cloud, random_quat, ref_friction, relative_change,
    run_friction, setup, solver_config,
)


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
    terms.launch_contact_count(model, grid, state.particle_count, cp, x, counts)
    a_f = sentinel_vec3(cap, dev)
    terms.launch_friction(model, grid, state.particle_count, cp, dtw, terms.body_arrays(model, state.body_q, counts), x, v, a_f)
    a_c = wp.zeros(cap, dtype=wp.vec3, device=dev) if a_contact is None else a_contact
    M, P, L = wp.zeros(K, dtype=float, device=dev), wp.zeros(K, dtype=wp.vec3, device=dev), wp.zeros(K, dtype=wp.vec3, device=dev)
    terms.launch_rigid_sum(model, state.particle_count, dtw, state.body_q, state.body_v, state.body_w, v, a_c, a_f, M, P, L)
    new = [wp.zeros(K, dtype=wp.transform, device=dev)] + [wp.zeros(K, dtype=wp.vec3, device=dev) for _ in range(3)]
    terms.launch_rigid_update(model, dtw, state.body_q, state.body_v, state.body_w, state.body_L, M, P, L, *new)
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

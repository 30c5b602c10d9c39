"""The rigid-body stages (warpmps/kernels/rigid.py) through warpmps.ops against the float64 references
of tests/support/reference_rigid.py: rigid_sum (per-body sums, RTOL_SUM of their scale), rigid_update
and rigid_scatter (point-wise, RTOL_POINT of their scale), free bodies over 30 steps of
sum -> update -> scatter -> body_commit, and body_commit (copy unless the guard tripped: exact).

Rigid-body scenes: bodies made with SceneBuilder.add_body (a box, a collinear line, a small log with
small_rigid root particles) at random orientations and velocities, non-body particles between them
in the slot order, and a last body whose particles all sit in slots >= particle_count (inactive).

Tolerances: the docstring of tests/support/rigid_clouds.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import warp as wp

from warpmps import terms
from warpmps.bodies import LogParams, box_shape, line_shape, log_shape
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig

from support import reference_rigid as ref
from support import SENTINEL, assert_close, f32, sentinel_vec3
from support.rigid_clouds import C, D0, NO_TRIP, RTOL_POINT, RTOL_SUM, random_quat, solver_config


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
    terms.launch_rigid_sum(sc.model, s.particle_count, wp.array([dt, dt], dtype=float, device=device), s.body_q, s.body_v, s.body_w,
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


REPLICAS = 4  # partial sums per body, as Model.body_sum_replicas gives a big body on CUDA


def test_rigid_sum_replicas(device):
    """With R partial sums per body (arrays of K R), body k's copy c holds the reference sums over its
    particles in slots i = c mod R (each against the float64 reference, RTOL_SUM of the whole body's
    scale: every copy sums a subset of the same terms), and rigid_update adds the copies up: it gives
    the update of the summed arrays (RTOL_POINT, module doc)."""
    sc = rigid_scene(device, seed=1)
    rng = np.random.default_rng(2)
    dt = 0.02
    v, a_c, a_f = particle_inputs(sc, rng)
    m, s = sc.model, sc.state
    K = m.body_count
    M = wp.full(K * REPLICAS, SENTINEL, dtype=float, device=device)
    P = vec3(np.full((K * REPLICAS, 3), SENTINEL), device)
    L = vec3(np.full((K * REPLICAS, 3), SENTINEL), device)
    dtw = wp.array([dt, dt], dtype=float, device=device)
    terms.launch_rigid_sum(m, s.particle_count, dtw, s.body_q, s.body_v, s.body_w, vec3(v, device), vec3(a_c, device),
                           vec3(a_f, device), M, P, L)
    q, U, W, Lb = body_arrays(sc)
    mass = ref.masses(m.particle_diameter.numpy(), m.particle_density.numpy())
    body = m.particle_body.numpy()
    whole = ref.rigid_sum(body, mass, m.particle_rest.numpy(), q, U, W, v, a_c, a_f, dt=float(np.float32(dt)), count=sc.n, body_count=K)
    gM, gP, gL = (a.numpy().reshape((K, REPLICAS) + a.numpy().shape[1:]) for a in (M, P, L))
    for c in range(REPLICAS):
        part = np.where(np.arange(len(body)) % REPLICAS == c, body, -1)
        wM, wP, wL = ref.rigid_sum(part, mass, m.particle_rest.numpy(), q, U, W, v, a_c, a_f, dt=float(np.float32(dt)), count=sc.n,
                                   body_count=K)[:3]
        assert_close(gM[:, c], wM, whole[3], RTOL_SUM, f"rigid_sum mass, copy {c}")
        assert_close(gP[:, c], wP, whole[4], RTOL_SUM, f"rigid_sum momentum change, copy {c}")
        assert_close(gL[:, c], wL, whole[5], RTOL_SUM, f"rigid_sum angular momentum change, copy {c}")
    assert np.count_nonzero(gM[sc.line] > 0) > 1  # the body's adds went to more than one copy
    # rigid_update on the copies equals rigid_update on their sums
    Lb[sc.line] += 0.01
    base = dict(q=f32(q), U=f32(U), W=f32(W), L=f32(Lb))
    got = run_update_arrays(sc, device, dt, base, M, P, L)
    summed = run_update_arrays(sc, device, dt, base, *(wp.array(a.sum(1).astype(np.float32), dtype=t, device=device)
                                                       for a, t in ((gM, float), (gP, wp.vec3), (gL, wp.vec3))))
    q2, U2, W2, L2, scl = ref.rigid_update(dt=float(np.float32(dt)), inv_inertia=m.body_inv_inertia.numpy().astype(np.float64),
                                           body_q=base["q"], body_v=base["U"], body_w=base["W"], body_L=base["L"],
                                           mass=gM.sum(1), dP=gP.sum(1), dL=gL.sum(1))
    for name, k, sc_key in (("centre of mass", 0, "x"), ("velocity", 1, "U"), ("angular velocity", 2, "w"), ("angular momentum", 3, "L")):
        a, b = (got[0][:, :3], summed[0][:, :3]) if k == 0 else (got[k], summed[k])
        assert_close(a, b, scl[sc_key], RTOL_POINT, f"rigid_update of {REPLICAS} copies, {name}")
    assert_close(got[0][:, 3:], summed[0][:, 3:], scl["q"], RTOL_POINT, f"rigid_update of {REPLICAS} copies, quaternion")
    assert_close(got[1], U2, scl["U"], RTOL_POINT, "rigid_update of the copies against the reference, velocity")


def run_update_arrays(sc, device, dt, base, M, P, L):
    """rigid_update from the body arrays in base and the sum arrays M, P, L as given (any R)."""
    K = sc.model.body_count
    q_new = wp.array(np.full((K, 7), SENTINEL, np.float32), dtype=wp.transform, device=device)
    U_new, W_new, L_new = (vec3(np.full((K, 3), SENTINEL), device) for _ in range(3))
    terms.launch_rigid_update(sc.model, wp.array([dt, dt], dtype=float, device=device),
                              wp.array(base["q"], dtype=wp.transform, device=device), vec3(base["U"], device), vec3(base["W"], device),
                              vec3(base["L"], device), M, P, L, q_new, U_new, W_new, L_new)
    return [a.numpy().astype(np.float64) for a in (q_new, U_new, W_new, L_new)]


def test_body_sum_replicas_choice():
    """Model.body_sum_replicas: 1 on the CPU whatever the body; on CUDA the power of two that brings a
    copy's share to at most BODY_SUM_SHARE particles, capped at BODY_SUM_REPLICAS_MAX."""
    from warpmps.model import BODY_SUM_REPLICAS_MAX, BODY_SUM_SHARE, body_sum_replicas

    assert body_sum_replicas(10 ** 6, cuda=False) == 1
    assert body_sum_replicas(0, cuda=True) == 1 and body_sum_replicas(BODY_SUM_SHARE, cuda=True) == 1
    assert body_sum_replicas(BODY_SUM_SHARE + 1, cuda=True) == 2
    assert body_sum_replicas(19_000, cuda=True) == BODY_SUM_REPLICAS_MAX  # 19,000 / 256 = 74 -> capped
    assert body_sum_replicas(5_000, cuda=True) == 32  # 5,000 / 32 = 156 <= 256 < 5,000 / 16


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
    terms.launch_rigid_update(sc.model, wp.array([dt, dt], dtype=float, device=device),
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
    terms.launch_rigid_scatter(m, sc.state.particle_count, wp.array(q.astype(np.float32), dtype=wp.transform, device=device), vec3(U, device),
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
        terms.launch_rigid_sum(m, s.particle_count, dt, s.body_q, s.body_v, s.body_w, v, zero, zero, M, P, Ls)
        terms.launch_rigid_update(m, dt, s.body_q, s.body_v, s.body_w, s.body_L, M, P, Ls, *new)
        terms.launch_rigid_scatter(m, s.particle_count, new[0], new[1], new[2], x, v)
        terms.launch_body_commit(m, key, *new, s.body_q, s.body_v, s.body_w, s.body_L)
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
    terms.launch_body_commit(sc.model, key, *new_w, *old_w)
    for name, o, nw in zip(("q", "v", "w", "L"), old_w, [q_new] + new):
        got = o.numpy()
        if tripped:
            assert np.all(got == SENTINEL), f"body_commit after a trip changed {name}"
        else:
            np.testing.assert_array_equal(got, nw, err_msg=f"body_commit {name}")

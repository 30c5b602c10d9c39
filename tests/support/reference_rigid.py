"""Brute-force NumPy (float64, O(N^2)) references for the solid-contact, friction and rigid-body
kernels (warpmps/kernels/contact.py, friction.py, rigid.py).

Written from the equations in those modules' docstrings, not from the Warp code. Kinds are names
("fluid", "wall", "dummy", "rigid", "small_rigid", "small_wall"); positions x [N, 3] (m), velocities
v [N, 3] (m/s), diameters d [N] (m), densities rho [N] (kg/m^3), masses m_i = rho_i d_i^3 (kg),
body [N] the rigid-body index (-1: none), ``bodies`` a :class:`Bodies` (what contact.py's
BodyArrays holds: rest offsets s_i, poses, masses M_b, body-frame pseudo-inverse inertias). Quaternions
are (x, y, z, w), as Warp stores them (a wp.transform is 7 floats: p (3), q (4)).

The contact mass (contact.py) of particle i along a unit direction t is its share of its body's
effective mass at that point, rotation included: m_i(t) = 1 / (N_b (1/M_b + (r_i x t) . I_w^+ (r_i x t))),
r_i = R_b s_i, I_w^+ = R_b I_body^+ R_b^T; the normal force takes t = e_ij, friction's cap the slip
direction. The references can drop the rotation term or ignore R_b (``rotation=False``,
``frame="body"``) and take the cap's mass along e_ij (``cap_direction="normal"``), so that the tests
can show each of these would change the answer.

Every reference also returns a ``scale``: the sum of the magnitudes of the quantities the float32
kernel adds up, so that a test can bound the float32 error of each output by rtol * scale even
where the terms cancel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BODY = ("rigid", "small_rigid")
BOUNDARY = ("wall", "dummy", "small_wall")


def pairs(x):
    """rij[i, j] = x_j - x_i and r[i, j] = |x_j - x_i| (float64)."""
    x = np.asarray(x, np.float64)
    rij = x[None, :, :] - x[:, None, :]
    return rij, np.sqrt(np.einsum("ijk,ijk->ij", rij, rij))


def masses(d, rho):
    """m_i = rho_i V_i, V_i = d_i^3 (eq. 8's particle volume)."""
    return np.asarray(rho, np.float64) * np.asarray(d, np.float64) ** 3


def contact_mask(kind, body, *, same_body=False, fluid=False):
    """P[i, j]: whether j pushes on i in solid contact: i a body particle, j a boundary particle or a
    particle of another body. ``same_body`` / ``fluid`` = True also admit (wrongly) pairs of one body
    / fluid j, so that a test can show that leaving them out matters."""
    kind = np.asarray(kind)
    body = np.asarray(body)
    is_body = np.isin(kind, BODY)
    ok_j = np.isin(kind, BOUNDARY) | is_body
    if fluid:
        ok_j = ok_j | (kind == "fluid")
    m = is_body[:, None] & ok_j[None, :]
    if not same_body:
        m &= ~(is_body[:, None] & is_body[None, :] & (body[:, None] == body[None, :]))
    np.fill_diagonal(m, False)
    return m


def _pair_geometry(x, d, kind, body, **mask_kw):
    rij, r = pairs(x)
    d = np.asarray(d, np.float64)
    dij = 0.5 * (d[:, None] + d[None, :])  # contact distance
    touch = contact_mask(kind, body, **mask_kw) & (r < dij) & (r > 0.0)
    rs = np.where(touch, r, 1.0)  # safe divisor
    e = rij / rs[:, :, None]  # e_ij = (x_j - x_i) / r
    return touch, rs, dij, e


def contact_counts(x, d, kind, body, body_count, **mask_kw):
    """N_b: the number of contact pairs (i, j), r_ij < d_ij, with i a particle of body b (each pair
    counted from the side of its body particle i; a pair of two bodies counts once for each)."""
    touch, _, _, _ = _pair_geometry(x, d, kind, body, **mask_kw)
    body = np.asarray(body)
    return np.array([int(touch[body == b].sum()) for b in range(body_count)], np.int64)


@dataclass
class Bodies:
    """What contact.py's BodyArrays holds, as float64 arrays: rest [N, 3] the body-frame offsets s_i
    of the particles from their body's centre of mass (m), q [K, 7] the body poses (p, quaternion
    (x, y, z, w)), mass [K] M_b (kg), inv_inertia [K, 3, 3] the body-frame pseudo-inverse inertia
    I_body^+ (1 / (kg m^2))."""

    rest: np.ndarray
    q: np.ndarray
    mass: np.ndarray
    inv_inertia: np.ndarray


def _particle_frames(body, bodies, *, frame="world"):
    """Per particle: r_i = R_b s_i and I_w^+ = R_b I_body^+ R_b^T (zero for non-body particles).
    ``frame="body"`` (wrong) takes s_i and I_body^+ as they are, ignoring the orientation R_b."""
    body = np.asarray(body)
    n = len(body)
    r = np.zeros((n, 3))
    inv_w = np.zeros((n, 3, 3))
    rest = np.asarray(bodies.rest, np.float64)
    for b in range(len(bodies.mass)):
        sel = body == b
        R = quat_to_matrix(np.asarray(bodies.q[b], np.float64)[3:]) if frame == "world" else np.eye(3)
        ib = np.asarray(bodies.inv_inertia[b], np.float64)
        r[sel] = rest[sel] @ R.T
        inv_w[sel] = R @ ib @ R.T
    return r, inv_w


def particle_contact_mass(t, body, bodies, nb, *, rotation=True, frame="world"):
    """contact.py's docstring: the mass one contact of body particle i moves along the unit direction
    t [N, N, 3] (t[i, j] the direction of pair (i, j)),

        m_i(t) = 1 / (N_b (1 / M_b + (r_i x t) . I_w^+ (r_i x t))),   r_i = R_b s_i,
        I_w^+ = R_b I_body^+ R_b^T,  N_b -> max(N_b, 1);

    returns (m_i [N, N] (row i: particle i along t[i, j]), m_j [N, N] (particle j along t[i, j]),
    dm_i, dm_j) with dm a bound on |dm / dt| (the float32 slip direction carries a rounding error),
    NaN where the particle is not of a body. ``rotation=False`` (wrong) drops the rotation term."""
    body = np.asarray(body)
    r, inv_w = _particle_frames(body, bodies, frame=frame)
    mass = np.asarray(bodies.mass, np.float64)
    nbm = np.maximum(np.asarray(nb, np.float64), 1.0)
    on = body >= 0
    bi = np.maximum(body, 0)
    inv_m = np.where(on, 1.0 / mass[bi], np.nan)
    n_b = np.where(on, nbm[bi], np.nan)
    t = np.asarray(t, np.float64)

    def side(rr, iw, im, nn):  # rr [*, 3], iw [*, 3, 3] broadcast against t [N, N, 3]
        c = np.cross(rr, t)
        ic = np.einsum("...ab,...b->...a", iw, c)
        rot = np.einsum("...a,...a->...", c, ic) if rotation else 0.0
        m = 1.0 / (nn * (im + rot))
        # |dm/dt| <= 2 m^2 N |r| |I^+ c| (dc = r x dt)
        dm = 2.0 * m * m * nn * np.linalg.norm(rr, axis=-1) * np.linalg.norm(ic, axis=-1) if rotation else np.zeros_like(m)
        return m, dm

    mi, dmi = side(r[:, None, :], inv_w[:, None], inv_m[:, None], n_b[:, None])
    mj, dmj = side(r[None, :, :], inv_w[None, :], inv_m[None, :], n_b[None, :])
    return mi, mj, dmi, dmj


def pair_contact_mass(t, kind, body, bodies, nb, **mass_kw):
    """m_ij along t [N, N, 3]: m_i m_j / (m_i + m_j) when j is of a body, m_i against a boundary
    particle (contact.py). Returns (m_ij [N, N], bound on |dm_ij / dt| [N, N]); NaN where i is not
    of a body."""
    mi, mj, dmi, dmj = particle_contact_mass(t, body, bodies, nb, **mass_kw)
    moving_j = np.isin(np.asarray(kind), BODY)[None, :]
    with np.errstate(invalid="ignore"):
        pair = mi * mj / (mi + mj)
        dpair = (mj * mj * dmi + mi * mi * dmj) / (mi + mj) ** 2
    return np.where(moving_j, pair, mi), np.where(moving_j, dpair, dmi)


def _normal_force(pressure_scale, area_factor, damping_ratio, touch, rs, dij, e, v, mij):
    """max(0, p_c A - c_n u_n) and its parts (pair matrices)."""
    area = area_factor * dij**2
    pc = pressure_scale * (dij / rs - 1.0)
    kn = pressure_scale * area / dij
    cn = 2.0 * damping_ratio * np.sqrt(np.where(touch, kn * mij, 0.0))
    un = np.einsum("ijk,ijk->ij", v[None, :, :] - v[:, None, :], e)
    raw = np.where(touch, pc * area - cn * un, 0.0)
    vmag = np.linalg.norm(v, axis=1)
    mag = np.where(touch, pressure_scale * dij / rs * area + cn * (vmag[:, None] + vmag[None, :]), 0.0)
    return np.maximum(raw, 0.0), raw, mag


def contact(x, v, d, kind, rho, body, bodies, nb=None, *, pressure_scale, area_factor, damping_ratio, rotation=True, frame="world",
            **mask_kw):
    """Solid contact (contact.py docstring): for each contact pair (r < d_ij = (d_i + d_j)/2)

        p_c = P (d_ij / r - 1),  A = area_factor d_ij^2,  k_n = P A / d_ij,
        c_n = 2 zeta sqrt(k_n m_ij),  u_n = (u_j - u_i) . e_ij,
        F_ij = -max(0, p_c A - c_n u_n) e_ij,

    P = pressure_scale = k rho0 c^2, m_ij = :func:`pair_contact_mass` along t = e_ij (``bodies``: a
    :class:`Bodies`; nb: N_b per body, by default :func:`contact_counts`);
    a_i = sum_j F_ij / m_i with m_i = rho_i d_i^3 the particle's own mass; zero for non-body i.
    ``rotation`` / ``frame``: see :func:`particle_contact_mass` (wrong variants for the tests).
    Returns dict(a [N,3], scale [N], F [N,N,3] pair forces on i, fn [N,N] normal force magnitudes
    (clamped), raw [N,N] p_c A - c_n u_n before the clamp, touch [N,N], counts N_b, mij [N,N])."""
    v = np.asarray(v, np.float64)
    m = masses(d, rho)
    touch, rs, dij, e = _pair_geometry(x, d, kind, body, **mask_kw)
    if nb is None:
        nb = contact_counts(x, d, kind, body, len(bodies.mass), **mask_kw)
    mij, _ = pair_contact_mass(e, kind, body, bodies, nb, rotation=rotation, frame=frame)
    mij = np.where(touch, mij, 0.0)
    fn, raw, mag = _normal_force(pressure_scale, area_factor, damping_ratio, touch, rs, dij, e, v, mij)
    F = -fn[:, :, None] * e
    a = F.sum(1) / m[:, None]
    return dict(a=a, scale=mag.sum(1) / m, F=F, fn=fn, raw=raw, touch=touch, counts=np.asarray(nb), mij=mij)


def friction(x, v, d, kind, rho, body, bodies, nb=None, *, dt, pressure_scale, area_factor, damping_ratio, mu, rotation=True,
             frame="world", cap_direction="slip", **mask_kw):
    """Eq. 9 friction (friction.py docstring): for each contact pair of :func:`contact`

        N = max(0, p_c A - c_n u_n) (the pair's contact normal force, damping included, with the
            contact mass m_ij(e_ij) along the normal),
        xi = (u_j - u_i) - ((u_j - u_i) . e_ij) e_ij,
        F_ij = min(mu N, m_ij(xi / |xi|) |xi| / dt) xi / |xi|   (0 where xi = 0),

    with the pair contact mass m_ij(t) of :func:`pair_contact_mass` along the slip direction for the
    cap; a_i = sum_j F_ij / m_i (m_i = rho_i d_i^3); zero for non-body i and for dt <= 0.
    ``cap_direction="normal"`` (wrong) takes the cap's mass along e_ij. Returns dict(a, scale, F,
    capped [N,N] (pairs whose cap binds), slip [N,N,3] xi, touch, mij [N,N] (the cap's mass, along
    the slip), mij_n [N,N] (the normal force's, along e_ij)).

    The scale of a pair is mu N_mag + Lip (|u_i| + |u_j|), with N_mag the magnitude N is computed from
    and Lip = min((m_ij + |dm_ij / dt|) / dt, mu N_mag / |xi|) the Lipschitz constant of the friction
    law in xi (xi is computed from velocities with a rounding error ~ eps (|u_i| + |u_j|), which also
    turns the slip direction the cap's mass is taken along); where the cap binds clear of rounding,
    mu N_mag is replaced by the cap m_ij |xi| / dt (the min then never picks mu N)."""
    v = np.asarray(v, np.float64)
    m = masses(d, rho)
    n = len(m)
    if dt <= 0.0:
        z = np.zeros((n, n), bool)
        return dict(a=np.zeros((n, 3)), scale=np.zeros(n), F=np.zeros((n, n, 3)), capped=z, slip=np.zeros((n, n, 3)), touch=z,
                    mij=np.zeros((n, n)), mij_n=np.zeros((n, n)))
    touch, rs, dij, e = _pair_geometry(x, d, kind, body, **mask_kw)
    if nb is None:
        nb = contact_counts(x, d, kind, body, len(bodies.mass), **mask_kw)
    mass_kw = dict(rotation=rotation, frame=frame)
    mij_n, _ = pair_contact_mass(e, kind, body, bodies, nb, **mass_kw)
    mij_n = np.where(touch, mij_n, 0.0)
    normal, _, n_mag = _normal_force(pressure_scale, area_factor, damping_ratio, touch, rs, dij, e, v, mij_n)
    u = v[None, :, :] - v[:, None, :]
    xi = u - np.einsum("ijk,ijk->ij", u, e)[:, :, None] * e
    slip = np.linalg.norm(xi, axis=2)
    live = touch & (slip > 0.0)
    t = xi / np.where(live, slip, 1.0)[:, :, None]
    if cap_direction == "slip":
        mij, dmij = pair_contact_mass(t, kind, body, bodies, nb, **mass_kw)
    else:
        mij, dmij = pair_contact_mass(e, kind, body, bodies, nb, **mass_kw)
    mij = np.where(touch, mij, 0.0)
    dmij = np.where(touch, dmij, 0.0)
    cap = mij * slip / dt
    ft = np.where(live, np.minimum(mu * normal, cap), 0.0)
    capped = live & (cap < mu * normal)
    F = np.where(live[:, :, None], ft[:, :, None] * t, 0.0)
    a = F.sum(1) / m[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        lip = np.minimum((mij + dmij) / dt, np.where(slip > 0, mu * n_mag / np.where(slip > 0, slip, 1.0), np.inf))
    vmag = np.linalg.norm(v, axis=1)
    # where the cap binds clear of rounding (by more than 1e-5 of the magnitude mu N is computed from),
    # the kernel's answer is the cap's, whose magnitude is the cap itself
    clear_cap = capped & (cap + 1e-5 * mu * n_mag < mu * normal)
    mag = np.where(touch, np.where(clear_cap, cap, mu * n_mag) + lip * (vmag[:, None] + vmag[None, :]), 0.0)
    return dict(a=a, scale=mag.sum(1) / m, F=F, capped=capped, slip=np.where(touch[:, :, None], xi, 0.0), touch=touch,
                mij=mij, mij_n=mij_n)


def effective_mass_matrix(r, inv_w, mass):
    """K = 1/M 1 - [r]x I_w^+ [r]x: the velocity change at the point r (offset from the centre of
    mass) of a rigid body per unit impulse applied there, du = K J (du = J/M + (I_w^+ (r x J)) x r),
    so that m_i(t) = 1 / (N_b t . K t)."""
    r = np.asarray(r, np.float64)
    rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return np.eye(3) / float(mass) - rx @ np.asarray(inv_w, np.float64) @ rx


# ----------------------------------------------------------------------------- quaternions (x, y, z, w)
def quat_mul(a, b):
    """Hamilton product a b of quaternions (x, y, z, w): rotating by a b rotates by b, then by a."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    vec = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([vec, w], axis=-1)


def quat_to_matrix(q):
    """Rotation matrix of the unit quaternion q = (x, y, z, w): R v = q v q*."""
    q = np.asarray(q, np.float64)
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_axis_angle(axis, angle):
    """(axis sin(angle / 2), cos(angle / 2)) for a unit axis."""
    return np.concatenate([np.asarray(axis, np.float64) * np.sin(0.5 * angle), [np.cos(0.5 * angle)]])


def inertia_body(m, s):
    """I = sum_i m_i (|s_i|^2 1 - s_i s_i^T) of point masses at body-frame offsets s_i (eq. 14-15)."""
    m = np.asarray(m, np.float64)
    s = np.asarray(s, np.float64)
    return (m * np.einsum("ij,ij->i", s, s)).sum() * np.eye(3) - np.einsum("i,ij,ik->jk", m, s, s)


# ----------------------------------------------------------------------------- rigid bodies
def rigid_sum(body, m, rest, body_q, body_v, body_w, v, a_contact, a_friction, *, dt, count, body_count):
    """Per-body reductions of rigid.py over active slots i < count with body_i >= 0:
    r_i = R_k s_i, du_i = u_new_i + dt (a_contact_i + a_friction_i) - (U_k + omega_k x r_i),
    M_k = sum m_i, dP_k = sum m_i du_i, dL_k = sum m_i r_i x du_i.
    Returns (M [K], dP [K,3], dL [K,3], scale_M [K], scale_P [K], scale_L [K])."""
    body = np.asarray(body)[:count]
    m = np.asarray(m, np.float64)[:count]
    rest = np.asarray(rest, np.float64)[:count]
    q = np.asarray(body_q, np.float64)
    U = np.asarray(body_v, np.float64)
    W = np.asarray(body_w, np.float64)
    u = (np.asarray(v, np.float64)[:count] + dt * (np.asarray(a_contact, np.float64)[:count] + np.asarray(a_friction, np.float64)[:count]))
    M = np.zeros(body_count)
    dP = np.zeros((body_count, 3))
    dL = np.zeros((body_count, 3))
    sM, sP, sL = np.zeros(body_count), np.zeros(body_count), np.zeros(body_count)
    for k in range(body_count):
        sel = body == k
        if not np.any(sel):
            continue
        r = rest[sel] @ quat_to_matrix(q[k, 3:]).T
        du = u[sel] - (U[k] + np.cross(W[k], r))
        mk = m[sel]
        M[k] = mk.sum()
        dP[k] = (mk[:, None] * du).sum(0)
        dL[k] = (mk[:, None] * np.cross(r, du)).sum(0)
        ac = np.asarray(a_contact, np.float64)[:count][sel]
        af = np.asarray(a_friction, np.float64)[:count][sel]
        mag = (np.abs(np.asarray(v, np.float64)[:count][sel]).sum(1) + dt * (np.abs(ac).sum(1) + np.abs(af).sum(1))
               + np.abs(U[k]).sum() + np.linalg.norm(W[k]) * np.linalg.norm(r, axis=1))
        sM[k] = mk.sum()
        sP[k] = (mk * mag).sum()
        sL[k] = (mk * np.linalg.norm(r, axis=1) * mag).sum()
    return M, dP, dL, sM, sP, sL


def rigid_update(*, dt, inv_inertia, body_q, body_v, body_w, body_L, mass, dP, dL):
    """rigid.py's per-body update (eq. 10-18):

        U' = U + dP / M,  x' = x + dt (U + U') / 2,  L' = L + dL,
        omega = R I^+ R^T L',  theta = dt |omega|,  q' = (omega/|omega| sin(theta/2), cos(theta/2)) q,
        omega' = R' I^+ R'^T L';

    a body with M <= 0 (no active particle) or dt <= 0 keeps its pose, velocities and L.
    Returns (q' [K,7], U', omega', L', scales dict(x, U, q, w, L) [K] for each output)."""
    q = np.asarray(body_q, np.float64).copy()
    U = np.asarray(body_v, np.float64).copy()
    W = np.asarray(body_w, np.float64).copy()
    L = np.asarray(body_L, np.float64).copy()
    K = len(mass)
    q_out, U_out, W_out, L_out = q[:K].copy(), U[:K].copy(), W[:K].copy(), L[:K].copy()
    sc = {k: np.zeros(K) for k in ("x", "U", "q", "w", "L")}
    for k in range(K):
        inv_i = np.asarray(inv_inertia[k], np.float64)
        sc["x"][k] = np.abs(q[k, :3]).max()
        sc["U"][k] = np.abs(U[k]).max()
        sc["q"][k] = 1.0
        sc["w"][k] = np.abs(W[k]).max()
        sc["L"][k] = np.abs(L[k]).max()
        if mass[k] <= 0.0 or dt <= 0.0:
            continue
        u_new = U[k] + dP[k] / mass[k]
        x_new = q[k, :3] + 0.5 * dt * (U[k] + u_new)
        ang = L[k] + dL[k]
        R = quat_to_matrix(q[k, 3:])
        omega = R @ inv_i @ R.T @ ang
        wl = np.linalg.norm(omega)
        qr = q[k, 3:]
        if wl > 0.0:
            qr = quat_mul(quat_axis_angle(omega / wl, dt * wl), qr)
            qr = qr / np.linalg.norm(qr)
        R2 = quat_to_matrix(qr)
        q_out[k] = np.concatenate([x_new, qr])
        U_out[k] = u_new
        L_out[k] = ang
        W_out[k] = R2 @ inv_i @ R2.T @ ang
        sc["U"][k] = np.abs(U[k]).max() + np.abs(dP[k]).max() / mass[k]
        sc["x"][k] = np.abs(q[k, :3]).max() + dt * (np.abs(U[k]).max() + sc["U"][k])
        sc["L"][k] = np.abs(L[k]).max() + np.abs(dL[k]).max()
        sc["w"][k] = np.linalg.norm(inv_i, 2) * np.linalg.norm(ang)
    return q_out, U_out, W_out, L_out, sc


def rigid_scatter(body, rest, body_q, body_v, body_w, *, count):
    """rigid.py's scatter (eq. 19-21), for active slots with body_i >= 0:
    x_i = x_k + R_k s_i,  u_i = U_k + omega_k x R_k s_i. Other slots: NaN (not written).
    Returns (x, v, scale_x, scale_v)."""
    body = np.asarray(body)
    rest = np.asarray(rest, np.float64)
    n = len(body)
    x = np.full((n, 3), np.nan)
    v = np.full((n, 3), np.nan)
    sx = np.zeros(n)
    sv = np.zeros(n)
    for i in range(count):
        k = int(body[i])
        if k < 0:
            continue
        r = quat_to_matrix(body_q[k][3:]) @ rest[i]
        x[i] = np.asarray(body_q[k][:3], np.float64) + r
        v[i] = np.asarray(body_v[k], np.float64) + np.cross(np.asarray(body_w[k], np.float64), r)
        sx[i] = np.abs(body_q[k][:3]).max() + np.linalg.norm(r)
        sv[i] = np.abs(body_v[k]).max() + np.linalg.norm(body_w[k]) * np.linalg.norm(r)
    return x, v, sx, sv

"""Brute-force NumPy (float64, O(N^2)) references for the warpmps kernels.

Written from the equations stated in the kernel docstrings (warpmps/kernels/*.py), not from the
Warp code. Particle kinds are given as names ("fluid", "wall", "dummy", "rigid", "small_rigid",
"small_wall"). Positions x: [N, 3] (m), diameters d: [N] (m), volumes V = d^3 (m^3).

Every function that sums over neighbours also returns a per-particle ``scale``: the sum of the
magnitudes of the quantities the float32 kernel adds up (with the weight re/r - 1 replaced by the
re/r it is computed from), so that a test can bound the float32 error of particle i by
rtol * scale[i] even where the terms cancel.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

MOVING = ("fluid", "rigid", "small_rigid")  # fluid and rigid-body particles move (integration docstring)
SMALL = ("small_rigid", "small_wall")


# ----------------------------------------------------------------------------- basics
def weight(r, re):
    """Eq. 7: w(r, re) = re / r - 1 for 0 < r <= re, else 0 (broadcasts r against re)."""
    r, re = np.broadcast_arrays(np.asarray(r, np.float64), np.asarray(re, np.float64))
    out = np.zeros(r.shape)
    m = (r > 0.0) & (r <= re)
    out[m] = re[m] / r[m] - 1.0
    return out


def pairs(x):
    """rij[i, j] = x_j - x_i and r[i, j] = |x_j - x_i| (float64)."""
    x = np.asarray(x, np.float64)
    rij = x[None, :, :] - x[:, None, :]
    return rij, np.sqrt(np.einsum("ijk,ijk->ij", rij, rij))


def neighbour_sets(x, radius):
    """[{j != i : |x_j - x_i| < radius} for each i]."""
    _, r = pairs(x)
    n = len(r)
    return [set(int(j) for j in np.nonzero((r[i] < radius) & (np.arange(n) != i))[0]) for i in range(n)]


def overlapping(x, d, fraction):
    """[N] bool: particle i has a partner j != i with |x_j - x_i| < fraction (d_i + d_j) / 2."""
    _, r = pairs(x)
    lim = fraction * 0.5 * (np.asarray(d, np.float64)[:, None] + np.asarray(d, np.float64)[None, :])
    close = r < lim
    np.fill_diagonal(close, False)
    return close.any(axis=1)


def _is(kind, names):
    return np.isin(np.asarray(kind), names)


def sees(kind, body=None):
    """S[i, j]: whether j enters i's MPS sums (j != i): small particles never do and have no sums;
    a rigid-body particle sees (and is seen by) water and its own body only."""
    kind = np.asarray(kind)
    n = len(kind)
    body = np.full(n, -1) if body is None else np.asarray(body)
    small = _is(kind, SMALL)
    bod = _is(kind, ("rigid", "small_rigid"))
    fluid = kind == "fluid"
    s = np.ones((n, n), bool)
    s[np.ix_(bod, ~fluid)] = False
    s[np.ix_(~fluid, bod)] = False
    same = (body[:, None] >= 0) & (body[:, None] == body[None, :])
    s |= same
    s[:, small] = False
    s[small, :] = False
    np.fill_diagonal(s, False)
    return s


def interacts(kind, body=None):
    """F[i, j]: whether j exerts a momentum-sum force on i: sees(), minus pairs of one rigid body."""
    s = sees(kind, body)
    if body is not None:
        body = np.asarray(body)
        s &= ~((body[:, None] >= 0) & (body[:, None] == body[None, :]))
    return s


def lattice_sums(re_ratio, re_lap_ratio, dim=3):
    """Direct sums over the ideal cubic lattice (unit spacing), neighbours j != 0:
    n0 = sum w(r, re), n0_grad = sum_{r < re} re / r, lap_norm = sum r^2 w(r, re_lap)."""
    m = int(math.ceil(max(re_ratio, re_lap_ratio)))
    n0 = n0_grad = lap_norm = 0.0
    for off in itertools.product(range(-m, m + 1), repeat=dim):
        r = math.sqrt(sum(c * c for c in off))
        if r == 0.0:
            continue
        if r < re_ratio:
            n0 += re_ratio / r - 1.0
            n0_grad += re_ratio / r
        if r < re_lap_ratio:
            lap_norm += r * r * (re_lap_ratio / r - 1.0)
    return n0, n0_grad, lap_norm


# ----------------------------------------------------------------------------- number density, EOS
def number_density(x, d, kind, re_ratio, body=None):
    """Eq. 8: n_i = sum_{j != i} [V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej)] / (2 V_i), r_e = re_ratio d;
    j must be seen by i; dummies get n = 0. Returns (n, scale)."""
    d = np.asarray(d, np.float64)
    kind = np.asarray(kind)
    vol = d**3
    re = re_ratio * d
    _, r = pairs(x)
    s = sees(kind, body)
    wi = weight(r, re[:, None])  # w(r_ij, r_ei)
    wj = weight(r, re[None, :])  # w(r_ij, r_ej)
    term = np.where(s, vol[None, :] * wi + vol[:, None] * wj, 0.0)
    mag = np.where(s, vol[None, :] * np.where(wi > 0, wi + 1, 0) + vol[:, None] * np.where(wj > 0, wj + 1, 0), 0.0)
    n = term.sum(1) / (2 * vol)
    scale = mag.sum(1) / (2 * vol)
    dummy = kind == "dummy"
    n[dummy] = 0.0
    scale[dummy] = 0.0
    return n, scale


def eos_pressure(n, kind, *, n0, rho0, c, eos, gamma, beta, allow_tension):
    """Linear p = c^2 rho0 (n - n0)/n0 or Tait p = rho0 c^2/gamma ((n/n0)^gamma - 1); p = 0 where
    n < beta n0 (free surface) and for dummies; p < 0 set to 0 unless allow_tension. Returns (p, scale)."""
    n = np.asarray(n, np.float64)
    if eos == "linear":
        p = c * c * rho0 * (n - n0) / n0
        scale = c * c * rho0 * (n + n0) / n0
    elif eos == "tait":
        p = rho0 * c * c / gamma * ((n / n0) ** gamma - 1.0)
        scale = rho0 * c * c / gamma * ((n / n0) ** gamma + 1.0)
    else:
        raise ValueError(eos)
    zero = (np.asarray(kind) == "dummy") | (n < beta * n0)
    if not allow_tension:
        zero |= p < 0.0
    p = np.where(zero, 0.0, p)
    return p, np.where(zero, 0.0, scale)


def pressure_min(x, d, kind, p, re_ratio, body=None):
    """p_hat_i = min(p_i, min_{j : r_ij < r_ei} p_j) over pressure-carrying (non-dummy) j seen by i.
    Undefined (NaN) for dummy i, which carry no pressure."""
    kind = np.asarray(kind)
    p = np.asarray(p, np.float64)
    _, r = pairs(x)
    re = re_ratio * np.asarray(d, np.float64)
    m = sees(kind, body) & (kind != "dummy")[None, :] & (r < re[:, None])
    cand = np.where(m, p[None, :], np.inf)
    out = np.minimum(p, cand.min(1))
    out[kind == "dummy"] = np.nan
    return out


# ----------------------------------------------------------------------------- accelerations
def viscous_pressure(alpha_rho_c_d, d0, rij, vij):
    """q_ij = alpha rho0 c d0 max(0, -u_ij . r_ij) / (|r_ij|^2 + 0.01 d0^2), u_ij = u_j - u_i."""
    approach = -np.einsum("...k,...k->...", vij, rij)
    return alpha_rho_c_d * np.maximum(approach, 0.0) / (np.einsum("...k,...k->...", rij, rij) + 0.01 * d0 * d0)


def pressure_gradient(x, v, d, kind, rho, p, p_hat, *, body=None, mode, alpha_rho_c_d, d0, re_ratio, n0, n0_grad, dim=3):
    """Eq. 2: a_i = -(1/rho_i) D0/(V_i N) sum_j (P_ij/|r_ij|^2) r_ij V_j W_ij over non-dummy j seen by i,
    r_ij = x_j - x_i; mode 0: P = p_j - p_hat_i, W = w(r, r_ei), N = n0; mode 1: P = p_i + p_j,
    W = w, N = n0; mode 2: P = p_i + p_j, W = r_ei / r (r < r_ei), N = n0_grad. P gets + q_ij when
    alpha_rho_c_d > 0. Only fluid and rigid particles are accelerated. Returns (a, scale)."""
    kind = np.asarray(kind)
    d = np.asarray(d, np.float64)
    v = np.asarray(v, np.float64)
    p = np.asarray(p, np.float64)
    p_hat = np.asarray(p_hat, np.float64)
    rho = np.asarray(rho, np.float64)
    vol = d**3
    re = re_ratio * d
    rij, r = pairs(x)
    inside = interacts(kind, body) & (kind != "dummy")[None, :] & (r < re[:, None])
    rs = np.where(inside, r, 1.0)  # safe divisor
    if mode == 2:
        w = re[:, None] / rs
    else:
        w = weight(rs, re[:, None])
    w_mag = re[:, None] / rs  # magnitude the kernel computes w from
    if mode == 0:
        P = p[None, :] - p_hat[:, None]
        P_mag = np.abs(p)[None, :] + np.abs(p_hat)[:, None]
    elif mode in (1, 2):
        P = p[:, None] + p[None, :]
        P_mag = np.abs(p)[:, None] + np.abs(p)[None, :]
    else:
        raise ValueError(mode)
    if alpha_rho_c_d > 0.0:
        vij = v[None, :, :] - v[:, None, :]
        q = viscous_pressure(alpha_rho_c_d, d0, rij, vij)
        P = P + q
        vmag = np.linalg.norm(v, axis=1)
        P_mag = P_mag + alpha_rho_c_d * (vmag[:, None] + vmag[None, :]) * rs / (rs**2 + 0.01 * d0 * d0)
    coef = np.where(inside, P / rs**2 * vol[None, :] * w, 0.0)
    g = np.einsum("ij,ijk->ik", coef, rij)
    mag = np.where(inside, P_mag / rs * vol[None, :] * w_mag, 0.0).sum(1)
    norm = n0_grad if mode == 2 else n0
    f = dim / (vol * norm) / rho
    a = -g * f[:, None]
    scale = mag * f
    still = ~_is(kind, MOVING)
    a[still] = 0.0
    scale[still] = 0.0
    return a, scale


def viscosity(x, v, d, kind, *, body=None, nu, re_lap_ratio, lap_norm, dim=3):
    """Eq. 3-4: nu <lap u>_i = 2 nu D0 / (V_i Lambda_i) sum_j (u_j - u_i)[V_j w(r, r_ei) + V_i w(r, r_ej)]/2,
    r_e = re_lap_ratio d, Lambda_i = lap_norm d_i^2, over non-dummy j seen by i; only fluid and rigid
    particles get an acceleration. Returns (a, scale)."""
    kind = np.asarray(kind)
    d = np.asarray(d, np.float64)
    v = np.asarray(v, np.float64)
    vol = d**3
    re = re_lap_ratio * d
    _, r = pairs(x)
    ok = interacts(kind, body) & (kind != "dummy")[None, :]
    wi = weight(r, re[:, None])
    wj = weight(r, re[None, :])
    wij = np.where(ok, 0.5 * (vol[None, :] * wi + vol[:, None] * wj), 0.0)
    wmag = np.where(ok, 0.5 * (vol[None, :] * np.where(wi > 0, wi + 1, 0) + vol[:, None] * np.where(wj > 0, wj + 1, 0)), 0.0)
    s = np.einsum("ij,ijk->ik", wij, v[None, :, :] - v[:, None, :])
    vmag = np.linalg.norm(v, axis=1)
    smag = (wmag * (vmag[:, None] + vmag[None, :])).sum(1)
    lam = lap_norm * d * d
    f = 2.0 * nu * dim / (vol * lam)
    a = s * f[:, None]
    scale = smag * f
    still = ~_is(kind, MOVING)
    a[still] = 0.0
    scale[still] = 0.0
    return a, scale


def collision(x, v, d, kind, rho, *, body=None, alpha, restitution, dt):
    """Collision model: for moving i, pairs seen by i with r < alpha (d_i + d_j)/2 and
    u_n = (u_j - u_i) . e_ij < 0 add (1 + e) m_j/(m_i + m_j) u_n e_ij to u_i (m_j/(m_i+m_j) = 1 for
    non-moving j), all from the velocities before the pass; x_i' = x_i + dt (u_i' - u_i).
    Non-moving particles are unchanged. Returns (x_out, v_out, scale_x, scale_v)."""
    kind = np.asarray(kind)
    x = np.asarray(x, np.float64)
    v = np.asarray(v, np.float64)
    d = np.asarray(d, np.float64)
    m = np.asarray(rho, np.float64) * d**3
    rij, r = pairs(x)
    lim = alpha * 0.5 * (d[:, None] + d[None, :])
    close = interacts(kind, body) & (r < lim) & (r > 0.0)
    rs = np.where(close, r, 1.0)
    e = rij / rs[:, :, None]
    un = np.einsum("ijk,ijk->ij", v[None, :, :] - v[:, None, :], e)
    hit = close & (un < 0.0)
    moving = _is(kind, MOVING)
    frac = np.where(moving[None, :], m[None, :] / (m[:, None] + m[None, :]), 1.0)
    coef = np.where(hit, (1.0 + restitution) * frac * un, 0.0)
    dv = np.einsum("ij,ijk->ik", coef, e)
    vmag = np.linalg.norm(v, axis=1)
    dv_mag = np.where(hit, (1.0 + restitution) * frac * (vmag[:, None] + vmag[None, :]), 0.0).sum(1)
    dv[~moving] = 0.0
    dv_mag[~moving] = 0.0
    v_out = v + dv
    x_out = x + dt * dv
    return x_out, v_out, np.abs(x).max(1) + dt * dv_mag, vmag + dv_mag


# ----------------------------------------------------------------------------- time integration
def gravity_at(t, gravity, ramp):
    """g(t) = g S(t / T_ramp), S(s) = 3 s^2 - 2 s^3, S = 1 for t >= T_ramp or T_ramp <= 0."""
    g = np.asarray(gravity, np.float64)
    if ramp <= 0.0 or t >= ramp:
        return g
    s = t / ramp
    return g * (3 * s * s - 2 * s**3)


def predictor(x, v, kind, a_visc, *, dt, t, gravity, ramp):
    """u* = u + dt (a_visc + g(t)), x* = x + dt u* for fluid and rigid; others unchanged.
    Returns (x*, v*, scale_x, scale_v)."""
    x = np.asarray(x, np.float64)
    v = np.asarray(v, np.float64)
    a = np.asarray(a_visc, np.float64) + gravity_at(t, gravity, ramp)[None, :]
    moving = _is(kind, MOVING)[:, None]
    vs = np.where(moving, v + dt * a, v)
    xs = np.where(moving, x + dt * vs, x)
    sv = np.abs(v).max(1) + dt * np.abs(a).max(1)
    return xs, vs, np.abs(x).max(1) + dt * sv, sv


def corrector(x_star, v_star, kind, a_p, *, dt):
    """u = u* + dt a^p, x = x* + dt^2 a^p for fluid and rigid; others unchanged.
    Returns (x, v, scale_x, scale_v)."""
    x = np.asarray(x_star, np.float64)
    v = np.asarray(v_star, np.float64)
    a = np.asarray(a_p, np.float64)
    moving = _is(kind, MOVING)[:, None]
    vn = np.where(moving, v + dt * a, v)
    xn = np.where(moving, x + dt * dt * a, x)
    amag = np.abs(a).max(1)
    return xn, vn, np.abs(x).max(1) + dt * dt * amag, np.abs(v).max(1) + dt * amag


def body_pressure(x, d, kind, p, re_ratio):
    """Body particles (kind rigid): p_i = sum_j w(r_ij, r_ei) p_j / sum_j w over water j within r_ei,
    0 with none; every other particle keeps its p. Returns (p_out, scale = max |p_j| in range)."""
    kind = np.asarray(kind)
    d = np.asarray(d, np.float64)
    p = np.asarray(p, np.float64)
    _, r = pairs(x)
    re = re_ratio * d
    w = np.where((kind == "fluid")[None, :], weight(r, re[:, None]), 0.0)
    np.fill_diagonal(w, 0.0)
    sw = w.sum(1)
    out = p.copy()
    rigid = kind == "rigid"
    mean = np.where(sw > 0, (w * p[None, :]).sum(1) / np.where(sw > 0, sw, 1.0), 0.0)
    out[rigid] = mean[rigid]
    scale = np.where(w > 0, np.abs(p)[None, :], 0.0).max(1)
    return out, scale

"""Brute-force NumPy (float64) references for the particle emitters and the bridge-scene gauges
(warpmps/kernels/inflow.py, outflow.py, feeder.py, channel_gauges.py, deck_force.py).

Written from the equations and rules in those modules' docstrings, not from the Warp code. Kinds
are names ("fluid", "wall", "dummy", "rigid", "small_rigid", "small_wall", "inflow", "removed");
positions x [N, 3] (m), velocities v [N, 3] (m/s), diameters d [N] (m), volumes V = d^3 (m^3).
Where a reference returns a float sum it also returns ``scale``, the sum of the magnitudes of the
terms the float32 kernel adds up, so that a test can bound the float32 error by rtol * scale.
"""

from __future__ import annotations

import numpy as np

from .reference_rigid import quat_to_matrix  # noqa: F401  (re-exported: x = c + R(q) s)

BODY = ("rigid", "small_rigid")


# ----------------------------------------------------------------------------- inflow (soluble moving wall)
def inflow_step(x, kind, *, dt, velocity, release_x):
    """inflow.py: every buffer particle moves x -> x + U dt; those with (x + U dt) . e_x >= x_r
    (past the release plane) become water. Returns (x_new [N, 3], crossed [N] bool, moved [N] bool)."""
    x = np.asarray(x, np.float64)
    kind = np.asarray(kind)
    moved = kind == "inflow"
    x_new = x.copy()
    x_new[moved] = x[moved] + dt * np.asarray(velocity, np.float64)
    crossed = moved & (x_new[:, 0] >= release_x)
    return x_new, crossed, moved


# ----------------------------------------------------------------------------- outflow
def leaves(p, *, x_out, z_out, x_far, x_back, y_lo, y_hi, z_floor):
    """outflow.py: past the outflow plane and below the level, or beyond x_far, or upstream of x_back,
    or outside y_lo <= y <= y_hi, or below z_floor."""
    p = np.asarray(p, np.float64).reshape(-1, 3)
    return (((p[:, 0] > x_out) & (p[:, 2] < z_out)) | (p[:, 0] > x_far) | (p[:, 0] < x_back) | (p[:, 1] < y_lo) | (p[:, 1] > y_hi)
            | (p[:, 2] < z_floor))


def outflow_removed(x, kind, body, body_com, **planes):
    """Which particles the outflow removes: water by its own position, a body particle (``rigid`` /
    ``small_rigid``) by its body's centre of mass body_com [K, 3]; no other kind. Returns
    (removed [N] bool, water_removed [N] bool)."""
    kind = np.asarray(kind)
    body = np.asarray(body)
    water = (kind == "fluid") & leaves(x, **planes)
    com_out = leaves(body_com, **planes) if len(body_com) else np.zeros(0, bool)
    is_body = np.isin(kind, BODY)
    bodies = is_body & com_out[np.maximum(body, 0)] if len(body_com) else np.zeros(len(kind), bool)
    return water | bodies, water


def parked_position(pid, spacing):
    """Where a removed particle waits: (pid mod 1024, (pid div 1024) mod 1024, 0) * spacing + (0, 0, -1e4)."""
    pid = np.asarray(pid, np.int64)
    return np.stack([(pid % 1024) * spacing, ((pid // 1024) % 1024) * spacing, np.full(pid.shape, -1.0e4)], axis=-1)


# ----------------------------------------------------------------------------- feeder
def transform_points(q, rest):
    """x_m = c + R(q) s_m for a pose q = (c (3), quaternion x, y, z, w (4)); returns (x, scale) with
    scale = |c| + |s_m| per point (the size of what the float32 kernel adds up)."""
    q = np.asarray(q, np.float64)
    rest = np.asarray(rest, np.float64)
    R = quat_to_matrix(q[3:])
    x = q[:3] + rest @ R.T
    return x, np.linalg.norm(q[:3]) + np.linalg.norm(rest, axis=1)


def feeder_extent(q, rest, d):
    """The next log's footprint (feeder.py): the x-y box of its particles' centres at the release pose
    q, grown by one particle diameter (the largest, d_max), and (z) the depth of its lowest particle
    below the centre of mass, grown the same: e = (max |r_x|, max |r_y|, -min r_z) + d_max, r = R(q) s."""
    r = np.asarray(rest, np.float64) @ quat_to_matrix(np.asarray(q, np.float64)[3:]).T
    return np.array([np.abs(r[:, 0]).max(), np.abs(r[:, 1]).max(), -r[:, 2].min()]) + float(np.max(d))


def feeder_probe(x, d, kind, centre, extent):
    """feeder.py: the next log's footprint is |x - c_x| <= e_x, |y - c_y| <= e_y; returns (the highest
    water-particle top z + d/2 in it (-inf: none), whether a body particle (rigid, small_rigid) is in
    it above the new log's lowest particle less a diameter, z > c_z - e_z)."""
    x = np.asarray(x, np.float64)
    kind = np.asarray(kind)
    inside = (np.abs(x[:, 0] - centre[0]) <= extent[0]) & (np.abs(x[:, 1] - centre[1]) <= extent[1])
    water = inside & (kind == "fluid")
    top = float(np.max(x[water, 2] + 0.5 * np.asarray(d, np.float64)[water])) if np.any(water) else -np.inf
    return top, bool(np.any(inside & np.isin(kind, BODY) & (x[:, 2] > centre[2] - extent[2])))


# ----------------------------------------------------------------------------- channel gauges
def column_level(x, d, kind, *, x0, y0, dc, nx, ny, z_bed):
    """channel_gauges.py, column method: column c = ix * ny + iy of the d x d cells of the window;
    z_top[c] = max over its water particles of z + d/2 (None: no water); fill[c] = sum of V_j over
    its water and log particles (``rigid``, ``small_rigid``) with z_bed <= z_j < z_top[c].
    Returns (top [nx*ny] (-inf where no water), fill [nx*ny], scale [nx*ny] = the fill's terms summed,
    members: list of slot lists counted in each column)."""
    x = np.asarray(x, np.float64)
    d = np.asarray(d, np.float64)
    kind = np.asarray(kind)
    ix = np.floor((x[:, 0] - x0) / dc).astype(np.int64)
    iy = np.floor((x[:, 1] - y0) / dc).astype(np.int64)
    inside = (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
    col = np.where(inside, ix * ny + iy, -1)
    top = np.full(nx * ny, -np.inf)
    fill = np.zeros(nx * ny)
    members = [[] for _ in range(nx * ny)]
    for i in np.nonzero(inside & (kind == "fluid"))[0]:
        top[col[i]] = max(top[col[i]], x[i, 2] + 0.5 * d[i])
    for i in np.nonzero(inside & np.isin(kind, ("fluid",) + BODY))[0]:
        c = col[i]
        if z_bed <= x[i, 2] < top[c]:
            fill[c] += d[i] ** 3
            members[c].append(int(i))
    return top, fill, fill.copy(), members


def section_flux(x, v, d, kind, *, x_s, length, y0, y1):
    """Q = sum over water j with |x_j - x_s| < l/2 (and y0 <= y_j < y1) of V_j u_j,x / l; returns (Q, scale, count)."""
    x = np.asarray(x, np.float64)
    v = np.asarray(v, np.float64)
    d = np.asarray(d, np.float64)
    sel = (np.asarray(kind) == "fluid") & (np.abs(x[:, 0] - x_s) < 0.5 * length) & (x[:, 1] >= y0) & (x[:, 1] < y1)
    terms = d[sel] ** 3 * v[sel, 0] / length
    return float(terms.sum()), float(np.abs(terms).sum()), int(sel.sum())


def projected_area(x, kind, body, *, x0, x1, y0, z0, dc, ny, nz, body_count):
    """Log particles (``rigid``) with x0 <= x < x1 mark the cell (iy, iz) (index iz * ny + iy) of the
    cross-section they fall in; a body with a particle in that x range is in range."""
    x = np.asarray(x, np.float64)
    kind = np.asarray(kind)
    body = np.asarray(body)
    mark = np.zeros(ny * nz, np.int32)
    flagged = np.zeros(body_count, np.int32)
    sel = (kind == "rigid") & (x[:, 0] >= x0) & (x[:, 0] < x1)
    for i in np.nonzero(sel)[0]:
        iy = int(np.floor((x[i, 1] - y0) / dc))
        iz = int(np.floor((x[i, 2] - z0) / dc))
        if 0 <= iy < ny and 0 <= iz < nz:
            mark[iz * ny + iy] = 1
        if body[i] >= 0:
            flagged[body[i]] = 1
    return mark, flagged


# ----------------------------------------------------------------------------- deck force
def deck_force(x, d, kind, p, p_min, deck, *, mode, re_ratio, n0, n0_grad, pressure_scale, area_factor, dim=3.0,
               water_kinds_excluded=("dummy", "small_wall")):
    """deck_force.py. Water: F_deck,water = -sum_i sum_{j in deck} F_ij with the pressure-gradient
    pair force F_ij = -(D0 / n0) P_ij V_j w_ij r_ij / |r_ij|^2, r_ij = x_j - x_i, over water i and
    deck j that enter eq. 2 (not dummy, not small wall), w = w(r, r_e,i) (eq. 7, r_e,i = re_ratio d_i),
    P_ij = p_j - p_hat_i (mode 0), p_i + p_j (mode 1); mode 2: the gradient weight r_e / r (for
    r < r_e) and n0_grad for n0. Logs: F_deck,logs = sum over body particles i and deck j with
    r < d_ij = (d_i + d_j) / 2 of p_c A e_ij, p_c = k rho0 c^2 (d_ij / r - 1), A = gamma pi d_ij^2,
    e_ij = r_ij / r. ``deck`` [N] bool. Returns (water [3], logs [3], water_scale, logs_scale,
    water_pairs, logs_pairs). ``water_kinds_excluded`` lets a test show that the exclusion matters."""
    x = np.asarray(x, np.float64)
    d = np.asarray(d, np.float64)
    kind = np.asarray(kind)
    p = np.asarray(p, np.float64)
    p_min = np.asarray(p_min, np.float64)
    deck = np.asarray(deck, bool)
    vol = d**3
    norm = n0_grad if mode == 2 else n0
    f_w, f_l = np.zeros(3), np.zeros(3)
    s_w = s_l = 0.0
    n_w = n_l = 0
    for i in range(len(x)):
        water = kind[i] == "fluid"
        log = kind[i] in BODY
        if not (water or log):
            continue
        re = re_ratio * d[i]
        for j in np.nonzero(deck)[0]:
            rij = x[j] - x[i]
            r = float(np.linalg.norm(rij))
            if r <= 0.0:
                continue
            if water:
                if kind[j] in water_kinds_excluded or r >= re:
                    continue
                pij = p[j] - p_min[i] if mode == 0 else p[i] + p[j]
                w = re / r if mode == 2 else re / r - 1.0
                term = dim / norm * pij * vol[j] * w / r**2 * rij
                f_w += term
                s_w += dim / norm * abs(pij) * vol[j] * (re / r) / r  # |term|, the weight counted as the re/r it is computed from
                n_w += 1
            else:
                dij = 0.5 * (d[i] + d[j])
                if r >= dij:
                    continue
                area = area_factor * dij * dij
                f_l += pressure_scale * (dij / r - 1.0) * area / r * rij
                s_l += pressure_scale * (dij / r) * area
                n_l += 1
    return f_w, f_l, s_w, s_l, n_w, n_l

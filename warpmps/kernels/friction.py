"""Friction between particles of different logs and between logs and walls (eq. 9).

For a contact pair of :mod:`.contact` (distance r < d_ij), eq. 9's normal force is the pair's
contact normal force, N = |p_c| gamma pi d_ij^2 plus its normal damping (the text's pressure factor
is garbled; this reading uses the pressure that pushes the two solids apart, BRIEF section 4), and
the friction force on i opposes the slip,

    F_i = min(mu N, m_ij |xi| / dt) xi / |xi|,   xi = (u_j - u_i) - ((u_j - u_i) . e_ij) e_ij,

with m_ij the pair's reduced contact mass along the slip direction (:mod:`.contact`: each of a
body's N_b contacts moves its share of the body's effective mass at that point, rotation
included). The cap m_ij |xi| / dt is the impulse that stops the pair's slip in one step, so no pair's
friction alone ever reverses its slip, and the N_b contacts of a translating body together at
most stop it. (A body that also turns on several contacts can see a small slip reversed by the
impulses of its other contacts, which this one-pass, Jacobi-style cap does not see.) With
the default mu = 0.25 and gamma = 0.2, mu gamma pi = 0.157 as in the paper. Antisymmetric in
(i, j). Output: the acceleration sum_j F_ij / m_i.
"""

import warp as wp

from .contact import BodyArrays, ContactParams, contact_pair, is_body, normal_force, pair_contact_mass


@wp.kernel
def friction(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: ContactParams,
    dt: wp.array(dtype=float),
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_density: wp.array(dtype=float),
    bodies: BodyArrays,
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_a: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if i >= count[0]:
        return
    ki = particle_kind[i]
    h = dt[0]
    if not is_body(ki) or h <= 0.0:
        particle_a[i] = wp.vec3(0.0)
        return
    bi = particle_body[i]
    xi = particle_x[i]
    vi = particle_v[i]
    di = particle_diameter[i]
    mi = particle_density[i] * particle_volume[i]
    f = wp.vec3(0.0)
    for j in wp.hash_grid_query(grid, xi, params.query_radius):
        hit, r, dij, e = contact_pair(i, j, count[0], ki, bi, xi, di, particle_kind, particle_body, particle_diameter, particle_x)
        if hit == 0:
            continue
        kj = particle_kind[j]
        u = particle_v[j] - vi
        xi_t = u - wp.dot(u, e) * e
        slip = wp.length(xi_t)
        if slip <= 0.0:
            continue
        normal = normal_force(params, r, dij, pair_contact_mass(bodies, i, bi, j, kj, particle_body[j], e), wp.dot(u, e))
        mij = pair_contact_mass(bodies, i, bi, j, kj, particle_body[j], xi_t / slip)
        ft = wp.min(params.mu * normal, mij * slip / h)
        f += (ft / slip) * xi_t
    particle_a[i] = f / mi

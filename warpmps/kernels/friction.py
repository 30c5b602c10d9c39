"""Friction between particles of different logs and between logs and walls (eq. 9).

For a contact pair of :mod:`.contact` (distance r < d_ij), eq. 9's normal force is the pair's
contact normal force, N = |p_c| gamma pi d_ij^2 plus its normal damping (the text's pressure factor
is garbled; this reading uses the pressure that pushes the two solids apart, BRIEF section 4), and
the friction force on i opposes the slip,

    F_i = min(mu N, m_ij |xi| / dt) xi / |xi|,   xi = (u_j - u_i) - ((u_j - u_i) . e_ij) e_ij,

with m_ij the pair's reduced contact mass (:mod:`.contact`: each contact moves its share
M_b / N_b of its body's mass). The cap m_ij |xi| / dt is the impulse that stops the pair's slip in
one step, and the N_b contacts of a body together stop at most its whole mass, so friction never
reverses the slip within a step. With
the default mu = 0.25 and gamma = 0.2, mu gamma pi = 0.157 as in the paper. Antisymmetric in
(i, j). Output: the acceleration sum_j F_ij / m_i.
"""

import warp as wp

from .contact import ContactParams, contact_mass, in_contact, is_body, normal_force, pair_mass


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
    body_mass: wp.array(dtype=float),
    body_contacts: wp.array(dtype=wp.int32),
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
    si = contact_mass(bi, body_mass, body_contacts)
    f = wp.vec3(0.0)
    for j in wp.hash_grid_query(grid, xi, params.query_radius):
        if j == i or j >= count[0]:
            continue
        kj = particle_kind[j]
        if not in_contact(ki, kj, bi, particle_body[j]):
            continue
        rij = particle_x[j] - xi
        r = wp.length(rij)
        dij = 0.5 * (di + particle_diameter[j])
        if r >= dij or r <= 0.0:
            continue
        e = rij / r
        u = particle_v[j] - vi
        xi_t = u - wp.dot(u, e) * e
        slip = wp.length(xi_t)
        if slip <= 0.0:
            continue
        mij = si
        if is_body(kj):
            mij = pair_mass(si, contact_mass(particle_body[j], body_mass, body_contacts), kj)
        normal = normal_force(params, r, dij, mij, wp.dot(u, e))
        ft = wp.min(params.mu * normal, mij * slip / h)
        f += (ft / slip) * xi_t
    particle_a[i] = f / mi

"""Particle collision model (Koshizuka & Oka 1996; Koshizuka lab's basic MPS code).

A pair closer than alpha (d_i + d_j)/2 and approaching, u_n = (u_j - u_i) . e_ij < 0 with
e_ij = (x_j - x_i)/|x_j - x_i|, exchanges normal momentum with restitution coefficient e:

    u_i <- u_i + (1 + e) m_j / (m_i + m_j) u_n e_ij

(walls and dummies are immovable: m_j / (m_i + m_j) = 1). Each particle sums the changes from all
its close neighbours using the velocities before the pass (Jacobi), and its predicted position
moves with the change: x*_i <- x*_i + dt (u_i' - u_i). This stops particles from clustering and
dissipates the energy of close approaches, which explicit pressure alone does not.
"""

import warp as wp

from .common import MPSParams, interacts, is_moving


@wp.kernel
def collision(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    alpha: float,
    restitution: float,
    dt: wp.array(dtype=float),
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_density: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_x_out: wp.array(dtype=wp.vec3),
    particle_v_out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    xi = particle_x[i]
    vi = particle_v[i]
    if i >= count[0] or dt[0] <= 0.0:  # inactive slots pass through; a zero step changes nothing
        particle_x_out[i] = xi
        particle_v_out[i] = vi
        return
    ki = particle_kind[i]
    bi = particle_body[i]
    if not is_moving(ki):
        particle_x_out[i] = xi
        particle_v_out[i] = vi
        return
    di = particle_diameter[i]
    mi = particle_density[i] * particle_volume[i]
    dv = wp.vec3(0.0)
    # the largest collision distance of i: alpha (d_i + d_max) / 2, with d_max = query_radius / re_ratio
    # (widened by 1e-4 so that float32 rounding of that quotient never cuts a partner of size d_max);
    # querying with it visits only the cells that can hold a colliding partner
    cut = 1.0001 * alpha * 0.5 * (di + params.query_radius / params.re_ratio)
    for j in wp.hash_grid_query(grid, xi, cut):
        rij = particle_x[j] - xi  # distance first (see number_density)
        r2 = wp.dot(rij, rij)
        if not (r2 < cut * cut) or j == i or j >= count[0]:
            continue
        kj = particle_kind[j]
        if not interacts(ki, kj, bi, particle_body[j]):
            continue
        r = wp.sqrt(r2)
        lim = alpha * 0.5 * (di + particle_diameter[j])
        if r < lim and r > 0.0:
            e = rij / r
            un = wp.dot(particle_v[j] - vi, e)
            if un < 0.0:
                frac = float(1.0)
                if is_moving(kj):
                    mj = particle_density[j] * particle_volume[j]
                    frac = mj / (mi + mj)
                dv += ((1.0 + restitution) * frac * un) * e
    particle_v_out[i] = vi + dv
    particle_x_out[i] = xi + dt[0] * dv

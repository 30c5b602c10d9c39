"""Local minimum pressure for the standard MPS gradient (Koshizuka & Oka 1996).

    p_hat_i = min( p_i, min_{j : r_ij < r_ei} p_j )

over the particles that carry pressure. Used by the ``standard`` variant of eq. 2.
"""

import warp as wp

from .common import DUMMY, MPSParams, sees


@wp.kernel
def pressure_min(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    particle_p_min: wp.array(dtype=float),
):
    i = wp.tid()
    if i >= count[0]:
        return
    ki = particle_kind[i]
    bi = particle_body[i]
    pm = particle_p[i]
    if ki != DUMMY:
        xi = particle_x[i]
        rei = params.re_ratio * particle_diameter[i]
        for j in wp.hash_grid_query(grid, xi, rei):
            rij = particle_x[j] - xi  # distance first (see number_density)
            if wp.dot(rij, rij) >= rei * rei or j == i or j >= count[0]:
                continue
            kj = particle_kind[j]
            if kj == DUMMY or not sees(ki, kj, bi, particle_body[j]):
                continue
            pm = wp.min(pm, particle_p[j])
    particle_p_min[i] = pm

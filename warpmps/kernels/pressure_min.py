"""Local minimum pressure for the standard MPS gradient (Koshizuka & Oka 1996).

    p_hat_i = min( p_i, min_{j : r_ij < r_ei} p_j )

over the particles that carry pressure. Used by the ``standard`` variant of eq. 2. Iterates over the
shared neighbour list where it holds all of i's neighbours, else over the hash grid.
"""

import warp as wp

from .common import DUMMY, MPSParams, sees
from .neighbors import NeighborList, listed


@wp.func
def lower(pm: float, i: int, j: int, ki: int, bi: int, xi: wp.vec3, rei: float, count: int,
          particle_kind: wp.array(dtype=wp.int32), particle_body: wp.array(dtype=wp.int32),
          particle_x: wp.array(dtype=wp.vec3), particle_p: wp.array(dtype=float)):
    """min(pm, p_j) if j is a pressure neighbour of i within r_ei, else pm."""
    rij = particle_x[j] - xi  # distance first: most grid candidates are out of range
    if not (wp.dot(rij, rij) < rei * rei) or j == i or j >= count:
        return pm
    kj = particle_kind[j]
    if kj == DUMMY or not sees(ki, kj, bi, particle_body[j]):
        return pm
    return wp.min(pm, particle_p[j])


@wp.kernel
def pressure_min(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    nbr: NeighborList,
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    particle_p_min: wp.array(dtype=float),
):
    i = wp.tid()
    n = count[0]
    if i >= n:
        return
    ki = particle_kind[i]
    bi = particle_body[i]
    pm = particle_p[i]
    if ki != DUMMY:
        xi = particle_x[i]
        rei = params.re_ratio * particle_diameter[i]
        if listed(nbr, i):
            for k in range(nbr.count[i]):
                pm = lower(pm, i, nbr.index[k, i], ki, bi, xi, rei, n, particle_kind, particle_body, particle_x, particle_p)
        else:
            for j in wp.hash_grid_query(grid, xi, rei):
                pm = lower(pm, i, j, ki, bi, xi, rei, n, particle_kind, particle_body, particle_x, particle_p)
    particle_p_min[i] = pm

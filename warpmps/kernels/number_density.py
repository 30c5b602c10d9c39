"""Particle number density for particles of different sizes (eq. 8).

    n_i = sum_{j != i} [ V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej) ] / (2 V_i)

with w the weight of eq. 7, r_ei = re_ratio * d_i and V the particle volume. For equal sizes this is
the classic n_i = sum_j w(r_ij, r_e). Dummy particles contribute to their neighbours' density but
get none themselves (n = 0).

With ``nbr.use`` set, the pass also records the pairs it summed over in the shared neighbour list
(:class:`.neighbors.NeighborList`) for the passes that follow on the same positions.
"""

import warp as wp

from .common import DUMMY, MPSParams, sees, weight
from .neighbors import NeighborList


@wp.kernel
def number_density(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_n: wp.array(dtype=float),
    nbr: NeighborList,
):
    i = wp.tid()
    if i >= count[0]:
        return
    ki = particle_kind[i]
    bi = particle_body[i]
    if ki == DUMMY:
        particle_n[i] = 0.0
        if nbr.use != 0:
            nbr.count[i] = 0
        return
    xi = particle_x[i]
    rei = params.re_ratio * particle_diameter[i]
    vi = particle_volume[i]
    s = float(0.0)
    k = int(0)
    qr = params.query_radius
    for j in wp.hash_grid_query(grid, xi, qr):
        # distance first: most candidates of the cells are out of range, and are rejected
        # after reading their position only (written so that a non-finite distance is rejected too)
        rij = particle_x[j] - xi
        r2 = wp.dot(rij, rij)
        if not (r2 < qr * qr) or j == i or j >= count[0]:
            continue
        if not sees(ki, particle_kind[j], bi, particle_body[j]):
            continue
        r = wp.sqrt(r2)
        rej = params.re_ratio * particle_diameter[j]
        s += particle_volume[j] * weight(r, rei) + vi * weight(r, rej)
        if nbr.use != 0:
            if k < nbr.max_neighbors:
                nbr.index[k, i] = j
            k += 1
    particle_n[i] = s / (2.0 * vi)
    if nbr.use != 0:
        nbr.count[i] = k

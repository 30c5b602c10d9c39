"""Particle number density for particles of different sizes (eq. 8).

    n_i = sum_{j != i} [ V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej) ] / (2 V_i)

with w the weight of eq. 7, r_ei = re_ratio * d_i and V the particle volume. For equal sizes this is
the classic n_i = sum_j w(r_ij, r_e). Dummy particles contribute to their neighbours' density but
get none themselves (n = 0). The sum runs over the step's neighbour list where it is valid for i
(:class:`.neighbors.NeighborList`), else over the hash grid's cells.
"""

import warp as wp

from .common import DUMMY, MPSParams, sees, weight
from .neighbors import NeighborList, listed


@wp.func
def pair_density(i: int, j: int, ki: int, bi: int, xi: wp.vec3, rei: float, vi: float, qr: float, count: int, re_ratio: float,
                 particle_kind: wp.array(dtype=wp.int32), particle_body: wp.array(dtype=wp.int32),
                 particle_diameter: wp.array(dtype=float), particle_volume: wp.array(dtype=float),
                 particle_x: wp.array(dtype=wp.vec3)):
    """V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej), or 0 for a pair out of range or unseen."""
    # distance first: most grid candidates are out of range and are rejected after reading their
    # position only (written so that a non-finite distance is rejected too)
    rij = particle_x[j] - xi
    r2 = wp.dot(rij, rij)
    if not (r2 < qr * qr) or j == i or j >= count:
        return 0.0
    if not sees(ki, particle_kind[j], bi, particle_body[j]):
        return 0.0
    r = wp.sqrt(r2)
    rej = re_ratio * particle_diameter[j]
    return particle_volume[j] * weight(r, rei) + vi * weight(r, rej)


@wp.kernel
def number_density(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    nbr: NeighborList,
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_n: wp.array(dtype=float),
):
    i = wp.tid()
    n = count[0]
    if i >= n:
        return
    ki = particle_kind[i]
    bi = particle_body[i]
    if ki == DUMMY:
        particle_n[i] = 0.0
        return
    xi = particle_x[i]
    rei = params.re_ratio * particle_diameter[i]
    vi = particle_volume[i]
    qr = params.query_radius
    s = float(0.0)
    if listed(nbr, i):
        for k in range(nbr.count[i]):
            s += pair_density(i, nbr.index[k, i], ki, bi, xi, rei, vi, qr, n, params.re_ratio,
                              particle_kind, particle_body, particle_diameter, particle_volume, particle_x)
    else:
        for j in wp.hash_grid_query(grid, xi, qr):
            s += pair_density(i, j, ki, bi, xi, rei, vi, qr, n, params.re_ratio,
                              particle_kind, particle_body, particle_diameter, particle_volume, particle_x)
    particle_n[i] = s / (2.0 * vi)

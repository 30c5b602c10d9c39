"""Viscous acceleration by the MPS Laplacian for particles of different sizes (eq. 3-4).

    nu <lap u>_i = 2 nu D0 / (V_i Lambda_i) sum_j (u_j - u_i) [V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej)] / 2

with radii r_e = re_lap_ratio * d. Lambda_i is taken from the ideal lattice of particle i's own size,
Lambda_i = lap_norm * d_i^2 (lap_norm = sum over the lattice of (r/d)^2 w), which for equal sizes is
the classic lambda n0 of Koshizuka & Oka. Walls enter with their (zero) velocity: no slip.
Dummy particles do not enter the sum; only fluid and rigid particles get an acceleration. The sum
runs over the step's neighbour list where it is valid for i, else over the hash grid.
"""

import warp as wp

from .common import DUMMY, MPSParams, is_moving, interacts, weight
from .neighbors import NeighborList, listed


@wp.func
def pair_viscosity(i: int, j: int, ki: int, bi: int, xi: wp.vec3, vi: wp.vec3, rei: float, voli: float, qr: float, count: int,
                   re_lap_ratio: float, particle_kind: wp.array(dtype=wp.int32), particle_body: wp.array(dtype=wp.int32),
                   particle_diameter: wp.array(dtype=float), particle_volume: wp.array(dtype=float),
                   particle_x: wp.array(dtype=wp.vec3), particle_v: wp.array(dtype=wp.vec3)):
    """(u_j - u_i) [V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej)] / 2, or 0 for a pair out of range or not interacting."""
    rij = particle_x[j] - xi  # distance first (see number_density)
    r2 = wp.dot(rij, rij)
    if not (r2 < qr * qr) or j == i or j >= count:
        return wp.vec3(0.0)
    kj = particle_kind[j]
    if kj == DUMMY or not interacts(ki, kj, bi, particle_body[j]):
        return wp.vec3(0.0)
    r = wp.sqrt(r2)
    rej = re_lap_ratio * particle_diameter[j]
    wij = 0.5 * (particle_volume[j] * weight(r, rei) + voli * weight(r, rej))
    if wij > 0.0:
        return wij * (particle_v[j] - vi)
    return wp.vec3(0.0)


@wp.kernel
def viscosity(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    nbr: NeighborList,
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_a: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    n = count[0]
    if i >= n:
        return
    ki = particle_kind[i]
    bi = particle_body[i]
    if not is_moving(ki):
        particle_a[i] = wp.vec3(0.0)
        return
    xi = particle_x[i]
    vi = particle_v[i]
    di = particle_diameter[i]
    rei = params.re_lap_ratio * di
    voli = particle_volume[i]
    qr = params.lap_query_radius
    s = wp.vec3(0.0)
    if listed(nbr, i):
        for k in range(nbr.count[i]):
            s += pair_viscosity(i, nbr.index[k, i], ki, bi, xi, vi, rei, voli, qr, n, params.re_lap_ratio,
                                particle_kind, particle_body, particle_diameter, particle_volume, particle_x, particle_v)
    else:
        for j in wp.hash_grid_query(grid, xi, qr):
            s += pair_viscosity(i, j, ki, bi, xi, vi, rei, voli, qr, n, params.re_lap_ratio,
                                particle_kind, particle_body, particle_diameter, particle_volume, particle_x, particle_v)
    lam = params.lap_norm * di * di
    particle_a[i] = (2.0 * params.nu * params.dim / (voli * lam)) * s

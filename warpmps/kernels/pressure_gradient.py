"""Pressure-gradient acceleration for particles of different sizes (eq. 2).

    a_i = -(1/rho_i) <grad p>_i,
    <grad p>_i = D0 / (V_i n0) sum_j (P_ij / |r_ij|^2) r_ij V_j w(|r_ij|, r_ei),   r_ij = x_j - x_i

with P_ij = p_j - p_hat_i (``standard``; p_hat the local minimum, Koshizuka & Oka) or
P_ij = p_i + p_j (``symmetric``, explicit MPS of Oochi et al. 2010).

``conservative`` (mode 2) is the symmetric form with the weight w replaced by the gradient weight
w_g(r, r_e) = r_e / r = -r dw/dr for r < r_e, and n0 by its ideal-lattice sum n0_grad: the pair
forces are then the derivative of the equation of state's energy sum_i V_i p_i^2 / (2 rho0 c^2),
so explicit pressure conserves energy instead of slowly pumping it into still water, which the
w / r^2 form of eq. 2 does (docs/validation.md). rho_i is the particle's own
density (water or log), so buoyancy on a log comes from this term. Only fluid and rigid particles
are accelerated; dummy particles do not enter the sum. With ``alpha_rho_c_d`` > 0 the artificial
viscous pressure q_ij of :mod:`.artificial_viscosity` is added to P_ij. The sum runs over the
shared neighbour list where it holds all of i's neighbours, else over the hash grid.
"""

import warp as wp

from .artificial_viscosity import viscous_pressure
from .common import DUMMY, MPSParams, is_moving, interacts, weight
from .neighbors import NeighborList, listed


@wp.func
def pair_term(i: int, j: int, ki: int, bi: int, xi: wp.vec3, vi: wp.vec3, pi: float, p_ref: float, rei: float, count: int,
              mode: int, alpha_rho_c_d: float, d0: float,
              particle_kind: wp.array(dtype=wp.int32), particle_body: wp.array(dtype=wp.int32),
              particle_volume: wp.array(dtype=float), particle_x: wp.array(dtype=wp.vec3),
              particle_v: wp.array(dtype=wp.vec3), particle_p: wp.array(dtype=float)):
    """(P_ij / r^2) V_j w r_ij, the pair's term of eq. 2's sum (zero for a pair out of range or
    not interacting)."""
    rij = particle_x[j] - xi  # distance first: most grid candidates are out of range; w = 0 beyond r_ei
    r2 = wp.dot(rij, rij)
    if not (r2 < rei * rei) or j == i or j >= count:
        return wp.vec3(0.0)
    kj = particle_kind[j]
    if kj == DUMMY or not interacts(ki, kj, bi, particle_body[j]):
        return wp.vec3(0.0)
    r = wp.sqrt(r2)
    w = weight(r, rei)
    if w <= 0.0:
        return wp.vec3(0.0)
    pij = particle_p[j] - p_ref
    if mode != 0:
        pij = pi + particle_p[j]
    if mode == 2:
        w = rei / r
    if alpha_rho_c_d > 0.0:
        pij += viscous_pressure(alpha_rho_c_d, d0, rij, particle_v[j] - vi)
    return (pij / r2 * particle_volume[j] * w) * rij


@wp.kernel
def pressure_gradient(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    nbr: NeighborList,
    mode: int,
    alpha_rho_c_d: float,
    d0: float,
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_density: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    particle_p_min: wp.array(dtype=float),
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
    rei = params.re_ratio * particle_diameter[i]
    pi = particle_p[i]
    p_ref = particle_p_min[i]
    vi = particle_v[i]
    g = wp.vec3(0.0)
    if listed(nbr, i):
        for k in range(nbr.count[i]):
            g += pair_term(i, nbr.index[k, i], ki, bi, xi, vi, pi, p_ref, rei, n, mode, alpha_rho_c_d, d0,
                           particle_kind, particle_body, particle_volume, particle_x, particle_v, particle_p)
    else:
        for j in wp.hash_grid_query(grid, xi, rei):
            g += pair_term(i, j, ki, bi, xi, vi, pi, p_ref, rei, n, mode, alpha_rho_c_d, d0,
                           particle_kind, particle_body, particle_volume, particle_x, particle_v, particle_p)
    norm = params.n0
    if mode == 2:
        norm = params.n0_grad
    g = g * (params.dim / (particle_volume[i] * norm))
    particle_a[i] = -g / particle_density[i]

"""Force of the water and the logs on the bridge deck (N), from the pair forces of the step.

Water: the pressure-gradient pair force (eq. 2) of deck particle j on water particle i is
F_ij = -(D0 / n0) P_ij V_j w_ij r_ij / |r_ij|^2 (r_ij = x_j - x_i, P_ij and w as the solver's
pressure-gradient mode uses them, artificial viscosity left out), so the deck takes
F_deck,water = -sum_i sum_{j in deck} F_ij.
Logs: the contact pressure of a log particle i on deck particle j (:mod:`.contact`, normal part
without damping, friction left out) gives F_deck,logs = sum p_c A e_ij, e_ij = (x_j - x_i)/r.
Deck particles are those with ids in [id_lo, id_hi). out[0] = water, out[1] = logs.
"""

import warp as wp

from .common import DUMMY, FLUID, SMALL_WALL, MPSParams, is_body_kind, weight
from .contact import ContactParams, contact_pressure


@wp.kernel
def deck_force(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    contact_params: ContactParams,
    mode: int,
    id_lo: int,
    id_hi: int,
    particle_kind: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    particle_p_min: wp.array(dtype=float),
    out: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if i >= count[0]:
        return
    ki = particle_kind[i]
    water = ki == FLUID
    if not water and not is_body_kind(ki):
        return
    xi = particle_x[i]
    di = particle_diameter[i]
    rei = params.re_ratio * di
    f_water = wp.vec3(0.0)
    f_logs = wp.vec3(0.0)
    norm = params.n0
    if mode == 2:
        norm = params.n0_grad
    radius = wp.max(params.query_radius, contact_params.query_radius)
    for j in wp.hash_grid_query(grid, xi, radius):
        if j >= count[0]:
            continue
        pid = particle_id[j]
        if pid < id_lo or pid >= id_hi:
            continue
        kj = particle_kind[j]
        rij = particle_x[j] - xi
        r = wp.length(rij)
        if r <= 0.0:
            continue
        if water:
            if kj == DUMMY or kj == SMALL_WALL:  # small wall particles are in no MPS sum
                continue
            w = weight(r, rei)
            if w > 0.0:
                pij = particle_p[j] - particle_p_min[i]
                if mode != 0:
                    pij = particle_p[i] + particle_p[j]
                if mode == 2:
                    w = rei / r
                f_water += (params.dim / norm * pij * particle_volume[j] * w / (r * r)) * rij
        else:
            dij = 0.5 * (di + particle_diameter[j])
            if r < dij:
                area = contact_params.area_factor * dij * dij
                f_logs += (contact_pressure(contact_params, r, dij) * area / r) * rij
    if water:
        wp.atomic_add(out, 0, f_water)
    else:
        wp.atomic_add(out, 1, f_logs)

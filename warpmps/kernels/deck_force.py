"""Force (N) and moment (N m) of the water and the bodies (logs) on a solid, from the pair forces of the step.

The solid is the set of particles with ids in [id_lo, id_hi) (e.g. a bridge deck, a named solid).

Water: the pressure-gradient pair force (eq. 2) of solid particle j on water particle i is
F_ij = -(D0 / n0) P_ij V_j w_ij r_ij / |r_ij|^2 (r_ij = x_j - x_i, P_ij and w as the solver's
pressure-gradient mode uses them: mode 0 P_ij = p_j - p_hat_i, w = w(r, r_e,i) (eq. 7); mode 1
P_ij = p_i + p_j; mode 2 P_ij = p_i + p_j, w = r_e,i / r and n0_grad for n0; artificial viscosity
left out; dummy and small wall particles of the solid are in no gradient sum), so the solid takes

    F_water = -sum_i sum_{j in solid} F_ij,
    M_water = -sum_i sum_{j in solid} (x_j - ref) x F_ij       (about the point ref).

Bodies: the contact pressure of a body particle i on solid particle j (:mod:`.contact`, normal part
without damping, friction left out) gives the pair force G_ij = p_c(r, d_ij) A_ij e_ij on j
(e_ij = (x_j - x_i) / r, A_ij = gamma d_ij^2), so

    F_logs = sum_i sum_{j in solid, r < d_ij} G_ij,   M_logs = sum (x_j - ref) x G_ij.

Each pair force acts at the solid particle's centre x_j. Outputs (summed with atomic adds, so
``out`` must be zeroed first): out[0] = F_water, out[1] = F_logs, out[2] = M_water, out[3] =
M_logs, each times the weight h = scale[0], and out_weight[0] += h (thread 0): with scale = [1]
one pass gives the forces at one instant; with scale = the step's dt, a pass every step sums
dt F over an interval, whose mean is sum dt F / sum dt. An ``out`` of 2 entries gets the forces
only (the moments are skipped). The grid may have been built on other positions, up to
grid_slack[0] (m) away: the queries are widened by it.
"""

import warp as wp

from .common import DUMMY, FLUID, SMALL_WALL, MPSParams, is_body_kind, weight
from .contact import ContactParams, contact_pressure
from .particles import Particles

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def deck_force(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    contact_params: ContactParams,
    mode: int,
    id_lo: int,
    id_hi: int,
    props: Particles,
    particle_x: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    particle_p_min: wp.array(dtype=float),
    ref: wp.vec3,
    grid_slack: wp.array(dtype=float),
    scale: wp.array(dtype=float),
    out: wp.array(dtype=wp.vec3),
    out_weight: wp.array(dtype=float),
):
    i = wp.tid()
    h = scale[0]
    if i == 0:
        wp.atomic_add(out_weight, 0, h)
    if i >= count[0] or h <= 0.0:
        return
    ki = props.kind[i]
    water = ki == FLUID
    if not water and not is_body_kind(ki):
        return
    xi = particle_x[i]
    di = props.diameter[i]
    rei = params.re_ratio * di
    f_water = wp.vec3(0.0)
    f_logs = wp.vec3(0.0)
    m_water = wp.vec3(0.0)
    m_logs = wp.vec3(0.0)
    found = int(0)  # pairs with the solid: a particle with none adds nothing (no atomic traffic)
    norm = params.n0
    if mode == 2:
        norm = params.n0_grad
    radius = wp.max(params.query_radius, contact_params.query_radius) + grid_slack[0]
    for j in wp.hash_grid_query(grid, xi, radius):
        if j >= count[0]:
            continue
        pid = props.id[j]
        if pid < id_lo or pid >= id_hi:
            continue
        kj = props.kind[j]
        xj = particle_x[j]
        rij = xj - xi
        r = wp.length(rij)
        if not (r > 0.0):  # coincident, or non-finite (a particle the guard will remove)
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
                f = (params.dim / norm * pij * props.volume[j] * w / (r * r)) * rij
                f_water += f
                m_water += wp.cross(xj - ref, f)
                found += 1
        else:
            dij = 0.5 * (di + props.diameter[j])
            if r < dij:
                area = contact_params.area_factor * dij * dij
                f = (contact_pressure(contact_params, r, dij) * area / r) * rij
                f_logs += f
                m_logs += wp.cross(xj - ref, f)
                found += 1
    if found == 0:
        return
    moments = out.shape[0] >= 4
    if water:
        wp.atomic_add(out, 0, h * f_water)
        if moments:
            wp.atomic_add(out, 2, h * m_water)
    else:
        wp.atomic_add(out, 1, h * f_logs)
        if moments:
            wp.atomic_add(out, 3, h * m_logs)

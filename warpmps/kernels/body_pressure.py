"""Pressure of rigid-body particles from the surrounding water.

A body's particles form a rigid lattice, so the equation of state cannot give them the water's
load: an inner particle, surrounded by its own body, always has n = n0 and p = 0, and water
particles facing it would see a false free surface. Instead, a body particle i takes the mean
pressure of the water around it, weighted by the MPS weight w of eq. 7 (the usual MPS treatment
of wall pressure as the neighbouring fluid's):

    p_i = sum_j w(r_ij, r_ei) p_j / sum_j w(r_ij, r_ei)

over the water particles j within r_ei; p_i = 0 with no water in range (a body in air). This p_i
enters eq. 2 for the body particle and its water neighbours. (The hydrostatic extrapolation
p_j + rho0 g . (x_i - x_j) of Adami, Hu & Adams 2012 was tried: with eq. 2's symmetric form it
leaves a floating log 0.08 deeper in submerged fraction than Archimedes, against 0.04 for the plain
mean; docs/validation.md.)
Only body particles are written; they read only water particles, which this kernel leaves alone,
so the pressure array is both read and written.
"""

import warp as wp

from .common import FLUID, RIGID, MPSParams, weight


@wp.kernel
def body_pressure(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    particle_kind: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
):
    i = wp.tid()
    if i >= count[0] or particle_kind[i] != RIGID:
        return
    xi = particle_x[i]
    rei = params.re_ratio * particle_diameter[i]
    s = float(0.0)
    sw = float(0.0)
    for j in wp.hash_grid_query(grid, xi, rei):
        rij = particle_x[j] - xi  # distance first (see number_density); w = 0 beyond r_ei
        r2 = wp.dot(rij, rij)
        if not (r2 < rei * rei) or j >= count[0] or particle_kind[j] != FLUID:
            continue
        r = wp.sqrt(r2)
        w = weight(r, rei)
        if w > 0.0:
            s += w * particle_p[j]
            sw += w
    p = float(0.0)
    if sw > 0.0:
        p = s / sw
    particle_p[i] = p

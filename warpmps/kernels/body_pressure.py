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

from .common import FLUID, RIGID, weight
from .pair_loop import pair_kernel, pair_sum
from .pressure_min import Inputs  # count, params, props, x and p: what this pass reads too


@wp.struct
class Outputs:
    p: wp.array(dtype=float)  # pressure (Pa): the body particles' is written (the same array as Inputs.p)


@pair_sum(filtered=False)  # x, radius: r_ei (m); skip
class Mean:
    s: float  # sum of w p_j
    sw: float  # sum of w


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = Mean()
    s.skip = 0
    s.x = inp.x[i]
    s.radius = inp.params.re_ratio * inp.props.diameter[i]
    s.s = 0.0
    s.sw = 0.0
    return s


@wp.func
def pair(inp: Inputs, s: Mean, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds w p_j and w for a water particle j."""
    if inp.props.kind[j] != FLUID:
        return s
    r = wp.sqrt(r2)
    w = weight(r, s.radius)
    t = s
    if w > 0.0:
        t.s = s.s + w * inp.p[j]
        t.sw = s.sw + w
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Mean, i: int):
    p = float(0.0)
    if s.sw > 0.0:
        p = s.s / s.sw
    out.p[i] = p


body_pressure = pair_kernel("body_pressure", Inputs, Outputs, Mean, begin, pair, finish, use_list=False, only=RIGID, slack=True)

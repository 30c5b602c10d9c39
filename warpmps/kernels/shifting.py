"""Particle shifting (a demonstration term, off by default): interior water particles are moved
down the gradient of the particle concentration, which evens out the particle spacing.

    dx_i = -C d_i^2 <grad c>_i,   <grad c>_i = D0 / n0 sum_j (r_ij / |r_ij|^2) w(|r_ij|, r_ei),

the MPS gradient (eq. 2's form) of a concentration equal to 1 at every particle, summed on the
predicted positions x* over the particles i sees (:func:`.common.sees`; dummies excluded) with
r_ij = x_j - x_i. Only water particles with n*_i >= beta n0 move (near the free surface the
concentration gradient points out of the water, and shifting there would spread it); the shift is
added to their positions at t + dt, velocities are left alone. On a perfect lattice the sum is
zero by symmetry; a particle pushed off its site is pulled back towards it.
"""

import warp as wp

from .common import DUMMY, FLUID, MPSParams, sees, weight
from .pair_loop import pair_inputs, pair_kernel, pair_sum, start


@pair_inputs  # count, props, x: x* (m); grid_slack
class Inputs:
    params: MPSParams
    coefficient: float  # C (dimensionless)
    n: wp.array(dtype=float)  # n* (dimensionless)


@wp.struct
class Outputs:
    x_new: wp.array(dtype=wp.vec3)  # positions at t + dt (m), shifted in place


@pair_sum  # x, radius: r_ei (m); skip, kind, body
class Sum:
    g: wp.vec3  # the gradient sum (1/m)


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = start(Sum(), inp.props, i)
    if s.kind != FLUID or inp.n[i] < inp.params.beta * inp.params.n0:
        s.skip = 1
        return s
    s.x = inp.x[i]
    s.radius = inp.params.re_ratio * inp.props.diameter[i]
    s.g = wp.vec3(0.0)
    return s


@wp.func
def pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds r_ij / r^2 w(r, r_ei) for a non-dummy j that i sees."""
    kj = inp.props.kind[j]
    if kj == DUMMY or not sees(FLUID, kj, s.body, inp.props.body[j]):
        return s
    t = s
    t.g = s.g + (weight(wp.sqrt(r2), s.radius) / r2) * rij
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    d = inp.props.diameter[i]
    out.x_new[i] = out.x_new[i] - (inp.coefficient * d * d * inp.params.dim / inp.params.n0) * s.g


shifting = pair_kernel("shifting", Inputs, Outputs, Sum, begin, pair, finish, slack=True)

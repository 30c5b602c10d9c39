"""Viscous acceleration by the MPS Laplacian for particles of different sizes (eq. 3-4).

    nu <lap u>_i = 2 nu D0 / (V_i Lambda_i) sum_j (u_j - u_i) [V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej)] / 2

with radii r_e = re_lap_ratio * d. Lambda_i is taken from the ideal lattice of particle i's own size,
Lambda_i = lap_norm * d_i^2 (lap_norm = sum over the lattice of (r/d)^2 w), which for equal sizes is
the classic lambda n0 of Koshizuka & Oka. Walls enter with their (zero) velocity: no slip.
Dummy particles do not enter the sum; only fluid and rigid particles get an acceleration. The pairs
(within the largest Laplacian radius, :func:`.common.interacts`) are visited by the shared
neighbour loop (:mod:`.pair_loop`).
"""

import warp as wp

from .common import DUMMY, MPSParams, interacts, is_moving, weight
from .pair_loop import pair_inputs, pair_kernel, pair_sum, start


@pair_inputs(slack=False)  # count, props, x: positions (m)
class Inputs:
    params: MPSParams
    v: wp.array(dtype=wp.vec3)  # velocities (m/s)


@wp.struct
class Outputs:
    a: wp.array(dtype=wp.vec3)  # nu <lap u> (m/s^2)


@pair_sum  # x, radius: the query radius; skip, kind, body
class Sum:
    v: wp.vec3  # u_i (m/s)
    re: float  # r_ei (m)
    volume: float  # V_i (m^3)
    diameter: float  # d_i (m)
    s: wp.vec3  # the sum


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = start(Sum(), inp.props, i)
    if not is_moving(s.kind):
        out.a[i] = wp.vec3(0.0)
        s.skip = 1
        return s
    s.x = inp.x[i]
    s.v = inp.v[i]
    s.diameter = inp.props.diameter[i]
    s.re = inp.params.re_lap_ratio * s.diameter
    s.volume = inp.props.volume[i]
    s.radius = inp.params.lap_query_radius
    s.s = wp.vec3(0.0)
    return s


@wp.func
def pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds (u_j - u_i) [V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej)] / 2 for an interacting, non-dummy j."""
    kj = inp.props.kind[j]
    if kj == DUMMY or not interacts(s.kind, kj, s.body, inp.props.body[j]):
        return s
    r = wp.sqrt(r2)
    rej = inp.params.re_lap_ratio * inp.props.diameter[j]
    wij = 0.5 * (inp.props.volume[j] * weight(r, s.re) + s.volume * weight(r, rej))
    t = s
    if wij > 0.0:
        t.s = s.s + wij * (inp.v[j] - s.v)
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    lam = inp.params.lap_norm * s.diameter * s.diameter
    out.a[i] = (2.0 * inp.params.nu * inp.params.dim / (s.volume * lam)) * s.s


viscosity = pair_kernel("viscosity", Inputs, Outputs, Sum, begin, pair, finish)

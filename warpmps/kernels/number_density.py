"""Particle number density for particles of different sizes (eq. 8).

    n_i = sum_{j != i} [ V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej) ] / (2 V_i)

with w the weight of eq. 7, r_ei = re_ratio * d_i and V the particle volume. For equal sizes this is
the classic n_i = sum_j w(r_ij, r_e). Dummy particles contribute to their neighbours' density but
get none themselves (n = 0). The pairs are those within the model's largest radius re_ratio d_max
that i sees (:func:`.common.sees`), visited by the shared neighbour loop (:mod:`.pair_loop`).
"""

import warp as wp

from .common import DUMMY, MPSParams, sees, weight
from .pair_loop import pair_inputs, pair_kernel, pair_sum, start


@pair_inputs  # count, props, x: positions (m); grid_slack
class Inputs:
    params: MPSParams


@wp.struct
class Outputs:
    n: wp.array(dtype=float)  # number density (dimensionless)


@pair_sum  # x, radius: the query radius; skip, kind, body
class Sum:
    re: float  # r_ei (m)
    volume: float  # V_i (m^3)
    n: float  # the sum


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = start(Sum(), inp.props, i)
    if s.kind == DUMMY:
        out.n[i] = 0.0
        s.skip = 1
        return s
    s.x = inp.x[i]
    s.re = inp.params.re_ratio * inp.props.diameter[i]
    s.volume = inp.props.volume[i]
    s.radius = inp.params.query_radius
    s.n = 0.0
    return s


@wp.func
def pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds V_j w(r_ij, r_ei) + V_i w(r_ij, r_ej) for a pair that i sees."""
    if not sees(s.kind, inp.props.kind[j], s.body, inp.props.body[j]):
        return s
    r = wp.sqrt(r2)
    rej = inp.params.re_ratio * inp.props.diameter[j]
    t = s
    t.n = s.n + (inp.props.volume[j] * weight(r, s.re) + s.volume * weight(r, rej))
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    out.n[i] = s.n / (2.0 * s.volume)


number_density = pair_kernel("number_density", Inputs, Outputs, Sum, begin, pair, finish, slack=True)

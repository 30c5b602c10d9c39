"""Local minimum pressure for the standard MPS gradient (Koshizuka & Oka 1996).

    p_hat_i = min( p_i, min_{j : r_ij < r_ei} p_j )

over the particles that carry pressure and that i sees. Used by the ``standard`` variant of eq. 2.
The pairs are visited by the shared neighbour loop (:mod:`.pair_loop`).
"""

import warp as wp

from .common import DUMMY, MPSParams, sees
from .pair_loop import pair_inputs, pair_kernel, pair_sum, start


@pair_inputs  # count, props, x: positions (m); grid_slack
class Inputs:
    params: MPSParams
    p: wp.array(dtype=float)  # pressure (Pa)


@wp.struct
class Outputs:
    p_hat: wp.array(dtype=float)  # local minimum pressure (Pa)


@pair_sum  # x, radius: the query radius; skip, kind, body
class Min:
    p: float  # the minimum so far (Pa)


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = start(Min(), inp.props, i)
    s.p = inp.p[i]
    if s.kind == DUMMY:  # no sums of its own
        out.p_hat[i] = s.p
        s.skip = 1
        return s
    s.x = inp.x[i]
    s.radius = inp.params.re_ratio * inp.props.diameter[i]
    return s


@wp.func
def pair(inp: Inputs, s: Min, i: int, j: int, rij: wp.vec3, r2: float):
    """min(p_hat, p_j) for a non-dummy j that i sees within r_ei."""
    kj = inp.props.kind[j]
    if kj == DUMMY or not sees(s.kind, kj, s.body, inp.props.body[j]):
        return s
    t = s
    t.p = wp.min(s.p, inp.p[j])
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Min, i: int):
    out.p_hat[i] = s.p


pressure_min = pair_kernel("pressure_min", Inputs, Outputs, Min, begin, pair, finish, slack=True)

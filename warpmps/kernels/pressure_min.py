"""Local minimum pressure for the standard MPS gradient (Koshizuka & Oka 1996).

    p_hat_i = min( p_i, min_{j : r_ij < r_ei} p_j )

over the particles that carry pressure and that i sees. Used by the ``standard`` variant of eq. 2.
The pairs are visited by the shared neighbour loop (:mod:`.pair_loop`).
"""

import warp as wp

from .common import DUMMY, MPSParams, sees
from .pair_loop import pair_kernel
from .particles import Particles


@wp.struct
class Inputs:
    count: wp.array(dtype=wp.int32)  # active particles [1]
    params: MPSParams
    props: Particles
    x: wp.array(dtype=wp.vec3)  # positions (m)
    p: wp.array(dtype=float)  # pressure (Pa)
    grid_slack: wp.array(dtype=float)  # [1] how far the positions x may be from those the hash grid holds (m; pair_loop's slack)


@wp.struct
class Outputs:
    p_hat: wp.array(dtype=float)  # local minimum pressure (Pa)


@wp.struct
class Min:
    x: wp.vec3
    radius: float
    skip: int
    kind: int
    body: int
    p: float  # the minimum so far (Pa)


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = Min()
    s.kind = inp.props.kind[i]
    s.body = inp.props.body[i]
    s.p = inp.p[i]
    s.skip = 0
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

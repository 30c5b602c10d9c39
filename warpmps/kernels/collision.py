"""Particle collision model (Koshizuka & Oka 1996; Koshizuka lab's basic MPS code).

A pair closer than alpha (d_i + d_j)/2 and approaching, u_n = (u_j - u_i) . e_ij < 0 with
e_ij = (x_j - x_i)/|x_j - x_i|, exchanges normal momentum with restitution coefficient e:

    u_i <- u_i + (1 + e) m_j / (m_i + m_j) u_n e_ij

(walls and dummies are immovable: m_j / (m_i + m_j) = 1). Each particle sums the changes from all
its close neighbours using the velocities before the pass (Jacobi), and its predicted position
moves with the change: x*_i <- x*_i + dt (u_i' - u_i). This stops particles from clustering and
dissipates the energy of close approaches, which explicit pressure alone does not.

The partners are found in the hash grid of x(t), the step's first, queried around the predicted
position with the radius widened by D = max_j |x_pred_j - x_j(t)| (``grid_slack``, the term's ``grid_slack_pred``;
:func:`.neighbors.displacement_max`): a partner within the radius at the predicted positions was within
radius + D of x_pred_i at x(t). So the step needs no grid of its own on the predicted positions.
"""

import warp as wp

from .common import MPSParams, interacts, is_moving
from .pair_loop import pair_inputs, pair_kernel, pair_sum, start


@pair_inputs  # count, props, x: predicted positions (m); grid_slack
class Inputs:
    params: MPSParams
    alpha: float  # collision distance over (d_i + d_j) / 2
    restitution: float  # e
    dt: wp.array(dtype=float)  # the step (s) [2]
    v: wp.array(dtype=wp.vec3)  # predicted velocities (m/s)


@wp.struct
class Outputs:
    x: wp.array(dtype=wp.vec3)  # positions after the collisions (m)
    v: wp.array(dtype=wp.vec3)  # velocities after the collisions (m/s)


@pair_sum  # x, radius: the query radius; skip, kind, body
class Sum:
    v: wp.vec3
    diameter: float
    mass: float  # m_i = rho_i V_i (kg)
    dv: wp.vec3  # the velocity change


@wp.func
def passthrough(inp: Inputs, out: Outputs, i: int):
    """Inactive slots, particles that do not move, and a zero step keep x and v."""
    out.x[i] = inp.x[i]
    out.v[i] = inp.v[i]


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = start(Sum(), inp.props, i)
    if inp.dt[0] <= 0.0 or not is_moving(s.kind):
        passthrough(inp, out, i)
        s.skip = 1
        return s
    s.x = inp.x[i]
    s.v = inp.v[i]
    s.diameter = inp.props.diameter[i]
    s.mass = inp.props.density[i] * inp.props.volume[i]
    s.dv = wp.vec3(0.0)
    # the largest collision distance of i: alpha (d_i + d_max) / 2, with d_max = query_radius / re_ratio
    # (widened by 1e-4 so that float32 rounding of that quotient never cuts a partner of size d_max);
    # querying with it visits only the cells that can hold a colliding partner
    s.radius = 1.0001 * inp.alpha * 0.5 * (s.diameter + inp.params.query_radius / inp.params.re_ratio)
    return s


@wp.func
def pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds (1 + e) m_j / (m_i + m_j) u_n e_ij for an approaching interacting pair closer than alpha d_ij."""
    kj = inp.props.kind[j]
    if not interacts(s.kind, kj, s.body, inp.props.body[j]):
        return s
    r = wp.sqrt(r2)
    lim = inp.alpha * 0.5 * (s.diameter + inp.props.diameter[j])
    t = s
    if r < lim and r > 0.0:
        e = rij / r
        un = wp.dot(inp.v[j] - s.v, e)
        if un < 0.0:
            frac = float(1.0)
            if is_moving(kj):
                mj = inp.props.density[j] * inp.props.volume[j]
                frac = mj / (s.mass + mj)
            t.dv = s.dv + ((1.0 + inp.restitution) * frac * un) * e
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    out.v[i] = s.v + s.dv
    out.x[i] = s.x + inp.dt[0] * s.dv


collision = pair_kernel("collision", Inputs, Outputs, Sum, begin, pair, finish, inactive=passthrough, use_list=False, slack=True)

"""Pressure-gradient acceleration for particles of different sizes (eq. 2).

    a_i = -(1/rho_i) <grad p>_i,
    <grad p>_i = D0 / (V_i n0) sum_j (P_ij / |r_ij|^2) r_ij V_j w(|r_ij|, r_ei),   r_ij = x_j - x_i

with P_ij = p_j - p_hat_i (``standard``; p_hat the local minimum, Koshizuka & Oka) or
P_ij = p_i + p_j (``symmetric``, explicit MPS of Oochi et al. 2010).

``conservative`` (mode 2) is the symmetric form with the weight w replaced by the gradient weight
w_g(r, r_e) = r_e / r = -r dw/dr for r < r_e, and n0 by its ideal-lattice sum n0_grad: the pair
forces are then the derivative of the equation of state's energy sum_i V_i p_i^2 / (2 rho0 c^2),
so explicit pressure conserves energy instead of slowly pumping it into still water, which the
w / r^2 form of eq. 2 does (docs/validation.md). rho_i is the particle's own
density (water or log), so buoyancy on a log comes from this term. Only fluid and rigid particles
are accelerated; dummy particles do not enter the sum. With ``alpha_rho_c_d`` > 0 the artificial
viscous pressure q_ij of :mod:`.artificial_viscosity` is added to P_ij. The pairs are visited by
the shared neighbour loop (:mod:`.pair_loop`). p_hat is read in the ``standard`` mode only.
"""

import warp as wp

from .artificial_viscosity import viscous_pressure
from .common import DUMMY, MPSParams, interacts, is_moving, weight
from .pair_loop import pair_inputs, pair_kernel, pair_sum, start


@pair_inputs  # count, props, x: positions (m); grid_slack
class Inputs:
    params: MPSParams
    mode: int  # 0 standard, 1 symmetric, 2 conservative
    alpha_rho_c_d: float  # artificial viscosity alpha rho0 c d0 (Pa s, :mod:`.artificial_viscosity`); 0: off
    d0: float  # reference diameter (m)
    v: wp.array(dtype=wp.vec3)  # velocities (m/s)
    p: wp.array(dtype=float)  # pressure (Pa)
    p_hat: wp.array(dtype=float)  # local minimum pressure (Pa), read in mode 0 only


@wp.struct
class Outputs:
    a: wp.array(dtype=wp.vec3)  # -grad p / rho (m/s^2)


@pair_sum  # x, radius: r_ei (m); skip, kind, body
class Sum:
    v: wp.vec3  # u_i (m/s)
    p: float  # p_i (Pa)
    p_ref: float  # p_hat_i (Pa, mode 0)
    g: wp.vec3  # the sum


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = start(Sum(), inp.props, i)
    if not is_moving(s.kind):
        out.a[i] = wp.vec3(0.0)
        s.skip = 1
        return s
    s.x = inp.x[i]
    s.radius = inp.params.re_ratio * inp.props.diameter[i]
    s.p = inp.p[i]
    s.p_ref = 0.0
    if inp.mode == 0:
        s.p_ref = inp.p_hat[i]
    s.v = inp.v[i]
    s.g = wp.vec3(0.0)
    return s


@wp.func
def pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds (P_ij / r^2) V_j w r_ij, the pair's term of eq. 2's sum, for an interacting non-dummy j."""
    kj = inp.props.kind[j]
    if kj == DUMMY or not interacts(s.kind, kj, s.body, inp.props.body[j]):
        return s
    r = wp.sqrt(r2)
    w = weight(r, s.radius)
    if w <= 0.0:
        return s
    pij = inp.p[j] - s.p_ref
    if inp.mode != 0:
        pij = s.p + inp.p[j]
    if inp.mode == 2:
        w = s.radius / r
    if inp.alpha_rho_c_d > 0.0:
        pij += viscous_pressure(inp.alpha_rho_c_d, inp.d0, rij, inp.v[j] - s.v)
    t = s
    t.g = s.g + (pij / r2 * inp.props.volume[j] * w) * rij
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    norm = inp.params.n0
    if inp.mode == 2:
        norm = inp.params.n0_grad
    g = s.g * (inp.params.dim / (inp.props.volume[i] * norm))
    out.a[i] = -g / inp.props.density[i]


pressure_gradient = pair_kernel("pressure_gradient", Inputs, Outputs, Sum, begin, pair, finish, slack=True)

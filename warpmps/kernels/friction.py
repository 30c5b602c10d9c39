"""Friction between particles of different logs and between logs and walls (eq. 9).

For a contact pair of :mod:`.contact` (distance r < d_ij), eq. 9's normal force is the pair's
contact normal force, N = |p_c| gamma pi d_ij^2 plus its normal damping (the text's pressure factor
is garbled; this reading uses the pressure that pushes the two solids apart, BRIEF section 4), and
the friction force on i opposes the slip,

    F_i = min(mu N, m_ij |xi| / dt) xi / |xi|,   xi = (u_j - u_i) - ((u_j - u_i) . e_ij) e_ij,

with m_ij the pair's reduced contact mass along the slip direction (:mod:`.contact`: each of a
body's N_b contacts moves its share of the body's effective mass at that point, rotation
included). The cap m_ij |xi| / dt is the impulse that stops the pair's slip in one step, so no pair's
friction alone ever reverses its slip, and the N_b contacts of a translating body together at
most stop it. (A body that also turns on several contacts can see a small slip reversed by the
impulses of its other contacts, which this one-pass, Jacobi-style cap does not see.) With
the default mu = 0.25 and gamma = 0.2, mu gamma pi = 0.157 as in the paper. Antisymmetric in
(i, j). Output: the acceleration sum_j F_ij / m_i.
"""

import warp as wp

from .contact import Inputs, Outputs, Sum, begin_body, contact_pair, normal_force, pair_contact_mass
from .pair_loop import pair_kernel


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = begin_body(inp, i)
    if s.skip == 0 and inp.dt[0] <= 0.0:
        s.skip = 1
    if s.skip != 0:
        out.a[i] = wp.vec3(0.0)
    return s


@wp.func
def pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds the friction force of a contact pair that slips."""
    hit, r, dij, e = contact_pair(inp, s, j, rij)
    if hit == 0:
        return s
    kj = inp.props.kind[j]
    bj = inp.props.body[j]
    u = inp.v[j] - s.v
    xi_t = u - wp.dot(u, e) * e
    slip = wp.length(xi_t)
    if slip <= 0.0:
        return s
    normal = normal_force(inp.params, r, dij, pair_contact_mass(inp.bodies, i, s.body, j, kj, bj, e), wp.dot(u, e))
    mij = pair_contact_mass(inp.bodies, i, s.body, j, kj, bj, xi_t / slip)
    ft = wp.min(inp.params.mu * normal, mij * slip / inp.dt[0])
    t = s
    t.f = s.f + (ft / slip) * xi_t
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    out.a[i] = s.f / s.mass


friction = pair_kernel("friction", Inputs, Outputs, Sum, begin, pair, finish, use_list=False, slack=True)

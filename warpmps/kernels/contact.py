"""Normal contact between solids: rigid-body particles against particles of other bodies and walls.

A pair (i, j), i a particle of body b_i (``rigid`` or ``small_rigid``) and j a particle of another
body or a boundary particle (``wall``, ``dummy``, ``small_wall``), is in contact when its distance
r is below the contact distance d_ij = (d_i + d_j) / 2. Its contact pressure is the linear
equation of state applied to the MPS weight (eq. 7) with r_e = d_ij,

    p_c = k rho0 c^2 w(r, d_ij) = k rho0 c^2 (d_ij / r - 1),

(k = ``contact_stiffness``; for small overlaps p_c = k rho0 c^2 (d_ij - r) / d_ij, and it grows
without bound as r -> 0, so no pair can pass through), acting on the contact area
A = gamma pi d_ij^2 of eq. 9. The force on i is

    F_i = -max(0, p_c A - c_n u_n) e_ij,   e_ij = (x_j - x_i) / r,  u_n = (u_j - u_i) . e_ij,

with the normal damping c_n = 2 zeta sqrt(k_n m_ij) (k_n = k rho0 c^2 A / d_ij the stiffness at
first contact) and the total normal force never pulling. A contact moves a whole body, so the mass
of particle i in a contact along the unit direction t is its body's effective mass at that point,
shared among the body's N_b contact pairs of this step (counted by ``contact_count``):

    m_i(t) = 1 / (N_b (1 / M_b + (r_i x t) . I_b^+ (r_i x t))),

with M_b the body's mass, r_i = R_b s_i the particle's offset from the centre of mass and I_b^+
the world-frame pseudo-inverse inertia; m_ij = m_i m_j / (m_i + m_j), and m_ij = m_i against a
boundary. Then the N_b contacts of a body resting on a wall damp its bounce at about the fraction
zeta of critical damping, whatever its size. The force is antisymmetric in (i, j), so contact conserves momentum. This is
where the solid repulsion of the passively moving solid comes from in this explicit code: in air a
log particle's number density is below beta n0, so its MPS pressure is zero (BRIEF section 6).
The output is an acceleration a_i = sum_j F_ij / m_i, projected onto the bodies by
:mod:`.rigid`.
"""

import warp as wp

from .common import FLUID, REMOVED, RIGID, SMALL_RIGID, weight
from .pair_loop import pair_inputs, pair_kernel, pair_sum, start


@wp.struct
class ContactParams:
    """Constants of solid contact and friction (SI units)."""

    pressure_scale: float  # k rho0 c^2 (Pa)
    area_factor: float  # gamma pi: contact area A = gamma pi d_ij^2 (dimensionless)
    damping_ratio: float  # zeta, fraction of critical normal damping
    mu: float  # Coulomb friction coefficient of eq. 9
    query_radius: float  # largest contact distance in the model (m)


@wp.func
def is_body(kind: int):
    return kind == RIGID or kind == SMALL_RIGID


@wp.func
def in_contact(kind_i: int, kind_j: int, body_i: int, body_j: int):
    """i is a body particle and j a boundary particle or a particle of another body."""
    if not is_body(kind_i) or kind_j == FLUID or kind_j == REMOVED:
        return False
    if is_body(kind_j) and body_j == body_i:
        return False
    return True


@wp.struct
class BodyArrays:
    """What a contact needs to know of the bodies (see :class:`warpmps.model.Model`, State)."""

    particle_rest: wp.array(dtype=wp.vec3)  # body-frame offsets from the centre of mass (m)
    body_q: wp.array(dtype=wp.transform)  # poses at t
    body_mass: wp.array(dtype=float)  # kg
    body_inv_inertia: wp.array(dtype=wp.mat33)  # body-frame pseudo-inverse inertia (1/(kg m^2))
    body_contacts: wp.array(dtype=wp.int32)  # N_b, contact pairs this step


@wp.func
def contact_mass(bodies: BodyArrays, i: int, body: int, t: wp.vec3):
    """m_i(t) = 1 / (N_b (1/M_b + (r_i x t) . I^+ (r_i x t))) (kg): the share of its body's
    effective mass, along the unit direction t, that one contact of particle i moves."""
    q = wp.transform_get_rotation(bodies.body_q[body])
    r = wp.quat_rotate(q, bodies.particle_rest[i])
    c = wp.cross(r, t)
    rot = wp.quat_to_matrix(q)
    inv_w = rot * bodies.body_inv_inertia[body] * wp.transpose(rot)
    inv_m = 1.0 / bodies.body_mass[body] + wp.dot(c, inv_w * c)
    return 1.0 / (inv_m * float(wp.max(bodies.body_contacts[body], 1)))


@wp.func
def pair_contact_mass(bodies: BodyArrays, i: int, body_i: int, j: int, kind_j: int, body_j: int, t: wp.vec3):
    """m_ij along t: m_i m_j / (m_i + m_j) between bodies, m_i against a boundary particle."""
    mi = contact_mass(bodies, i, body_i, t)
    if is_body(kind_j):
        mj = contact_mass(bodies, j, body_j, t)
        return mi * mj / (mi + mj)
    return mi


@pair_inputs  # count, props, x: positions (m); grid_slack
class Inputs:
    """What the contact, contact-count and friction passes read."""

    params: ContactParams
    dt: wp.array(dtype=float)  # the step (s) [2] (friction)
    bodies: BodyArrays
    v: wp.array(dtype=wp.vec3)  # velocities (m/s)


@pair_sum  # x, radius: the largest contact distance (m); skip, kind, body
class Sum:
    v: wp.vec3
    diameter: float
    mass: float  # m_i = rho_i V_i (kg)
    count: int  # contact pairs (contact_count)
    f: wp.vec3  # the force sum (N)


@wp.func
def contact_pair(inp: Inputs, s: Sum, j: int, rij: wp.vec3):
    """The pair geometry that contact_count, contact and friction share: whether j is in contact
    with i (solids of different bodies, or a body and a wall, closer than d_ij = (d_i + d_j) / 2),
    with r = |x_j - x_i| (m), d_ij (m) and e_ij = (x_j - x_i) / r. Returns (1 or 0, r, d_ij, e_ij)."""
    if not in_contact(s.kind, inp.props.kind[j], s.body, inp.props.body[j]):
        return 0, 0.0, 0.0, wp.vec3(0.0)
    r = wp.length(rij)
    dij = 0.5 * (s.diameter + inp.props.diameter[j])
    if r < dij and r > 0.0:
        return 1, r, dij, rij / r
    return 0, r, dij, wp.vec3(0.0)


@wp.func
def begin_body(inp: Inputs, i: int):
    """Sum of a body particle i (skip = 1 for any other particle)."""
    s = start(Sum(), inp.props, i)
    if not is_body(s.kind):
        s.skip = 1
        return s
    s.x = inp.x[i]
    s.v = inp.v[i]
    s.diameter = inp.props.diameter[i]
    s.mass = inp.props.density[i] * inp.props.volume[i]
    s.radius = inp.params.query_radius
    s.count = 0
    s.f = wp.vec3(0.0)
    return s


@wp.struct
class CountOutputs:
    body_contacts: wp.array(dtype=wp.int32)  # N_b, contact pairs per body (must be zeroed first)


@wp.func
def count_begin(inp: Inputs, out: CountOutputs, i: int):
    return begin_body(inp, i)


@wp.func
def count_pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    hit, r, dij, e = contact_pair(inp, s, j, rij)
    t = s
    t.count = s.count + hit
    return t


@wp.func
def count_finish(inp: Inputs, out: CountOutputs, s: Sum, i: int):
    if s.count > 0:
        wp.atomic_add(out.body_contacts, s.body, s.count)


contact_count = pair_kernel("contact_count", Inputs, CountOutputs, Sum, count_begin, count_pair, count_finish, use_list=False, slack=True)
"""N_b += the number of contact pairs (r < d_ij) of each body particle (atomic add)."""


@wp.func
def contact_pressure(params: ContactParams, r: float, d_ij: float):
    """p_c = k rho0 c^2 (d_ij / r - 1) for 0 < r < d_ij (Pa)."""
    return params.pressure_scale * weight(r, d_ij)


@wp.func
def normal_force(params: ContactParams, r: float, d_ij: float, m_ij: float, u_n: float):
    """|F_n| = max(0, p_c A - c_n u_n) (N): contact pressure on the area A = gamma pi d_ij^2 plus
    normal damping c_n = 2 zeta sqrt(k_n m_ij), k_n = p_scale A / d_ij; never pulling."""
    area = params.area_factor * d_ij * d_ij
    kn = params.pressure_scale * area / d_ij
    cn = 2.0 * params.damping_ratio * wp.sqrt(kn * m_ij)
    return wp.max(contact_pressure(params, r, d_ij) * area - cn * u_n, 0.0)


@wp.struct
class Outputs:
    a: wp.array(dtype=wp.vec3)  # sum_j F_ij / m_i (m/s^2)


@wp.func
def contact_begin(inp: Inputs, out: Outputs, i: int):
    s = begin_body(inp, i)
    if s.skip != 0:
        out.a[i] = wp.vec3(0.0)
    return s


@wp.func
def contact_pair_force(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds the normal force F_ij of a contact pair."""
    hit, r, dij, e = contact_pair(inp, s, j, rij)
    if hit == 0:
        return s
    mij = pair_contact_mass(inp.bodies, i, s.body, j, inp.props.kind[j], inp.props.body[j], e)
    t = s
    t.f = s.f - normal_force(inp.params, r, dij, mij, wp.dot(inp.v[j] - s.v, e)) * e
    return t


@wp.func
def contact_finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    out.a[i] = s.f / s.mass


contact = pair_kernel("contact", Inputs, Outputs, Sum, contact_begin, contact_pair_force, contact_finish, use_list=False, slack=True)

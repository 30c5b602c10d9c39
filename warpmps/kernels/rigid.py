"""Passively moving solid for many rigid bodies (Koshizuka, Nobe & Oka 1998; eq. 10-21).

Every body particle is first advanced like a water particle with its own density (predictor,
pressure, corrector), then gets the contact and friction accelerations, which gives its velocity
u_i = u_new_i + dt (a_contact_i + a_friction_i). Then, per body k, with m_i = rho_i V_i,
r_i = R_k(t) s_i its offset from the body's centre of mass (s_i the rest offset in the body frame)
and du_i = u_i - (U_k + omega_k x r_i) its change from the body's rigid motion at t:

    ``rigid_sum`` (reductions over the body's particles, atomic adds):
        M_k = sum m_i,   dP_k = sum m_i du_i,   dL_k = sum m_i r_i x du_i             (eq. 10-13)
        each into R partial sums per body (slot i adds into copy i mod R), so that the adds of a big
        body's particles do not queue on one address (R = 1 on the CPU: Model.body_sum_replicas)
    ``rigid_update`` (one thread per body; adds up the R copies first):
        U_k' = U_k + dP_k / M_k,   x_k(t+dt) = x_k(t) + dt (U_k + U_k') / 2       (eq. 10-11)
        L_k <- L_k + dL_k,   omega = I_k^-1 L_k,   I_k^-1 = R_k I_body^-1 R_k^T      (eq. 12-15)
        theta = dt |omega|,  q = (omega/|omega| sin(theta/2), cos(theta/2)),  q_k <- q q_k (eq. 16-18)
        omega_k(t+dt) = R_k(t+dt) I_body^-1 R_k(t+dt)^T L_k
    ``rigid_scatter`` (one thread per particle):
        x_i = x_k + R_k s_i,   u_i = U_k + omega_k x R_k s_i                      (eq. 19-21)

L_k + dL_k is eq. 13's sum m_i r_i x u_i, and U_k + dP_k / M_k eq. 10-11's mean velocity; summing
the changes instead of the velocities keeps float32 round-off relative to the change (summing
m_i u_i makes the same rounding error every step, and a free body would drift). The
centroid moves with the mean of the old and new velocities (trapezoidal rule: exact for a constant
force, so a thrown log follows its parabola; the moved particles' own centroid would be
x_k + dt U_k', first order). Positions come from the
rest shape and a unit quaternion, so round-off never deforms a body. The particle velocities are
the rigid velocities at t+dt (eq. 21 uses the chord (x(t+dt) - x(t))/dt instead), so that the
next step's L_k equals this one's when no force acts: free bodies keep their angular momentum.
I_body^-1 is the pseudo-inverse (computed once by the builder), so a body whose particles lie on a
line (singular inertia tensor) turns only about the axes it has inertia for, without NaN.
"""

import warp as wp

from .common import NO_TRIP
from .particles import Particles

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.func
def body_of(count: wp.array(dtype=wp.int32), props: Particles, i: int):
    """The body of slot i, -1 for a slot past count[0] or a particle of no body."""
    if i >= count[0]:
        return -1
    return props.body[i]


@wp.func
def rest_offset(props: Particles, body_q: wp.array(dtype=wp.transform), b: int, i: int):
    """r_i = R_k s_i, the offset of particle i from the centre of mass of its body b (m)."""
    return wp.quat_rotate(wp.transform_get_rotation(body_q[b]), props.rest[i])


@wp.func
def rigid_velocity(body_v: wp.array(dtype=wp.vec3), body_w: wp.array(dtype=wp.vec3), b: int, r: wp.vec3):
    """U_k + omega_k x r, the velocity of body b's point at offset r (m/s)."""
    return body_v[b] + wp.cross(body_w[b], r)


@wp.kernel
def rigid_sum(
    count: wp.array(dtype=wp.int32),
    dt: wp.array(dtype=float),
    props: Particles,
    body_q: wp.array(dtype=wp.transform),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_a_contact: wp.array(dtype=wp.vec3),
    particle_a_friction: wp.array(dtype=wp.vec3),
    replicas: int,
    body_mass: wp.array(dtype=float),
    body_momentum: wp.array(dtype=wp.vec3),
    body_angular_momentum: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    b = body_of(count, props, i)
    if b < 0:
        return
    m = props.density[i] * props.volume[i]
    r = rest_offset(props, body_q, b, i)
    du = particle_v[i] + dt[0] * (particle_a_contact[i] + particle_a_friction[i]) - rigid_velocity(body_v, body_w, b, r)
    k = b * replicas + i % replicas
    wp.atomic_add(body_mass, k, m)
    wp.atomic_add(body_momentum, k, m * du)
    wp.atomic_add(body_angular_momentum, k, m * wp.cross(r, du))


@wp.func
def world_inverse_inertia(q: wp.quat, inv_inertia_body: wp.mat33):
    r = wp.quat_to_matrix(q)
    return r * inv_inertia_body * wp.transpose(r)


@wp.struct
class BodyState:
    """Pose and motion of every body (arrays [max(K, 1)]): centre of mass and orientation q (m,
    unit quaternion), velocity v (m/s), angular velocity w (rad/s), angular momentum L (kg m^2/s)."""

    q: wp.array(dtype=wp.transform)
    v: wp.array(dtype=wp.vec3)
    w: wp.array(dtype=wp.vec3)
    L: wp.array(dtype=wp.vec3)


@wp.func
def copy_body(src: BodyState, dst: BodyState, k: int):
    dst.q[k] = src.q[k]
    dst.v[k] = src.v[k]
    dst.w[k] = src.w[k]
    dst.L[k] = src.L[k]


@wp.kernel
def rigid_update(
    dt: wp.array(dtype=float),
    body_inv_inertia: wp.array(dtype=wp.mat33),
    body: BodyState,
    replicas: int,
    body_mass: wp.array(dtype=float),
    body_momentum: wp.array(dtype=wp.vec3),
    body_angular_momentum: wp.array(dtype=wp.vec3),
    body_new: BodyState,
):
    k = wp.tid()
    tf = body.q[k]
    mass = float(0.0)
    dp = wp.vec3(0.0)
    dl = wp.vec3(0.0)
    for c in range(replicas):  # the body's R partial sums, in a fixed order
        mass += body_mass[k * replicas + c]
        dp += body_momentum[k * replicas + c]
        dl += body_angular_momentum[k * replicas + c]
    h = dt[0]
    if mass <= 0.0 or h <= 0.0:  # a body with no active particle (not yet released) stays as it is
        copy_body(body, body_new, k)
        return
    u = body.v[k] + dp / mass
    x = wp.transform_get_translation(tf) + (0.5 * h) * (body.v[k] + u)
    q = wp.transform_get_rotation(tf)
    ang = body.L[k] + dl
    inv_i = body_inv_inertia[k]
    omega = world_inverse_inertia(q, inv_i) * ang
    w_len = wp.length(omega)
    if w_len > 0.0:
        q = wp.normalize(wp.quat_from_axis_angle(omega / w_len, h * w_len) * q)
    body_new.q[k] = wp.transform(x, q)
    body_new.v[k] = u
    body_new.w[k] = world_inverse_inertia(q, inv_i) * ang
    body_new.L[k] = ang


@wp.kernel
def rigid_scatter(
    count: wp.array(dtype=wp.int32),
    props: Particles,
    body_q: wp.array(dtype=wp.transform),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    b = body_of(count, props, i)
    if b < 0:
        return
    r = rest_offset(props, body_q, b, i)
    particle_x[i] = wp.transform_get_translation(body_q[b]) + r
    particle_v[i] = rigid_velocity(body_v, body_w, b, r)


@wp.kernel
def body_commit(guard_key: wp.array(dtype=wp.int32), body_new: BodyState, body: BodyState):
    """Body poses and velocities at t+dt replace those at t, unless the guard tripped."""
    k = wp.tid()
    if guard_key[0] != NO_TRIP:
        return
    copy_body(body_new, body, k)

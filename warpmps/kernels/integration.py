"""Explicit predictor-corrector time integration (explicit MPS, Oochi et al. 2010).

Predictor (viscosity and gravity, eq. 1 without pressure):
    u*_i = u_i + dt (nu <lap u>_i + g(t)),     x*_i = x_i + dt u*_i
Corrector (pressure, eq. 2, evaluated at x*):
    u_i(t+dt) = u*_i + dt a^p_i,            x_i(t+dt) = x*_i + dt^2 a^p_i
Only fluid and rigid particles move; walls and dummies keep their position and velocity.
``commit`` copies the new state over the old one only while the guard has not tripped, so a
tripped run keeps its last good state.
"""

import warp as wp

from .common import CAUSE_SHIFT, NO_TRIP, MPSParams, gravity_at, is_moving

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def predictor(
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    dt: wp.array(dtype=float),
    time: wp.array(dtype=wp.float64),
    particle_kind: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_a_visc: wp.array(dtype=wp.vec3),
    particle_x_star: wp.array(dtype=wp.vec3),
    particle_v_star: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    x = particle_x[i]
    v = particle_v[i]
    if i < count[0] and is_moving(particle_kind[i]):
        h = dt[0]
        v = v + h * (particle_a_visc[i] + gravity_at(params, float(time[0])))
        x = x + h * v
    particle_x_star[i] = x
    particle_v_star[i] = v


@wp.kernel
def corrector(
    count: wp.array(dtype=wp.int32),
    dt: wp.array(dtype=float),
    particle_kind: wp.array(dtype=wp.int32),
    particle_x_star: wp.array(dtype=wp.vec3),
    particle_v_star: wp.array(dtype=wp.vec3),
    particle_a_pressure: wp.array(dtype=wp.vec3),
    particle_x_new: wp.array(dtype=wp.vec3),
    particle_v_new: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    x = particle_x_star[i]
    v = particle_v_star[i]
    if i < count[0] and is_moving(particle_kind[i]):
        h = dt[0]
        du = h * particle_a_pressure[i]
        v = v + du
        x = x + h * du
    particle_x_new[i] = x
    particle_v_new[i] = v


@wp.kernel
def commit(
    count: wp.array(dtype=wp.int32),
    guard_key: wp.array(dtype=wp.int32),
    particle_x_new: wp.array(dtype=wp.vec3),
    particle_v_new: wp.array(dtype=wp.vec3),
    particle_n_new: wp.array(dtype=float),
    particle_p_new: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_n: wp.array(dtype=float),
    particle_p: wp.array(dtype=float),
):
    """State(t+dt) <- new values, unless the guard tripped (then the last good state stays)."""
    i = wp.tid()
    if i >= count[0] or guard_key[0] != NO_TRIP:
        return
    particle_x[i] = particle_x_new[i]
    particle_v[i] = particle_v_new[i]
    particle_n[i] = particle_n_new[i]
    particle_p[i] = particle_p_new[i]


@wp.kernel
def advance_clock(
    guard_key: wp.array(dtype=wp.int32),
    dt: wp.array(dtype=float),
    time_end: wp.array(dtype=wp.float64),
    particle_x_new: wp.array(dtype=wp.vec3),
    particle_v_new: wp.array(dtype=wp.vec3),
    time: wp.array(dtype=wp.float64),
    step: wp.array(dtype=wp.int32),
    trip_xv: wp.array(dtype=wp.vec3),
    trip_dt: wp.array(dtype=float),
):
    """time += dt, step += 1 (single thread; skipped after a guard trip or for a zero step).
    A step clipped at the output time (dt[0] < dt[1]) sets the time to it exactly. In the step
    whose guard tripped (dt > 0 still), the tripping particle's new x, v and the dt are recorded
    in trip_xv[0], trip_xv[1] and trip_dt[0] for the error report."""
    key = guard_key[0]
    if key != NO_TRIP:
        if dt[0] > 0.0:
            slot = key % CAUSE_SHIFT
            trip_xv[0] = particle_x_new[slot]
            trip_xv[1] = particle_v_new[slot]
            trip_dt[0] = dt[0]
        return
    if dt[0] <= 0.0:
        return
    if dt[0] < dt[1]:
        time[0] = time_end[0]
    else:
        time[0] = time[0] + wp.float64(dt[0])
    step[0] = step[0] + 1

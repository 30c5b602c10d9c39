"""Adaptive time step, computed on the device (no host synchronisation).

    dt = min( C_u d0 / u_max,  C_c d0 / c,  C_nu d0^2 / nu,  dt_max,  t_end - t )

u_max is the largest particle speed of the last committed state (gathered by the guard pass with
``atomic_max``); the last term lands a step exactly on the next output time. In fixed mode
dt = min(dt_fixed, t_end - t). dt[0] is the step taken, dt[1] the step before the clip at t_end
(dt[0] < dt[1] means the step lands exactly on t_end). The speed maximum is cleared for the next
step. Once the guard has tripped, dt = 0: the remaining steps of a batch (or captured graph) do
nothing.
"""

import warp as wp

from .common import NO_TRIP

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.struct
class TimestepParams:
    fixed: int  # 1: fixed dt
    dt_fixed: float  # s
    dt_max: float  # s
    d0: float  # m
    courant: float  # C_u, flow-speed CFL number
    courant_sound: float  # C_c, sound-speed number
    courant_viscous: float  # C_nu
    sound_speed: float  # m/s
    nu: float  # m^2/s


@wp.kernel
def compute_dt(
    params: TimestepParams,
    time: wp.array(dtype=wp.float64),
    time_end: wp.array(dtype=wp.float64),
    guard_key: wp.array(dtype=wp.int32),
    speed_max: wp.array(dtype=float),
    dt: wp.array(dtype=float),
):
    if guard_key[0] != NO_TRIP:
        dt[0] = 0.0
        dt[1] = 0.0
        return
    h = params.dt_fixed
    if params.fixed == 0:
        h = params.dt_max
        h = wp.min(h, params.courant_sound * params.d0 / params.sound_speed)
        u = speed_max[0]
        if u > 0.0:
            h = wp.min(h, params.courant * params.d0 / u)
        if params.nu > 0.0:
            h = wp.min(h, params.courant_viscous * params.d0 * params.d0 / params.nu)
    dt[1] = h
    remaining = time_end[0] - time[0]
    if wp.float64(h) > remaining:
        h = float(wp.max(remaining, wp.float64(0.0)))
    dt[0] = h
    speed_max[0] = 0.0

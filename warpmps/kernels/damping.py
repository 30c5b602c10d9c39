"""Velocity damping for the relaxation of an initial state (settling of still water).

While t < t_damp, each step scales the velocity of moving particles by 1 / (1 + dt / tau),
a linear drag a = -u / tau that removes the energy released when a lattice rearranges under its
own weight. Scenes that measure a static state use it for a stated settling period, then run free.
"""

import warp as wp

from .common import is_moving

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def damping(
    count: wp.array(dtype=wp.int32),
    t_damp: float,
    tau: float,
    time: wp.array(dtype=wp.float64),
    dt: wp.array(dtype=float),
    particle_kind: wp.array(dtype=wp.int32),
    particle_v: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if i >= count[0] or time[0] >= wp.float64(t_damp):
        return
    if is_moving(particle_kind[i]):
        particle_v[i] = particle_v[i] / (1.0 + dt[0] / tau)

"""Water-level gauges and surge-front position.

Level (volume method): the depth at a gauge is the water volume inside a vertical prism of square
cross-section (side 2 h) standing on the gauge's bed point b, divided by the cross-section:
    level = sum_{fluid j in prism} V_j / (2h)^2
"Vertical" is the up direction e_z = -g/|g|, with e_x, e_y spanning the plane normal to it; the
prism extends from the bed point up to ``top`` above it. Isolated splash drops add only their
own small volume, unlike a highest-particle method.

Front: the largest (x_j - o) . e + d_j/2 over fluid particles within ``band`` of the bed plane.
"""

import warp as wp

from .common import FLUID
from .particles import Particles

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.func
def is_live(i: int, count: wp.array(dtype=wp.int32), props: Particles, kind: int):
    """Whether slot i holds a particle (i < count[0]) of the given kind."""
    return i < count[0] and props.kind[i] == kind


@wp.kernel
def gauge_volume(
    count: wp.array(dtype=wp.int32),
    gauge_base: wp.array(dtype=wp.vec3),
    half_width: float,
    top: float,
    e_x: wp.vec3,
    e_y: wp.vec3,
    e_z: wp.vec3,
    props: Particles,
    particle_x: wp.array(dtype=wp.vec3),
    gauge_sum: wp.array(dtype=float),
):
    i = wp.tid()
    if not is_live(i, count, props, FLUID):
        return
    x = particle_x[i]
    for k in range(gauge_base.shape[0]):
        rel = x - gauge_base[k]
        h = wp.dot(rel, e_z)
        if h >= 0.0 and h <= top and wp.abs(wp.dot(rel, e_x)) <= half_width and wp.abs(wp.dot(rel, e_y)) <= half_width:
            wp.atomic_add(gauge_sum, k, props.volume[i])


@wp.kernel
def front_position(
    count: wp.array(dtype=wp.int32),
    origin: wp.vec3,
    direction: wp.vec3,
    up: wp.vec3,
    band: float,
    props: Particles,
    particle_x: wp.array(dtype=wp.vec3),
    front: wp.array(dtype=float),
):
    i = wp.tid()
    if not is_live(i, count, props, FLUID):
        return
    rel = particle_x[i] - origin
    if wp.dot(rel, up) <= band:
        wp.atomic_max(front, 0, wp.dot(rel, direction) + 0.5 * props.diameter[i])


@wp.kernel
def kinetic_energy(
    count: wp.array(dtype=wp.int32),
    props: Particles,
    particle_v: wp.array(dtype=wp.vec3),
    energy: wp.array(dtype=float),
    speed_max: wp.array(dtype=float),
):
    """energy[0] += 1/2 rho_i V_i |v_i|^2 over fluid particles; speed_max[0] = max |v_i| (fluid)."""
    i = wp.tid()
    if not is_live(i, count, props, FLUID):
        return
    v = particle_v[i]
    wp.atomic_add(energy, 0, 0.5 * props.density[i] * props.volume[i] * wp.dot(v, v))
    wp.atomic_max(speed_max, 0, wp.length(v))

"""Outflow: particles that have passed the outflow plane and fallen below a level are removed.

A water particle i with x_i . e_x > x_out and x_i . e_z < z_out (or beyond x_far downstream, upstream
of x_back: water spilling back past the inflow, or outside y_lo <= y <= y_hi or below z_floor: water
splashed over the outer walls), and every particle of a rigid body whose
centre of mass has done the same, becomes ``removed``: it is parked far below the
domain (where it meets no active particle), enters no sum, and its slot is dropped from the
arrays at the next reordering (:meth:`warpmps.solver.Solver.reorder`). The removal is counted in
``counters`` (total, water, and slots awaiting compaction).
"""

import warp as wp

from .common import FLUID, NO_TRIP, REMOVED, is_body_kind
from .inflow import C_FLUID_REMOVED, C_PENDING, C_REMOVED


@wp.func
def parked_position(pid: int, spacing: float):
    """Where a removed particle waits: a sparse lattice far below the domain (m)."""
    return wp.vec3(float(pid % 1024) * spacing, float((pid / 1024) % 1024) * spacing, -1.0e4)


@wp.func
def leaves(x: wp.vec3, x_out: float, z_out: float, x_far: float, x_back: float, y_lo: float, y_hi: float, z_floor: float):
    """Past the outflow plane and below the level, beyond x_far downstream or x_back upstream,
    outside y_lo <= y <= y_hi or below z_floor (spilled over the outer walls)."""
    return (x[0] > x_out and x[2] < z_out) or x[0] > x_far or x[0] < x_back or x[1] < y_lo or x[1] > y_hi or x[2] < z_floor


@wp.kernel
def outflow(
    count: wp.array(dtype=wp.int32),
    guard_key: wp.array(dtype=wp.int32),
    x_out: float,
    z_out: float,
    x_far: float,
    x_back: float,
    y_lo: float,
    y_hi: float,
    z_floor: float,
    park_spacing: float,
    particle_id: wp.array(dtype=wp.int32),
    body_q: wp.array(dtype=wp.transform),
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    counters: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if i >= count[0] or guard_key[0] != NO_TRIP:
        return
    k = particle_kind[i]
    x = particle_x[i]
    if k == FLUID:
        if not leaves(x, x_out, z_out, x_far, x_back, y_lo, y_hi, z_floor):
            return
        wp.atomic_add(counters, C_FLUID_REMOVED, 1)
    elif is_body_kind(k):
        if not leaves(wp.transform_get_translation(body_q[particle_body[i]]), x_out, z_out, x_far, x_back, y_lo, y_hi, z_floor):
            return
    else:
        return
    particle_kind[i] = REMOVED
    particle_body[i] = -1
    particle_x[i] = parked_position(particle_id[i], park_spacing)
    particle_v[i] = wp.vec3(0.0)
    particle_p[i] = 0.0
    wp.atomic_add(counters, C_REMOVED, 1)
    wp.atomic_add(counters, C_PENDING, 1)

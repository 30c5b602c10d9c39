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

from .common import FLUID, N_COUNTERS, NO_TRIP, REMOVED, is_body_kind
from .inflow import C_FLUID_REMOVED, C_PENDING, C_REMOVED
from .particles import ParticleState, Particles

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


PARKED_Z = wp.constant(-1.0e4)
"""The height of the parked slots (m): one layer far below every domain (the CPU hash grid keeps
that layer's cells apart from the domain's: solver.grid_dims)."""


@wp.func
def parked_position(pid: int, spacing: float):
    """Where a removed particle waits: a sparse lattice far below the domain, at PARKED_Z (m)."""
    return wp.vec3(float(pid % 1024) * spacing, float((pid / 1024) % 1024) * spacing, PARKED_Z)


@wp.func
def leaves(x: wp.vec3, x_out: float, z_out: float, x_far: float, x_back: float, y_lo: float, y_hi: float, z_floor: float):
    """Past the outflow plane and below the level, beyond x_far downstream or x_back upstream,
    outside y_lo <= y <= y_hi or below z_floor (spilled over the outer walls)."""
    return (x[0] > x_out and x[2] < z_out) or x[0] > x_far or x[0] < x_back or x[1] < y_lo or x[1] > y_hi or x[2] < z_floor


@wp.func
def remove_particle(props: Particles, state: ParticleState, i: int, park_spacing: float, counters: wp.array(dtype=wp.int32)):
    """Slot i becomes ``removed``: parked far below the domain at rest, of no body, counted (in its
    member's counters) as removed and as a slot awaiting compaction."""
    c0 = props.member[i] * N_COUNTERS
    props.kind[i] = REMOVED
    props.body[i] = -1
    state.x[i] = parked_position(props.id[i], park_spacing)
    state.v[i] = wp.vec3(0.0)
    state.p[i] = 0.0
    wp.atomic_add(counters, c0 + C_REMOVED, 1)
    wp.atomic_add(counters, c0 + C_PENDING, 1)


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
    body_q: wp.array(dtype=wp.transform),
    props: Particles,
    state: ParticleState,
    counters: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if i >= count[0] or guard_key[0] != NO_TRIP:
        return
    k = props.kind[i]
    x = state.x[i]
    if k == FLUID:
        if not leaves(x, x_out, z_out, x_far, x_back, y_lo, y_hi, z_floor):
            return
        wp.atomic_add(counters, props.member[i] * N_COUNTERS + C_FLUID_REMOVED, 1)
    elif is_body_kind(k):
        if not leaves(wp.transform_get_translation(body_q[props.body[i]]), x_out, z_out, x_far, x_back, y_lo, y_hi, z_floor):
            return
    else:
        return
    remove_particle(props, state, i, park_spacing, counters)

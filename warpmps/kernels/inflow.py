"""Inflow by a soluble moving wall (Gotoh, Shibahara & Sakai 2001; BRIEF section 7).

The inflow buffer is a block of ``inflow`` particles upstream of the release plane x = x_r, filling
the inflow depth on the lattice. They are walls in every MPS sum (they carry pressure and hold the
water up) but are moved kinematically at the inflow velocity U:

    x_i(t + dt) = x_i(t) + U dt.

A buffer particle that crosses the release plane turns into a water particle with velocity U, and
a new buffer particle takes its lattice place one buffer length L_b upstream,

    x_new = x_i - L_b e_x,

so the buffer keeps its shape and the discharge through the plane is exactly U h B per unit
time (q = U h per unit width). New particles are appended after the active slots (atomic count),
get fresh ids, and are counted in ``counters``.
"""

import warp as wp

from .common import CAUSE_SHIFT, FLUID, INFLOW, NO_TRIP

# counters (int32): see warpmps.state.COUNTERS
C_ADDED = wp.constant(0)
C_REMOVED = wp.constant(1)
C_TO_FLUID = wp.constant(2)
C_FLUID_REMOVED = wp.constant(3)
C_NEXT_ID = wp.constant(4)
C_RELEASED = wp.constant(5)
C_PENDING = wp.constant(6)
CAPACITY_CAUSE = wp.constant(3)


@wp.kernel
def snapshot_count(count: wp.array(dtype=wp.int32), count_before: wp.array(dtype=wp.int32)):
    """count_before = count: the slots that existed before this stage appends any."""
    count_before[0] = count[0]


@wp.kernel
def inflow(
    count_before: wp.array(dtype=wp.int32),
    guard_key: wp.array(dtype=wp.int32),
    dt: wp.array(dtype=float),
    release_x: float,
    buffer_length: float,
    velocity: wp.vec3,
    capacity: int,
    particle_kind: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_volume: wp.array(dtype=float),
    particle_density: wp.array(dtype=float),
    particle_body: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    particle_rest: wp.array(dtype=wp.vec3),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    particle_n: wp.array(dtype=float),
    count: wp.array(dtype=wp.int32),
    counters: wp.array(dtype=wp.int32),
    guard_out: wp.array(dtype=wp.int32),
):
    """Move the buffer by U dt; a particle past x_r becomes water and is replaced upstream.
    guard_out is the guard key (written on a capacity overflow, cause 3)."""
    i = wp.tid()
    if i >= count_before[0] or guard_key[0] != NO_TRIP or particle_kind[i] != INFLOW:
        return
    x = particle_x[i] + dt[0] * velocity
    if x[0] < release_x:
        particle_x[i] = x
        particle_v[i] = velocity
        return
    slot = wp.atomic_add(count, 0, 1)
    if slot >= capacity:
        wp.atomic_add(count, 0, -1)
        wp.atomic_min(guard_out, 0, CAPACITY_CAUSE * CAUSE_SHIFT + i)
        return
    particle_kind[i] = FLUID
    particle_x[i] = x
    particle_v[i] = velocity
    particle_kind[slot] = INFLOW
    particle_diameter[slot] = particle_diameter[i]
    particle_volume[slot] = particle_volume[i]
    particle_density[slot] = particle_density[i]
    particle_body[slot] = -1
    particle_id[slot] = wp.atomic_add(counters, C_NEXT_ID, 1)
    particle_rest[slot] = wp.vec3(0.0)
    particle_x[slot] = x - wp.vec3(buffer_length, 0.0, 0.0)
    particle_v[slot] = velocity
    particle_p[slot] = particle_p[i]
    particle_n[slot] = particle_n[i]
    wp.atomic_add(counters, C_ADDED, 1)
    wp.atomic_add(counters, C_TO_FLUID, 1)

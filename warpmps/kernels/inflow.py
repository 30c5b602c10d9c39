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
get fresh ids, and are counted in ``counters`` (in a batch, the particle's member's counters and
ids; a new buffer particle is a copy of the old one, of the same member). A conversion changes which pairs the step's
neighbour list must hold (water sees log particles, a buffer particle does not) and appends a
slot, so it marks the list stale (rebuilt at the next step's start, kernels/neighbors.py).
"""

import warp as wp

from .common import CAUSE_SHIFT, FLUID, INFLOW, N_COUNTERS, NO_TRIP
from .particles import ParticleState, Particles, copy_particle

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time

# counters (int32): see warpmps.state.COUNTERS
C_ADDED = wp.constant(0)
C_REMOVED = wp.constant(1)
C_TO_FLUID = wp.constant(2)
C_FLUID_REMOVED = wp.constant(3)
C_NEXT_ID = wp.constant(4)
C_RELEASED = wp.constant(5)
C_PENDING = wp.constant(6)
C_ESCAPED = wp.constant(7)
C_WALL_CORRECTIONS = wp.constant(8)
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
    props: Particles,
    state: ParticleState,
    count: wp.array(dtype=wp.int32),
    counters: wp.array(dtype=wp.int32),
    guard_out: wp.array(dtype=wp.int32),
    neighbors_stale: wp.array(dtype=wp.int32),
):
    """Move the buffer by U dt; a particle past x_r becomes water and is replaced upstream.
    guard_out is the guard key (written on a capacity overflow, cause 3); neighbors_stale[0] = 1
    when a particle converts."""
    i = wp.tid()
    if i >= count_before[0] or guard_key[0] != NO_TRIP or props.kind[i] != INFLOW:
        return
    x = state.x[i] + dt[0] * velocity
    if x[0] < release_x:
        state.x[i] = x
        state.v[i] = velocity
        return
    slot = wp.atomic_add(count, 0, 1)
    if slot >= capacity:
        wp.atomic_add(count, 0, -1)
        wp.atomic_min(guard_out, 0, CAPACITY_CAUSE * CAUSE_SHIFT + i)
        return
    state.x[i] = x
    state.v[i] = velocity
    copy_particle(props, state, i, slot)  # the new buffer particle: the old one's copy, one buffer length upstream
    props.kind[i] = FLUID
    c0 = props.member[i] * N_COUNTERS
    props.id[slot] = wp.atomic_add(counters, c0 + C_NEXT_ID, 1)
    state.x[slot] = x - wp.vec3(buffer_length, 0.0, 0.0)
    wp.atomic_add(counters, c0 + C_ADDED, 1)
    wp.atomic_add(counters, c0 + C_TO_FLUID, 1)
    neighbors_stale[0] = 1

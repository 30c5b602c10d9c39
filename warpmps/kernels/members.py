"""The members of a batch (warpmps.batch): one member's particles taken out, or retired.

Several simulations share one particle array, each particle tagged with its member m
(``Particles.member``). Off the step's hot path (at output times, and when a member's guard trips):

    ``member_mask``    mask_i = 1 for the active (not removed) particles of member m, else 0; an
                       exclusive prefix sum of it gives each one its slot in the member's own
                       arrays, in the batch's slot order (deterministic);
    ``gather_member``  copies those particles, every field of both records, to the member's own
                       arrays, its body indices less the member's first body (b - b_m);
    ``park_slots``     parks the slots past the member's count far below its domain (as
                       State does), so that a grid built on all slots meets none of them;
    ``retire_member``  every particle of member m becomes ``removed`` (kernels/outflow.py): a
                       member whose guard tripped leaves the batch, its slots dropped at the next
                       reordering, and the other members go on.
"""

import warp as wp

from .common import REMOVED
from .outflow import parked_position, remove_particle
from .particles import ParticleState, Particles, copy_particle_to

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def member_mask(count: wp.array(dtype=wp.int32), member: int, props: Particles, mask: wp.array(dtype=wp.int32)):
    i = wp.tid()
    mask[i] = 0
    if i < count[0] and props.member[i] == member and props.kind[i] != REMOVED:
        mask[i] = 1


@wp.kernel
def gather_member(
    mask: wp.array(dtype=wp.int32),
    offsets: wp.array(dtype=wp.int32),
    body_base: int,
    props: Particles,
    state: ParticleState,
    out_props: Particles,
    out_state: ParticleState,
):
    """out[offsets_i] = slot i for mask_i = 1; body b -> b - body_base, member -> 0."""
    i = wp.tid()
    if mask[i] == 0:
        return
    k = offsets[i]
    copy_particle_to(props, state, i, out_props, out_state, k)
    if props.body[i] >= 0:
        out_props.body[k] = props.body[i] - body_base
    out_props.member[k] = 0


@wp.kernel
def park_slots(first: int, spacing: float, state: ParticleState):
    """Slots i >= first: parked far below the domain, at rest (m)."""
    i = wp.tid()
    if i < first:
        return
    state.x[i] = parked_position(i, spacing)
    state.v[i] = wp.vec3(0.0)


@wp.kernel
def retire_member(
    count: wp.array(dtype=wp.int32),
    member: int,
    park_spacing: float,
    props: Particles,
    state: ParticleState,
    counters: wp.array(dtype=wp.int32),
):
    """Every particle of ``member`` becomes removed (counted as awaiting compaction)."""
    i = wp.tid()
    if i >= count[0] or props.member[i] != member or props.kind[i] == REMOVED:
        return
    remove_particle(props, state, i, park_spacing, counters)


@wp.kernel
def gather_float(mask: wp.array(dtype=wp.int32), offsets: wp.array(dtype=wp.int32), src: wp.array(dtype=float), dst: wp.array(dtype=float)):
    """dst[offsets_i] = src_i for mask_i = 1 (a per-particle buffer of the step, e.g. p_hat)."""
    i = wp.tid()
    if mask[i] != 0:
        dst[offsets[i]] = src[i]

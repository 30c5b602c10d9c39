"""Log feeder: rigid bodies released into the flow at scheduled times (BRIEF section 8).

Body k is released at t_k (or later, see below) with pose (c_k, q_k) and velocity u_k (all chosen on the host when the
scene is built, so a seed fixes them and a restart needs only the count of released logs). At
release its particles are appended after the active slots from the body-frame template s_m:

    x_m = c_k + R(q_k) s_m,    u_m = u_k,

with the template's kinds, diameters and density, and fresh ids. ``feeder_probe`` (one thread
per particle) looks at the footprint of the next log (the x-y box of its particles' centres at the
release pose, grown by one particle diameter): it records the highest water-particle top there,
and whether a particle of another body is there, above the new log's lowest particle less a
diameter (a log lying deeper, e.g. held under the jam, does not block the release). ``feeder_claim`` (one thread) releases the log if it is due and its
footprint is free of other logs (otherwise it waits, and tries again next step), lifted by
max(0, water top - surface_ref) so that it starts just above the local water surface even where
the water has risen, and claims the slots; ``feeder_place`` (one thread per template particle)
writes them. At most one log is released per step.

In a batch (warpmps.batch) each member has its own logs, schedule and footprint: member m's log
k is entry ``release_base[m] + k`` of the release arrays (k < ``release_end[m] - release_base[m]``)
and body ``body_base[m] + k``; its released count and ids are its own counters'; ``probe_*`` and
``feed`` hold one entry (``feed``: four) per member; one claim thread per member. Alone: one
member, bases 0.
"""

import warp as wp

from .common import CAUSE_SHIFT, FLUID, N_COUNTERS, NO_TRIP, is_body_kind
from .particles import ParticleState, Particles, clear_particle
from .inflow import C_ADDED, C_NEXT_ID, C_RELEASED, CAPACITY_CAUSE

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def feeder_probe(
    count: wp.array(dtype=wp.int32),
    counters: wp.array(dtype=wp.int32),
    release_base: wp.array(dtype=wp.int32),
    release_end: wp.array(dtype=wp.int32),
    release_q: wp.array(dtype=wp.transform),
    release_extent: wp.array(dtype=wp.vec3),
    particle_kind: wp.array(dtype=wp.int32),
    particle_member: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    probe_top: wp.array(dtype=float),
    probe_blocked: wp.array(dtype=wp.int32),
):
    """probe_top[m] = max z + d/2 of member m's water in its next log's footprint,
    probe_blocked[m] = 1 if a body particle of m is in it (both must be reset first: -1e30 and 0)."""
    i = wp.tid()
    if i >= count[0]:
        return
    m = particle_member[i]
    r = release_base[m] + counters[m * N_COUNTERS + C_RELEASED]
    if r >= release_end[m]:
        return
    kind = particle_kind[i]
    if kind != FLUID and not is_body_kind(kind):
        return
    c = wp.transform_get_translation(release_q[r])
    e = release_extent[r]
    x = particle_x[i]
    if wp.abs(x[0] - c[0]) > e[0] or wp.abs(x[1] - c[1]) > e[1]:
        return
    if kind == FLUID:
        wp.atomic_max(probe_top, m, x[2] + 0.5 * particle_diameter[i])
    elif x[2] > c[2] - e[2]:
        probe_blocked[m] = 1


@wp.kernel
def feeder_claim(
    time: wp.array(dtype=wp.float64),
    guard_key: wp.array(dtype=wp.int32),
    release_base: wp.array(dtype=wp.int32),
    release_end: wp.array(dtype=wp.int32),
    body_base: wp.array(dtype=wp.int32),
    release_time: wp.array(dtype=wp.float64),
    release_q: wp.array(dtype=wp.transform),
    release_v: wp.array(dtype=wp.vec3),
    probe_top: wp.array(dtype=float),
    probe_blocked: wp.array(dtype=wp.int32),
    surface_ref: float,
    template_count: int,
    capacity: int,
    count: wp.array(dtype=wp.int32),
    counters: wp.array(dtype=wp.int32),
    body_q: wp.array(dtype=wp.transform),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    body_L: wp.array(dtype=wp.vec3),
    feed: wp.array(dtype=wp.int32),
    guard_out: wp.array(dtype=wp.int32),
    neighbors_stale: wp.array(dtype=wp.int32),
):
    """One thread per member m: feed[4m:4m+4] = (1, first slot, body, first id) if m's next log is
    due now, else feed[4m] = 0; a release appends slots, so it marks the step's neighbour list
    stale (neighbors_stale[0] = 1)."""
    m = wp.tid()
    feed[4 * m] = 0
    if guard_key[0] != NO_TRIP:
        return
    c0 = m * N_COUNTERS
    k = counters[c0 + C_RELEASED]
    r = release_base[m] + k
    if r >= release_end[m]:
        return
    if time[0] < release_time[r] or probe_blocked[m] != 0:
        return
    base = wp.atomic_add(count, 0, template_count)
    if base + template_count > capacity:
        wp.atomic_add(count, 0, -template_count)
        wp.atomic_min(guard_out, 0, CAPACITY_CAUSE * CAUSE_SHIFT + base)
        return
    b = body_base[m] + k
    counters[c0 + C_RELEASED] = k + 1
    feed[4 * m] = 1
    feed[4 * m + 1] = base
    feed[4 * m + 2] = b
    feed[4 * m + 3] = counters[c0 + C_NEXT_ID]
    counters[c0 + C_NEXT_ID] = counters[c0 + C_NEXT_ID] + template_count
    counters[c0 + C_ADDED] = counters[c0 + C_ADDED] + template_count
    neighbors_stale[0] = 1
    pose = release_q[r]
    lift = wp.max(probe_top[m] - surface_ref, 0.0)
    body_q[b] = wp.transform(wp.transform_get_translation(pose) + wp.vec3(0.0, 0.0, lift), wp.transform_get_rotation(pose))
    body_v[b] = release_v[r]
    body_w[b] = wp.vec3(0.0)
    body_L[b] = wp.vec3(0.0)


@wp.kernel
def feeder_place(
    feed: wp.array(dtype=wp.int32),
    body_q: wp.array(dtype=wp.transform),
    body_v: wp.array(dtype=wp.vec3),
    template_kind: wp.array(dtype=wp.int32),
    template_diameter: wp.array(dtype=float),
    template_rest: wp.array(dtype=wp.vec3),
    density: float,
    props: Particles,
    state: ParticleState,
):
    """One thread per member and template particle (member-major): writes the particles of the
    logs feeder_claim released, at their body's pose and velocity."""
    tid = wp.tid()
    t = template_kind.shape[0]
    mem = tid / t
    m = tid - mem * t
    if feed[4 * mem] == 0:
        return
    slot = feed[4 * mem + 1] + m
    k = feed[4 * mem + 2]
    d = template_diameter[m]
    clear_particle(props, state, slot)
    props.kind[slot] = template_kind[m]
    props.diameter[slot] = d
    props.volume[slot] = d * d * d
    props.density[slot] = density
    props.body[slot] = k
    props.id[slot] = feed[4 * mem + 3] + m
    props.rest[slot] = template_rest[m]
    props.member[slot] = mem
    state.x[slot] = wp.transform_point(body_q[k], template_rest[m])
    state.v[slot] = body_v[k]

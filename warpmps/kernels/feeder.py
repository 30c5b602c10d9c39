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
"""

import warp as wp

from .common import CAUSE_SHIFT, FLUID, NO_TRIP, is_body_kind
from .particles import ParticleState, Particles, clear_particle
from .inflow import C_ADDED, C_NEXT_ID, C_RELEASED, CAPACITY_CAUSE


@wp.kernel
def feeder_probe(
    count: wp.array(dtype=wp.int32),
    counters: wp.array(dtype=wp.int32),
    release_q: wp.array(dtype=wp.transform),
    release_extent: wp.array(dtype=wp.vec3),
    particle_kind: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    probe_top: wp.array(dtype=float),
    probe_blocked: wp.array(dtype=wp.int32),
):
    """probe_top = max z + d/2 of water in the next log's footprint, probe_blocked = 1 if a body
    particle is in it (both must be reset first: -1e30 and 0)."""
    i = wp.tid()
    k = counters[C_RELEASED]
    if i >= count[0] or k >= release_q.shape[0]:
        return
    kind = particle_kind[i]
    if kind != FLUID and not is_body_kind(kind):
        return
    c = wp.transform_get_translation(release_q[k])
    e = release_extent[k]
    x = particle_x[i]
    if wp.abs(x[0] - c[0]) > e[0] or wp.abs(x[1] - c[1]) > e[1]:
        return
    if kind == FLUID:
        wp.atomic_max(probe_top, 0, x[2] + 0.5 * particle_diameter[i])
    elif x[2] > c[2] - e[2]:
        probe_blocked[0] = 1


@wp.kernel
def feeder_claim(
    time: wp.array(dtype=wp.float64),
    guard_key: wp.array(dtype=wp.int32),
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
    """feed = (1, first slot, body, first id) if log counters[released] is due now, else feed[0] = 0;
    a release appends slots, so it marks the step's neighbour list stale (neighbors_stale[0] = 1)."""
    feed[0] = 0
    if guard_key[0] != NO_TRIP:
        return
    k = counters[C_RELEASED]
    if k >= release_time.shape[0]:
        return
    if time[0] < release_time[k] or probe_blocked[0] != 0:
        return
    base = count[0]
    if base + template_count > capacity:
        wp.atomic_min(guard_out, 0, CAPACITY_CAUSE * CAUSE_SHIFT + base)
        return
    count[0] = base + template_count
    counters[C_RELEASED] = k + 1
    feed[0] = 1
    feed[1] = base
    feed[2] = k
    feed[3] = counters[C_NEXT_ID]
    counters[C_NEXT_ID] = counters[C_NEXT_ID] + template_count
    counters[C_ADDED] = counters[C_ADDED] + template_count
    neighbors_stale[0] = 1
    pose = release_q[k]
    lift = wp.max(probe_top[0] - surface_ref, 0.0)
    body_q[k] = wp.transform(wp.transform_get_translation(pose) + wp.vec3(0.0, 0.0, lift), wp.transform_get_rotation(pose))
    body_v[k] = release_v[k]
    body_w[k] = wp.vec3(0.0)
    body_L[k] = wp.vec3(0.0)


@wp.kernel
def feeder_place(
    feed: wp.array(dtype=wp.int32),
    body_q: wp.array(dtype=wp.transform),
    release_v: wp.array(dtype=wp.vec3),
    template_kind: wp.array(dtype=wp.int32),
    template_diameter: wp.array(dtype=float),
    template_rest: wp.array(dtype=wp.vec3),
    density: float,
    props: Particles,
    state: ParticleState,
):
    m = wp.tid()
    if feed[0] == 0:
        return
    slot = feed[1] + m
    k = feed[2]
    d = template_diameter[m]
    clear_particle(props, state, slot)
    props.kind[slot] = template_kind[m]
    props.diameter[slot] = d
    props.volume[slot] = d * d * d
    props.density[slot] = density
    props.body[slot] = k
    props.id[slot] = feed[3] + m
    props.rest[slot] = template_rest[m]
    state.x[slot] = wp.transform_point(body_q[k], template_rest[m])
    state.v[slot] = release_v[k]

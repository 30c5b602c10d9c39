"""Per-step guard: non-finite values, particles leaving the domain, speeds past a bound.

For every moving particle of the new state, a trip writes key = cause * 2^28 + i into ``guard_key``
with ``atomic_min``, so the most severe cause (0 non-finite, 1 out of domain, 2 too fast) and the
lowest slot win, deterministically. The same pass gathers the largest speed for the next dt.

With ``remove`` = 1 (``on_escape = "remove"``) a water particle that is non-finite or out of the
domain escapes instead of tripping: it is flagged in ``particle_escape``, counted in
``escape_tally[2 m]`` and its key goes to ``escape_tally[2 m + 1]`` (the lowest; m its member in a batch, 0 alone) (:mod:`.escape` then removes it, or trips the
guard for a burst). Bodies and speeds past the bound still trip.
"""

import warp as wp

from .common import CAUSE_SHIFT, FLUID, is_moving

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def guard(
    count: wp.array(dtype=wp.int32),
    domain_lo: wp.vec3,
    domain_hi: wp.vec3,
    speed_limit: float,
    remove: int,
    particle_kind: wp.array(dtype=wp.int32),
    particle_member: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    speed_max: wp.array(dtype=float),
    guard_key: wp.array(dtype=wp.int32),
    particle_escape: wp.array(dtype=wp.int32),
    escape_tally: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if i >= count[0]:
        return
    k = particle_kind[i]
    if remove != 0:
        particle_escape[i] = 0
    if not is_moving(k):
        return
    x = particle_x[i]
    v = particle_v[i]
    s = wp.length(v)
    bad = int(-1)
    if not (wp.isfinite(x) and wp.isfinite(v) and wp.isfinite(particle_p[i])):
        bad = 0
    elif x[0] < domain_lo[0] or x[1] < domain_lo[1] or x[2] < domain_lo[2] or x[0] > domain_hi[0] or x[1] > domain_hi[1] or x[2] > domain_hi[2]:
        bad = 1
    elif s > speed_limit:
        bad = 2
    if bad >= 0:
        key = bad * CAUSE_SHIFT + i
        if remove != 0 and k == FLUID and bad < 2:  # an escape: removed after the commit, unless many escape at once
            particle_escape[i] = 1
            m = particle_member[i]
            wp.atomic_add(escape_tally, 2 * m, 1)
            wp.atomic_min(escape_tally, 2 * m + 1, key)
        else:
            wp.atomic_min(guard_key, 0, key)
    else:
        wp.atomic_max(speed_max, 0, s)


@wp.kernel
def speed_maximum(
    count: wp.array(dtype=wp.int32),
    particle_kind: wp.array(dtype=wp.int32),
    particle_v: wp.array(dtype=wp.vec3),
    speed_max: wp.array(dtype=float),
):
    """speed_max[0] = max |v_i| over moving particles (speed_max must be zeroed first)."""
    i = wp.tid()
    if i >= count[0]:
        return
    if is_moving(particle_kind[i]):
        wp.atomic_max(speed_max, 0, wp.length(particle_v[i]))

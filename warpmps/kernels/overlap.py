"""Initial-state check: overlapping particles.

Two active particles overlap when they are closer than a fraction f of their mean diameter,

    |x_j - x_i| < f (d_i + d_j) / 2,

as happens when a user places a water block into a wall or two blocks into each other. Such a
pair would start with a huge number density and pressure, so a scene is refused before it runs.
For every particle with an overlapping partner, ``overlap_count[0]`` is incremented and the lowest
such slot is kept in ``overlap_first[0]`` by ``atomic_min`` (so the report is deterministic).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def overlap(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    fraction: float,
    d_max: float,
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    overlap_count: wp.array(dtype=wp.int32),
    overlap_first: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if i >= count[0]:
        return
    xi = particle_x[i]
    di = particle_diameter[i]
    cut = 1.0001 * fraction * 0.5 * (di + d_max)  # the largest distance at which i can overlap
    hit = int(0)
    for j in wp.hash_grid_query(grid, xi, cut):
        if j == i or j >= count[0]:
            continue
        rij = particle_x[j] - xi
        lim = fraction * 0.5 * (di + particle_diameter[j])
        if wp.dot(rij, rij) < lim * lim:
            hit = 1
    if hit == 1:
        wp.atomic_add(overlap_count, 0, 1)
        wp.atomic_min(overlap_first, 0, i)

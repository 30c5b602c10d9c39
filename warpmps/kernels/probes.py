"""Pressure probes: Shepard (weight-normalised) average of water pressure around a point.

    p(x_k) = sum_j p_j w(|x_j - x_k|, r_ej) / sum_j w(|x_j - x_k|, r_ej)   over fluid particles j

Each call adds one sample per probe to ``probe_sum`` (and 1 to ``probe_samples`` when sample_flag
is set), so the host can report the time average over an output interval.
"""

import warp as wp

from .common import FLUID, MPSParams, weight


@wp.kernel
def probe_pressure(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    probe_x: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
    particle_kind: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    grid_slack: wp.array(dtype=float),
    probe_sum: wp.array(dtype=float),
    probe_weight: wp.array(dtype=float),
):
    """probe_sum[k] += dt p(x_k); probe_weight[k] += dt (a time-weighted average; zero steps add nothing)."""
    k = wp.tid()
    h = dt[0]
    if h <= 0.0:
        return
    xk = probe_x[k]
    sw = float(0.0)
    sp = float(0.0)
    for j in wp.hash_grid_query(grid, xk, params.query_radius + grid_slack[0]):
        if j >= count[0] or particle_kind[j] != FLUID:
            continue
        w = weight(wp.length(particle_x[j] - xk), params.re_ratio * particle_diameter[j])
        sw += w
        sp += w * particle_p[j]
    if sw > 0.0:
        probe_sum[k] = probe_sum[k] + h * sp / sw
    probe_weight[k] = probe_weight[k] + h

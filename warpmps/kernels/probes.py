"""Pressure probes: a weighted (Shepard) average of water pressure around a point.

    p(x_k) = sum_j p_j W(|x_j - x_k|) / sum_j W(|x_j - x_k|)   over fluid particles j

with one of two weights:

- ``probe_radius`` = 0: the MPS weight of eq. 7, W = w(r, r_ej) = r_ej / r - 1 (r_ej = re_ratio d_j).
  It is singular at r = 0, so the particle nearest the probe dominates the average.
- ``probe_radius`` = R > 0: the Wendland C2 weight W = (1 - r/R)^4 (1 + 4 r/R) for r < R
  (Wendland 1995), finite at r = 0 and smooth, so the average is over the particles within R with
  weights that change continuously as they move (a sensor of radius R).

Each call adds dt times one sample per probe to ``probe_sum`` and dt to ``probe_weight``, so the
host can report the time average over an output interval.
"""

import warp as wp

from .common import FLUID, MPSParams, weight

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.func
def wendland_c2(r: float, radius: float):
    """Wendland C2 weight (1 - q)^4 (1 + 4 q), q = r / radius < 1, else 0 (dimensionless, 1 at r = 0)."""
    q = r / radius
    if q >= 1.0:
        return 0.0
    a = 1.0 - q
    return a * a * a * a * (1.0 + 4.0 * q)


@wp.kernel
def probe_pressure(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    probe_x: wp.array(dtype=wp.vec3),
    probe_radius: float,
    dt: wp.array(dtype=float),
    particle_kind: wp.array(dtype=wp.int32),
    particle_diameter: wp.array(dtype=float),
    particle_x: wp.array(dtype=wp.vec3),
    particle_p: wp.array(dtype=float),
    grid_slack: wp.array(dtype=float),
    probe_sum: wp.array(dtype=float),
    probe_weight: wp.array(dtype=float),
):
    """probe_sum[k] += dt p(x_k); probe_weight[k] += dt (a time-weighted average; zero steps add nothing).

    probe_radius (m): 0 for the eq. 7 weight within r_e, else the Wendland C2 weight's support."""
    k = wp.tid()
    h = dt[0]
    if h <= 0.0:
        return
    xk = probe_x[k]
    reach = params.query_radius
    if probe_radius > 0.0:
        reach = probe_radius
    sw = float(0.0)
    sp = float(0.0)
    for j in wp.hash_grid_query(grid, xk, reach + grid_slack[0]):
        if j >= count[0] or particle_kind[j] != FLUID:
            continue
        r = wp.length(particle_x[j] - xk)
        if not (r < reach):  # beyond the weight's support (zero weight), or non-finite
            continue
        w = float(0.0)
        if probe_radius > 0.0:
            w = wendland_c2(r, probe_radius)
        else:
            w = weight(r, params.re_ratio * particle_diameter[j])
        sw += w
        sp += w * particle_p[j]
    if sw > 0.0:
        probe_sum[k] = probe_sum[k] + h * sp / sw
    probe_weight[k] = probe_weight[k] + h

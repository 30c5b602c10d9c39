"""Launches of the kernels outside the step's terms: diagnostics, emitters, reordering and the
builder's overlap check (the step's own launches live with their terms, :mod:`warpmps.terms`).

Each function launches one kernel over the model's capacity (kernels skip inactive slots), on the
model's device, inputs first and outputs last, as the kernels declare them, through
:func:`warpmps.launch.launch`.
"""

from __future__ import annotations

import warp as wp

from .kernels import channel_gauges, deck_force, feeder, gauges, inflow, neighbors, outflow, overlap, probes, reorder
from .launch import launch as _launch


def launch_cell_keys(model, count, cell_size, dims, x, keys, values):
    _launch(reorder.cell_keys, model.capacity, [count, float(cell_size), wp.vec3i(*dims), model.particle_kind, x], [keys, values], model.device)


def launch_gather(model, count, order, src, dst):
    kernel = {wp.vec3: reorder.gather_vec3, wp.float32: reorder.gather_float, wp.int32: reorder.gather_int}[src.dtype]
    _launch(kernel, model.capacity, [count, order, src], [dst], model.device)


def launch_probe_pressure(model, grid, count, probe_x, dt, x, p, probe_sum, probe_weight, grid_slack=None, radius=0.0):
    """grid_slack: how far x may be from the positions the grid holds (float [1], m; None: 0).
    radius (m): 0 for the eq. 7 weight within r_e, else the Wendland C2 weight's support (:mod:`.kernels.probes`;
    ProbePressure checks it when it is built, not at each launch)."""
    from .terms.base import zero_slack

    _launch(probes.probe_pressure, probe_x.shape[0],
            [grid.id, count, model.params, probe_x, float(radius), dt, model.particle_kind, model.particle_diameter, x, p,
             grid_slack if grid_slack is not None else zero_slack(model.device)], [probe_sum, probe_weight], model.device)


def launch_gauge_volume(model, count, gauge_base, half_width, top, axes, x, gauge_sum):
    _launch(gauges.gauge_volume, model.capacity,
            [count, gauge_base, float(half_width), float(top), axes[0], axes[1], axes[2], model.particles, x],
            [gauge_sum], model.device)


def launch_front_position(model, count, origin, direction, up, band, x, front):
    _launch(gauges.front_position, model.capacity,
            [count, wp.vec3(*origin), wp.vec3(*direction), wp.vec3(*up), float(band), model.particles, x],
            [front], model.device)


def launch_kinetic_energy(model, count, v, energy, speed_max):
    _launch(gauges.kinetic_energy, model.capacity, [count, model.particles, v],
            [energy, speed_max], model.device)


def launch_overlap(device, n, grid, count, fraction, d_max, diameter, x, overlap_count, overlap_first):
    """Build-time check, before a Model exists: over n particles given as arrays on device."""
    _launch(overlap.overlap, n, [grid.id, count, float(fraction), float(d_max), diameter, x], [overlap_count, overlap_first], device)


def _particle_outputs(model, state):
    return [model.particles, state.particles]


def launch_inflow(model, state, guard_key, count_before, release_x, buffer_length, velocity, neighbors_stale):
    """Soluble moving wall: move the buffer, turn particles past release_x into water (kernels/inflow.py);
    neighbors_stale: the step's neighbour-list flag, set when a particle converts."""
    _launch(inflow.snapshot_count, 1, [state.particle_count], [count_before], model.device)
    _launch(inflow.inflow, model.capacity,
            [count_before, guard_key, state.dt, float(release_x), float(buffer_length), wp.vec3(*velocity), model.capacity],
            _particle_outputs(model, state) + [state.particle_count, state.counters, guard_key, neighbors_stale], model.device)


def launch_outflow(model, state, guard_key, x_out, z_out, x_far, x_back, y_lo, y_hi, z_floor):
    _launch(outflow.outflow, model.capacity,
            [state.particle_count, guard_key, float(x_out), float(z_out), float(x_far), float(x_back), float(y_lo), float(y_hi), float(z_floor), 4.0 * model.d_max, state.body_q],
            _particle_outputs(model, state) + [state.counters], model.device)


def launch_feeder(model, state, guard_key, release_base, release_end, body_base, release_time, release_q, release_v, release_extent, surface_ref,
                  template_kind, template_diameter, template_rest, density, probe_top, probe_blocked, feed, neighbors_stale):
    """The log feeder (kernels/feeder.py) for the members of release_base ([M]: one alone)."""
    n = template_kind.shape[0]
    members = release_base.shape[0]
    probe_top.fill_(-1.0e30)
    probe_blocked.zero_()
    _launch(feeder.feeder_probe, model.capacity, [state.particle_count, state.counters, release_base, release_end, release_q, release_extent,
                                                   model.particle_kind, model.particle_member, model.particle_diameter, state.particle_x],
            [probe_top, probe_blocked], model.device)
    _launch(feeder.feeder_claim, members, [state.time, guard_key, release_base, release_end, body_base, release_time, release_q, release_v, probe_top,
                                           probe_blocked, float(surface_ref), int(n), model.capacity],
            [state.particle_count, state.counters, state.body_q, state.body_v, state.body_w, state.body_L, feed, guard_key, neighbors_stale],
            model.device)
    _launch(feeder.feeder_place, members * n, [feed, state.body_q, state.body_v, template_kind, template_diameter, template_rest, float(density)],
            _particle_outputs(model, state), model.device)


def launch_grid_points(model, count, x, points):
    """points = x + each member's offset in the hash grid (a batch; kernels/neighbors.py)."""
    _launch(neighbors.grid_points, model.capacity, [count, model.members, x], [points], model.device)


def launch_column_level(model, count, x0, y0, d, nx, ny, z_bed, x, col_top, col_sum):
    """Per-column water tops, then the water and log volume below them (kernels/channel_gauges.py)."""
    col_top.fill_(-1.0e30)
    col_sum.zero_()
    window = channel_gauges.Columns()
    window.x0, window.y0, window.d, window.nx, window.ny = float(x0), float(y0), float(d), int(nx), int(ny)
    _launch(channel_gauges.column_top, model.capacity, [count, window, model.particles, x], [col_top], model.device)
    _launch(channel_gauges.column_fill, model.capacity, [count, window, float(z_bed), model.particles, x, col_top], [col_sum], model.device)


def launch_section_flux(model, count, x_s, length, y0, y1, x, v, flux):
    flux.zero_()
    _launch(channel_gauges.section_flux, model.capacity, [count, float(x_s), float(length), float(y0), float(y1), model.particles, x, v], [flux], model.device)


def launch_projected_area(model, count, x0, x1, y0, z0, d, ny, nz, x, cell_mark, body_in_range):
    cell_mark.zero_()
    body_in_range.zero_()
    _launch(channel_gauges.projected_area, model.capacity, [count, float(x0), float(x1), float(y0), float(z0), float(d), int(ny), int(nz),
                                                             model.particles, x], [cell_mark, body_in_range], model.device)


def launch_deck_force(model, grid, count, contact_params, mode, id_lo, id_hi, x, p, p_min, out, ref=(0.0, 0.0, 0.0), *,
                      grid_slack=None, scale=None, weight=None):
    """Force and moment on the solid of particle ids [id_lo, id_hi) (kernels/deck_force.py): ``out``
    [4] vec3 gets the water's and the bodies' force (N) and their moments (N m) about ``ref`` (m,
    model frame); an ``out`` of 2 entries gets the two forces only. With ``scale`` None, ``out`` is
    zeroed first and holds the forces at this instant; with ``scale`` (float [1], e.g. the step's
    dt) the pass adds scale * forces to ``out`` and scale to ``weight`` (float [1]): a sum over
    steps, no allocation (a step stage). grid_slack: float [1], how far x may be from the
    positions the grid holds (m; None: 0)."""
    if (scale is None) != (weight is None):
        raise ValueError("launch_deck_force: give scale and weight together (a sum over steps), or neither (one instant)")
    if scale is None:
        out.zero_()
        scale = wp.ones(1, dtype=float, device=model.device)
        weight = wp.zeros(1, dtype=float, device=model.device)
    if grid_slack is None:
        grid_slack = wp.zeros(1, dtype=float, device=model.device)
    _launch(deck_force.deck_force, model.capacity, [grid.id, count, model.params, contact_params, int(mode), int(id_lo), int(id_hi), model.particles,
                                                     x, p, p_min,
                                                     wp.vec3(*(float(v) for v in ref)), grid_slack, scale], [out, weight], model.device)

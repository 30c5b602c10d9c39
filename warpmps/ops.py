"""Launch layer: the only place that calls ``wp.launch``.

Each function launches one kernel over the model's capacity (kernels skip inactive slots), on the
model's device, inputs first and outputs last, as the kernels declare them.
"""

from __future__ import annotations

import warp as wp

from .kernels import channel_gauges, deck_force, feeder, inflow, outflow
from .kernels import body_pressure, collision, contact, damping, friction, rigid, gauges, guard, integration, neighbors, number_density, overlap, pressure, pressure_gradient, pressure_min, probes, reorder, timestep, viscosity


def _launch(kernel, dim, inputs, outputs, device):
    wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=device)


_NO_LIST = {}


def no_neighbor_list(device):
    """A disabled :class:`NeighborList` (the passes query the hash grid); made once per device."""
    key = str(device)
    if key not in _NO_LIST:
        _NO_LIST[key] = neighbor_list(1, 1, 0.0, 0.0, device, use=False)
    return _NO_LIST[key]


def neighbor_list(capacity, max_neighbors, radius, half_skin, device, use=True, lazy=False):
    """A NeighborList of max_neighbors slots per particle (index is [max_neighbors, capacity]),
    built within radius (m, the largest influence radius plus the skin), valid while no particle
    has moved more than half_skin (m) from its build position; lazy: rebuilt only then."""
    nl = neighbors.NeighborList()
    nl.use = 1 if use else 0
    nl.lazy = 1 if lazy else 0
    nl.max_neighbors = int(max_neighbors)
    nl.radius = float(radius)
    nl.half_skin = float(half_skin)
    nl.count = wp.zeros(capacity, dtype=wp.int32, device=device)
    nl.index = wp.zeros((int(max_neighbors), capacity), dtype=wp.int32, device=device)
    nl.x_ref = wp.zeros(capacity, dtype=wp.vec3, device=device)
    nl.ok = wp.ones(1, dtype=wp.int32, device=device)
    nl.stale = wp.ones(1, dtype=wp.int32, device=device)
    nl.fallbacks = wp.zeros(1, dtype=wp.int32, device=device)
    nl.builds = wp.zeros(1, dtype=wp.int32, device=device)
    return nl


def _nbr(model, nbr):
    return nbr if nbr is not None else no_neighbor_list(model.device)


def launch_build_neighbor_list(model, grid, count, x, nbr):
    """Build the list on x (if due), then mark it fresh."""
    _launch(neighbors.build_neighbor_list, model.capacity, [grid.id, count, model.particle_kind, model.particle_body, x], [nbr], model.device)
    _launch(neighbors.neighbor_list_built, 1, [], [nbr], model.device)


def launch_check_neighbor_list(model, count, x, nbr, invalidate=True):
    _launch(neighbors.check_neighbor_list, model.capacity, [count, int(invalidate), model.particle_kind, x], [nbr], model.device)


def launch_number_density(model, grid, count, x, n_out, nbr=None):
    _launch(number_density.number_density, model.capacity,
            [grid.id, count, model.params, _nbr(model, nbr), model.particle_kind, model.particle_body, model.particle_diameter, model.particle_volume, x],
            [n_out], model.device)


def launch_pressure(model, count, n, p_out):
    _launch(pressure.pressure_eos, model.capacity, [count, model.params, model.particle_kind, n], [p_out], model.device)


def launch_pressure_min(model, grid, count, x, p, p_min_out, nbr=None):
    _launch(pressure_min.pressure_min, model.capacity,
            [grid.id, count, model.params, _nbr(model, nbr), model.particle_kind, model.particle_body, model.particle_diameter, x, p], [p_min_out], model.device)


def launch_pressure_gradient(model, grid, count, mode, alpha_rho_c_d, x, v, p, p_min, a_out, nbr=None):
    _launch(pressure_gradient.pressure_gradient, model.capacity,
            [grid.id, count, model.params, _nbr(model, nbr), int(mode), float(alpha_rho_c_d), model.d0, model.particle_kind, model.particle_body, model.particle_diameter,
             model.particle_volume, model.particle_density, x, v, p, p_min], [a_out], model.device)


def launch_viscosity(model, grid, count, x, v, a_out, nbr=None):
    _launch(viscosity.viscosity, model.capacity,
            [grid.id, count, model.params, _nbr(model, nbr), model.particle_kind, model.particle_body, model.particle_diameter, model.particle_volume, x, v], [a_out], model.device)


def launch_predictor(model, count, dt, time, x, v, a_visc, x_star, v_star):
    _launch(integration.predictor, model.capacity, [count, model.params, dt, time, model.particle_kind, x, v, a_visc], [x_star, v_star], model.device)


def launch_corrector(model, count, dt, x_star, v_star, a_p, x_new, v_new):
    _launch(integration.corrector, model.capacity, [count, dt, model.particle_kind, x_star, v_star, a_p], [x_new, v_new], model.device)


def launch_commit(model, count, guard_key, x_new, v_new, n_new, p_new, x, v, n, p):
    _launch(integration.commit, model.capacity, [count, guard_key, x_new, v_new, n_new, p_new], [x, v, n, p], model.device)


def launch_advance_clock(model, guard_key, dt, time_end, x_new, v_new, time, step, trip_xv, trip_dt):
    _launch(integration.advance_clock, 1, [guard_key, dt, time_end, x_new, v_new], [time, step, trip_xv, trip_dt], model.device)


def launch_compute_dt(model, ts_params, time, time_end, guard_key, speed_max, dt):
    _launch(timestep.compute_dt, 1, [ts_params, time, time_end, guard_key], [speed_max, dt], model.device)


def launch_guard(model, count, speed_limit, x, v, p, speed_max, guard_key):
    _launch(guard.guard, model.capacity, [count, model.domain_lo, model.domain_hi, float(speed_limit), model.particle_kind, x, v, p],
            [speed_max, guard_key], model.device)


def launch_speed_maximum(model, count, v, speed_max):
    _launch(guard.speed_maximum, model.capacity, [count, model.particle_kind, v], [speed_max], model.device)


def launch_collect_neighbors(model, grid, count, x, radius, max_neighbors, neighbor_count, neighbor_index):
    _launch(neighbors.collect_neighbors, model.capacity, [grid.id, count, x, float(radius), int(max_neighbors)],
            [neighbor_count, neighbor_index], model.device)


def launch_cell_keys(model, count, cell_size, dims, x, keys, values):
    _launch(reorder.cell_keys, model.capacity, [count, float(cell_size), wp.vec3i(*dims), model.particle_kind, x], [keys, values], model.device)


def launch_gather(model, count, order, src, dst):
    kernel = {wp.vec3: reorder.gather_vec3, wp.float32: reorder.gather_float, wp.int32: reorder.gather_int}[src.dtype]
    _launch(kernel, model.capacity, [count, order, src], [dst], model.device)


def launch_probe_pressure(model, grid, count, probe_x, dt, x, p, probe_sum, probe_weight):
    _launch(probes.probe_pressure, probe_x.shape[0],
            [grid.id, count, model.params, probe_x, dt, model.particle_kind, model.particle_diameter, x, p], [probe_sum, probe_weight], model.device)


def launch_gauge_volume(model, count, gauge_base, half_width, top, axes, x, gauge_sum):
    _launch(gauges.gauge_volume, model.capacity,
            [count, gauge_base, float(half_width), float(top), axes[0], axes[1], axes[2], model.particle_kind, model.particle_volume, x],
            [gauge_sum], model.device)


def launch_front_position(model, count, origin, direction, up, band, x, front):
    _launch(gauges.front_position, model.capacity,
            [count, wp.vec3(*origin), wp.vec3(*direction), wp.vec3(*up), float(band), model.particle_kind, model.particle_diameter, x],
            [front], model.device)


def launch_kinetic_energy(model, count, v, energy, speed_max):
    _launch(gauges.kinetic_energy, model.capacity, [count, model.particle_kind, model.particle_volume, model.particle_density, v],
            [energy, speed_max], model.device)


def launch_overlap(device, n, grid, count, fraction, d_max, diameter, x, overlap_count, overlap_first):
    """Build-time check, before a Model exists: over n particles given as arrays on device."""
    _launch(overlap.overlap, n, [grid.id, count, float(fraction), float(d_max), diameter, x], [overlap_count, overlap_first], device)


def launch_collision(model, grid, count, alpha, restitution, dt, x, v, x_out, v_out):
    _launch(collision.collision, model.capacity,
            [grid.id, count, model.params, float(alpha), float(restitution), dt, model.particle_kind, model.particle_body, model.particle_diameter,
             model.particle_volume, model.particle_density, x, v], [x_out, v_out], model.device)


def launch_damping(model, count, t_damp, tau, time, dt, v):
    _launch(damping.damping, model.capacity, [count, float(t_damp), float(tau), time, dt, model.particle_kind], [v], model.device)


def launch_contact_count(model, grid, count, contact_params, x, body_contacts):
    body_contacts.zero_()
    _launch(contact.contact_count, model.capacity,
            [grid.id, count, contact_params, model.particle_kind, model.particle_body, model.particle_diameter, x], [body_contacts], model.device)


def body_arrays(model, body_q, body_contacts):
    """The BodyArrays struct the contact kernels take."""
    b = contact.BodyArrays()
    b.particle_rest = model.particle_rest
    b.body_q = body_q
    b.body_mass = model.body_mass_array
    b.body_inv_inertia = model.body_inv_inertia
    b.body_contacts = body_contacts
    return b


def launch_contact(model, grid, count, contact_params, bodies, x, v, a_out):
    _launch(contact.contact, model.capacity,
            [grid.id, count, contact_params, model.particle_kind, model.particle_body, model.particle_diameter, model.particle_volume,
             model.particle_density, bodies, x, v], [a_out], model.device)


def launch_friction(model, grid, count, contact_params, dt, bodies, x, v, a_out):
    _launch(friction.friction, model.capacity,
            [grid.id, count, contact_params, dt, model.particle_kind, model.particle_body, model.particle_diameter, model.particle_volume,
             model.particle_density, bodies, x, v], [a_out], model.device)


def launch_rigid_sum(model, count, dt, body_q, body_v, body_w, v, a_contact, a_friction, body_mass, body_momentum, body_angular_momentum):
    body_mass.zero_()
    body_momentum.zero_()
    body_angular_momentum.zero_()
    _launch(rigid.rigid_sum, model.capacity,
            [count, dt, model.particle_body, model.particle_volume, model.particle_density, model.particle_rest, body_q, body_v, body_w, v, a_contact, a_friction],
            [body_mass, body_momentum, body_angular_momentum], model.device)


def launch_rigid_update(model, dt, body_q, body_v, body_w, body_L, body_mass, body_momentum, body_angular_momentum,
                        body_q_new, body_v_new, body_w_new, body_L_new):
    _launch(rigid.rigid_update, model.body_count,
            [dt, model.body_inv_inertia, body_q, body_v, body_w, body_L, body_mass, body_momentum, body_angular_momentum],
            [body_q_new, body_v_new, body_w_new, body_L_new], model.device)


def launch_rigid_scatter(model, count, body_q_new, body_v_new, body_w_new, x_new, v_new):
    _launch(rigid.rigid_scatter, model.capacity, [count, model.particle_body, model.particle_rest, body_q_new, body_v_new, body_w_new],
            [x_new, v_new], model.device)


def launch_body_commit(model, guard_key, body_q_new, body_v_new, body_w_new, body_L_new, body_q, body_v, body_w, body_L):
    _launch(rigid.body_commit, model.body_count, [guard_key, body_q_new, body_v_new, body_w_new, body_L_new], [body_q, body_v, body_w, body_L],
            model.device)


def launch_body_pressure(model, grid, count, x, p):
    """p is read (water particles) and written (body particles): see kernels/body_pressure.py."""
    _launch(body_pressure.body_pressure, model.capacity, [grid.id, count, model.params, model.particle_kind, model.particle_diameter, x],
            [p], model.device)


def _particle_outputs(model, state):
    return [model.particle_kind, model.particle_diameter, model.particle_volume, model.particle_density, model.particle_body, model.particle_id,
            model.particle_rest, state.particle_x, state.particle_v, state.particle_p, state.particle_n]


def launch_inflow(model, state, guard_key, count_before, release_x, buffer_length, velocity):
    """Soluble moving wall: move the buffer, turn particles past release_x into water (kernels/inflow.py)."""
    _launch(inflow.snapshot_count, 1, [state.particle_count], [count_before], model.device)
    _launch(inflow.inflow, model.capacity,
            [count_before, guard_key, state.dt, float(release_x), float(buffer_length), wp.vec3(*velocity), model.capacity],
            _particle_outputs(model, state) + [state.particle_count, state.counters, guard_key], model.device)


def launch_outflow(model, state, guard_key, x_out, z_out, x_far, x_back, y_lo, y_hi, z_floor):
    _launch(outflow.outflow, model.capacity,
            [state.particle_count, guard_key, float(x_out), float(z_out), float(x_far), float(x_back), float(y_lo), float(y_hi), float(z_floor), 4.0 * model.d_max, model.particle_id, state.body_q],
            [model.particle_kind, model.particle_body, state.particle_x, state.particle_v, state.particle_p, state.counters], model.device)


def launch_feeder(model, state, guard_key, release_time, release_q, release_v, release_extent, surface_ref, template_kind, template_diameter,
                  template_rest, density, probe_top, probe_blocked, feed):
    n = template_kind.shape[0]
    probe_top.fill_(-1.0e30)
    probe_blocked.zero_()
    _launch(feeder.feeder_probe, model.capacity, [state.particle_count, state.counters, release_q, release_extent, model.particle_kind,
                                                   model.particle_diameter, state.particle_x], [probe_top, probe_blocked], model.device)
    _launch(feeder.feeder_claim, 1, [state.time, guard_key, release_time, release_q, release_v, probe_top, probe_blocked, float(surface_ref), int(n),
                                     model.capacity],
            [state.particle_count, state.counters, state.body_q, state.body_v, state.body_w, state.body_L, feed, guard_key], model.device)
    _launch(feeder.feeder_place, n, [feed, state.body_q, release_v, template_kind, template_diameter, template_rest, float(density)],
            _particle_outputs(model, state), model.device)


def launch_column_level(model, count, x0, y0, d, nx, ny, z_bed, x, col_top, col_sum):
    """Per-column water tops, then the water and log volume below them (kernels/channel_gauges.py)."""
    col_top.fill_(-1.0e30)
    col_sum.zero_()
    _launch(channel_gauges.column_top, model.capacity, [count, float(x0), float(y0), float(d), int(nx), int(ny), model.particle_kind,
                                                         model.particle_diameter, x], [col_top], model.device)
    _launch(channel_gauges.column_fill, model.capacity, [count, float(x0), float(y0), float(d), int(nx), int(ny), float(z_bed), model.particle_kind,
                                                          model.particle_volume, x, col_top], [col_sum], model.device)


def launch_section_flux(model, count, x_s, length, y0, y1, x, v, flux):
    flux.zero_()
    _launch(channel_gauges.section_flux, model.capacity, [count, float(x_s), float(length), float(y0), float(y1), model.particle_kind,
                                                           model.particle_volume, x, v], [flux], model.device)


def launch_projected_area(model, count, x0, x1, y0, z0, d, ny, nz, x, cell_mark, body_in_range):
    cell_mark.zero_()
    body_in_range.zero_()
    _launch(channel_gauges.projected_area, model.capacity, [count, float(x0), float(x1), float(y0), float(z0), float(d), int(ny), int(nz),
                                                             model.particle_kind, model.particle_body, x], [cell_mark, body_in_range], model.device)


def launch_deck_force(model, grid, count, contact_params, mode, id_lo, id_hi, x, p, p_min, out, ref=(0.0, 0.0, 0.0)):
    """Force and moment on the solid of particle ids [id_lo, id_hi) (kernels/deck_force.py): ``out``
    [4] vec3 is zeroed, then gets the water's and the bodies' force (N) and their moments (N m)
    about ``ref`` (m, model frame); an ``out`` of 2 entries gets the two forces only."""
    out.zero_()
    _launch(deck_force.deck_force, model.capacity, [grid.id, count, model.params, contact_params, int(mode), int(id_lo), int(id_hi), model.particle_kind,
                                                     model.particle_id, model.particle_diameter, model.particle_volume, x, p, p_min,
                                                     wp.vec3(*(float(v) for v in ref))], [out], model.device)

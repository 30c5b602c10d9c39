"""Solid contact between bodies and walls (kernels/contact.py): contact pairs per body, then the
contact acceleration of body particles on x(t+dt)."""

from __future__ import annotations

import math

import warp as wp

from ..kernels import contact
from .base import Term, launch_pairs, struct


def contact_params(model, cfg):
    """The ContactParams struct of the contact and friction stages."""
    cp = contact.ContactParams()
    cp.pressure_scale = cfg.contact_stiffness * cfg.rho0 * model.sound_speed**2
    cp.area_factor = cfg.friction_gamma * math.pi
    cp.damping_ratio = cfg.contact_damping
    cp.mu = cfg.friction_mu
    cp.query_radius = 1.1 * model.d_max  # contact distances are at most d_max (10 % over it; the grid slack covers the move from x(t))
    return cp


def body_arrays(model, body_q, body_contacts):
    """The BodyArrays struct the contact kernels take."""
    return struct(contact.BodyArrays, particle_rest=model.particle_rest, body_q=body_q, body_mass=model.body_mass_array,
                  body_inv_inertia=model.body_inv_inertia, body_contacts=body_contacts)


def contact_fields(model, count, contact_params, bodies, x, v=None, dt=None, grid_slack=None):
    """The fields of the contact-count, contact and friction kernels' Inputs, but the particle
    record (v, read by contact and friction, defaults to x; dt, read by friction, to a zero step:
    which allocates, outside a step)."""
    if dt is None:
        dt = wp.zeros(2, dtype=float, device=model.device)
    return dict(count=count, params=contact_params, dt=dt, bodies=bodies, x=x, v=v if v is not None else x, grid_slack=grid_slack)


def launch_contact_count(model, grid, count, contact_params, x, body_contacts, bodies=None, dt=None, grid_slack=None):
    """N_b of each body into body_contacts (zeroed first). bodies (BodyArrays, not read) and dt
    (not read) are allocated when not given."""
    body_contacts.zero_()
    if bodies is None:
        bodies = body_arrays(model, wp.zeros(1, dtype=wp.transform, device=model.device), body_contacts)
    launch_pairs(model, contact.contact_count, grid, None, dict(body_contacts=body_contacts), **contact_fields(model, count, contact_params, bodies, x, dt=dt,
                                                                                                         grid_slack=grid_slack))


def launch_contact(model, grid, count, contact_params, bodies, x, v, a_out, dt=None, grid_slack=None):
    launch_pairs(model, contact.contact, grid, None, dict(a=a_out), **contact_fields(model, count, contact_params, bodies, x, v, dt, grid_slack))


def _count(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_contact_count(m, solver.grid, s.particle_count, solver.contact_params, b.particle_x_new, b.body_contacts,
                                        solver.body_arrays, s.dt, b.grid_slack_new)


def _contact(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_contact(m, solver.grid, s.particle_count, solver.contact_params, solver.body_arrays, b.particle_x_new,
                                  b.particle_v_new, b.particle_a_contact, s.dt, b.grid_slack_new)


def has_bodies(solver):
    return bool(solver.model.body_count)


COUNT = Term("contact_count", has_bodies, _count, reads=("grid:particle_x", "grid_slack_new", "particle_x_new"), writes=("body_contacts",),
             modules=(contact,))
"""(The grid is x(t)'s, queried around x(t + dt) widened by grid_slack_new: terms/grid.py.)"""
TERM = Term("contact", has_bodies, _contact, reads=("grid:particle_x", "grid_slack_new", "particle_x_new", "particle_v_new", "body_q", "body_contacts"),
            writes=("particle_a_contact",), modules=(contact,))

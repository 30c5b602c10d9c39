"""Friction at the solid contacts (kernels/friction.py, eq. 9)."""

from __future__ import annotations

from ..kernels import contact, friction
from ..launch import launch
from .base import Term, struct
from .contact import contact_inputs


def launch_friction(model, grid, count, contact_params, dt, bodies, x, v, a_out):
    launch(friction.friction, model.capacity, [grid.id, model.nbr(None), contact_inputs(model, count, contact_params, bodies, x, v, dt)],
           [struct(contact.Outputs, a=a_out)], model.device)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_friction(m, solver.grid, s.particle_count, solver.contact_params, s.dt, solver.body_arrays, b.particle_x_new,
                                   b.particle_v_new, b.particle_a_friction)


TERM = Term("friction", lambda s: bool(s.model.body_count) and s.config.friction_mu > 0.0, _make,
            reads=("grid:particle_x_star", "dt", "particle_x_new", "particle_v_new", "body_q", "body_contacts"), writes=("particle_a_friction",),
            modules=(friction,))

"""Friction at the solid contacts (kernels/friction.py, eq. 9)."""

from __future__ import annotations

from ..kernels import friction
from .base import Term, launch_pairs
from .contact import contact_fields


def launch_friction(model, grid, count, contact_params, dt, bodies, x, v, a_out, grid_slack=None):
    launch_pairs(model, friction.friction, grid, None, dict(a=a_out), **contact_fields(model, count, contact_params, bodies, x, v, dt, grid_slack))


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_friction(m, solver.grid, s.particle_count, solver.contact_params, s.dt, solver.body_arrays, b.particle_x_new,
                                   b.particle_v_new, b.particle_a_friction, b.grid_slack_new)


TERM = Term("friction", lambda s: bool(s.model.body_count) and s.config.friction_mu > 0.0, _make,
            reads=("grid:particle_x", "grid_slack_new", "dt", "particle_x_new", "particle_v_new", "body_q", "body_contacts"), writes=("particle_a_friction",),
            modules=(friction,))

"""Body particles take the water's pressure around them (kernels/body_pressure.py)."""

from __future__ import annotations

from ..kernels import body_pressure
from .base import Term, launch_pairs


def launch_body_pressure(model, grid, count, x, p, grid_slack=None):
    """p is read (water particles) and written (body particles): see kernels/body_pressure.py."""
    launch_pairs(model, body_pressure.body_pressure, grid, None, dict(p=p), count=count, x=x, p=p, grid_slack=grid_slack)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_body_pressure(m, solver.grid, s.particle_count, b.particle_x_star, b.particle_p_new, b.grid_slack_star)


TERM = Term("body_pressure", lambda s: bool(s.model.body_count) and "fluid" in s.model.kinds_present, _make,
            reads=("grid:particle_x", "grid_slack_star", "particle_x_star", "particle_p_new"), writes=("particle_p_new",), modules=(body_pressure,))

"""Body particles take the water's pressure around them (kernels/body_pressure.py)."""

from __future__ import annotations

from ..kernels import body_pressure
from ..launch import launch
from .base import Term, struct


def launch_body_pressure(model, grid, count, x, p):
    """p is read (water particles) and written (body particles): see kernels/body_pressure.py."""
    inp = struct(body_pressure.Inputs, count=count, params=model.params, props=model.particles, x=x, p=p)
    launch(body_pressure.body_pressure, model.capacity, [grid.id, model.nbr(None), inp], [struct(body_pressure.Outputs, p=p)], model.device)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_body_pressure(m, solver.grid, s.particle_count, b.particle_x_star, b.particle_p_new)


TERM = Term("body_pressure", lambda s: bool(s.model.body_count) and "fluid" in s.model.kinds_present, _make,
            reads=("grid:particle_x_star", "particle_x_star", "particle_p_new"), writes=("particle_p_new",), modules=(body_pressure,))

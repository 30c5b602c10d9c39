"""p_hat, the local minimum pressure of the standard gradient (kernels/pressure_min.py)."""

from __future__ import annotations

from ..kernels import pressure_min
from ..launch import launch
from .base import Term, struct, with_list


def launch_pressure_min(model, grid, count, x, p, p_min_out, nbr=None):
    inp = struct(pressure_min.Inputs, count=count, params=model.params, props=model.particles, x=x, p=p)
    launch(pressure_min.pressure_min, model.capacity, [grid.id, model.nbr(nbr), inp], [struct(pressure_min.Outputs, p_hat=p_min_out)], model.device)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_pressure_min(m, solver.grid, s.particle_count, b.particle_x_star, b.particle_p_new, b.particle_p_hat, solver.neighbors)


TERM = Term("pressure_min", lambda s: s.config.pressure_gradient == "standard", _make,
            reads=lambda s: with_list(s, "grid:particle_x_star", "particle_x_star", "particle_p_new"), writes=("particle_p_hat",),
            modules=(pressure_min,))

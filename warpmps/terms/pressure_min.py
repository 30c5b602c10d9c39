"""p_hat, the local minimum pressure of the standard gradient (kernels/pressure_min.py)."""

from __future__ import annotations

from ..kernels import pressure_min
from .base import Term, launch_pairs, with_list


def launch_pressure_min(model, grid, count, x, p, p_min_out, nbr=None, grid_slack=None):
    launch_pairs(model, pressure_min.pressure_min, grid, nbr, dict(p_hat=p_min_out), count=count, x=x, p=p, grid_slack=grid_slack)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_pressure_min(m, solver.grid, s.particle_count, b.particle_x_star, b.particle_p_new, b.particle_p_hat, solver.neighbors,
                                       b.grid_slack_star)


TERM = Term("pressure_min", lambda s: s.config.pressure_gradient == "standard", _make,
            reads=lambda s: with_list(s, "grid:particle_x", "grid_slack_star", "particle_x_star", "particle_p_new"), writes=("particle_p_hat",),
            modules=(pressure_min,))

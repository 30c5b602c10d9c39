"""Number density n* on x* (kernels/number_density.py, eq. 8)."""

from __future__ import annotations

from ..kernels import number_density
from .base import Term, always, launch_pairs, with_list


def launch_number_density(model, grid, count, x, n_out, nbr=None, grid_slack=None):
    """grid_slack: how far x may be from the positions the grid was built on (float [1], m; None: 0)."""
    launch_pairs(model, number_density.number_density, grid, nbr, dict(n=n_out), count=count, x=x, grid_slack=grid_slack)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_number_density(m, solver.grid, s.particle_count, b.particle_x_star, b.particle_n_new, solver.neighbors, b.grid_slack_star)


TERM = Term("number_density", always, _make, reads=lambda s: with_list(s, "grid:particle_x", "grid_slack_star", "particle_x_star"),
            writes=("particle_n_new",), modules=(number_density,))

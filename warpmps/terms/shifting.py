"""Particle shifting (kernels/shifting.py): a demonstration of a term added in its own module, off
by default. Switch it on with ``SolverConfig(term_options={"shifting": {"coefficient": 0.01}})``."""

from __future__ import annotations

from dataclasses import dataclass

from ..config import check_fields, check_range
from ..kernels import shifting
from .base import Term, launch_pairs, with_list


@dataclass(frozen=True)
class ShiftingOptions:
    """Options of the particle-shifting term.

    Attributes:
        coefficient: C of dx = -C d^2 <grad c>; 0: no shifting stage.
    """

    coefficient: float = 0.0

    def __post_init__(self):
        check_fields(self)
        check_range("term_options['shifting']['coefficient']", self.coefficient, 0.0, 0.5)


def launch_shifting(model, grid, count, coefficient, x_star, n_star, x_new, nbr=None, grid_slack=None):
    launch_pairs(model, shifting.shifting, grid, nbr, dict(x_new=x_new), count=count, coefficient=float(coefficient), x=x_star, n=n_star,
                 grid_slack=grid_slack)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    c = solver.term_options["shifting"].coefficient
    return lambda: launch_shifting(m, solver.grid, s.particle_count, c, b.particle_x_star, b.particle_n_new, b.particle_x_new, solver.neighbors,
                                   b.grid_slack_star)


TERM = Term("shifting", lambda s: s.term_options["shifting"].coefficient > 0.0, _make,
            reads=lambda s: with_list(s, "grid:particle_x", "grid_slack_star", "particle_x_star", "particle_n_new", "particle_x_new"),
            writes=("particle_x_new",), modules=(shifting,), options=ShiftingOptions)

"""Hash-grid builds: the grid the pair passes query, on the positions each pass sums over."""

from __future__ import annotations

from .base import Term


def _grid(name, positions, needed):
    def make(solver):
        grid, cell = solver.grid, solver.cell_size
        arr = solver.array(positions)
        return lambda: grid.build(arr, cell)

    return Term(name, needed, make, reads=(positions,), writes=("grid:" + positions,))


GRID_X = _grid("grid", "particle_x", lambda s: s.config.nu > 0.0 or s.neighbors.use or s.config.collision == "on")
"""On x(t): for viscosity, the neighbour-list build and the collision pass (which queries it
around the predicted positions, widened by the largest predictor displacement: terms/collision.py)."""
GRID_STAR = _grid("grid_star", "particle_x_star", lambda s: True)
"""On x*: for the passes on x* (where the neighbour list does not hold) and the solid passes."""

"""Collision model on the predicted state (kernels/collision.py): (x_pred, u_pred) -> (x*, u*).

The pass queries the step's hash grid of x(t) (``grid``), widened by the largest predictor
displacement, so the step builds no grid on the predicted positions."""

from __future__ import annotations

import warp as wp

from ..buffers import Buffer
from ..kernels import collision
from .base import Term, launch_pairs
from .grid import launch_displacement_max


def launch_collision(model, grid, count, alpha, restitution, dt, x, v, x_out, v_out, x_grid=None, grid_slack=None):
    """x_grid: the positions the grid was built on (None: x itself, no widening); grid_slack: a
    float [1] scratch array for their largest distance from x (allocated here when None)."""
    if x_grid is not None:
        if grid_slack is None:
            grid_slack = wp.zeros(1, dtype=float, device=model.device)
        launch_displacement_max(model, count, x_grid, x, grid_slack)
    launch_pairs(model, collision.collision, grid, None, dict(x=x_out, v=v_out), count=count, alpha=float(alpha), restitution=float(restitution),
                 dt=dt, x=x, v=v, grid_slack=grid_slack)


def _make(solver):
    m, s, b, cfg = solver.model, solver.state, solver.buffers, solver.config
    return lambda: launch_collision(m, solver.grid, s.particle_count, cfg.collision_distance, cfg.restitution, s.dt,
                                    b.particle_x_pred, b.particle_v_pred, b.particle_x_star, b.particle_v_star,
                                    x_grid=s.particle_x, grid_slack=b.grid_slack_pred)


TERM = Term("collision", lambda s: s.config.collision == "on", _make,
            reads=("grid:particle_x", "particle_x", "dt", "particle_x_pred", "particle_v_pred"),
            writes=("grid_slack_pred", "particle_x_star", "particle_v_star"), modules=(collision,),
            buffers=(Buffer("grid_slack_pred", float, 1, "the largest predictor displacement, the collision query's widening (m)"),))

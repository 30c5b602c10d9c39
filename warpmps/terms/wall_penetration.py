"""No wall penetration (kernels/wall_penetration.py): water particles whose position at t + dt lies
inside a wall or dummy cell are put back on the surface of the solid. Each correction is counted
in the step's tally (``step_wall_corrections``, one per member), which the ``wall_corrections``
stage after the commit adds to ``counters["wall_corrections"]`` unless the guard tripped. The
term runs in every scene with water and walls (``wall_penetration = "on"``)."""

from __future__ import annotations

import warp as wp

from ..buffers import Buffer
from ..kernels import wall_penetration
from ..launch import launch
from .base import Term, launch_pairs, with_list

BUFFERS = (Buffer("step_wall_corrections", wp.int32, ("members", 1), "wall-penetration corrections of member m (0 alone) this step"),)


def launch_wall_penetration(model, grid, count, x_star, x_new, v_new, corrections, nbr=None):
    """corrections: int32 [M] (one per member of a batch, [1] alone), += the number of particles put
    back, per member; nbr: the step's neighbour list (None: the hash grid alone)."""
    launch_pairs(model, wall_penetration.wall_penetration, grid, nbr, dict(x_new=x_new, v_new=v_new, corrections=corrections), count=count,
                 x=x_star, x_new=x_new)


def launch_commit_corrections(model, guard_key, counters, step_corrections):
    """counters' wall corrections of each member += its step tally unless the guard tripped; the tally is zeroed."""
    launch(wall_penetration.commit_corrections, model.member_count, [guard_key], [counters, step_corrections], model.device)


def _needed(solver):
    kinds = solver.model.kinds_present
    return solver.config.wall_penetration == "on" and "fluid" in kinds and ("wall" in kinds or "dummy" in kinds)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_wall_penetration(m, solver.grid, s.particle_count, b.particle_x_star, b.particle_x_new, b.particle_v_new,
                                           b.step_wall_corrections, solver.neighbors)


def _count(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_commit_corrections(m, b.guard_key, s.counters, b.step_wall_corrections)


TERM = Term("wall_penetration", _needed, _make, reads=lambda s: with_list(s, "grid:particle_x", "particle_x_star", "particle_x_new", "particle_v_new"),
            writes=("particle_x_new", "particle_v_new", "step_wall_corrections"), modules=(wall_penetration,), buffers=BUFFERS)
COUNT = Term("wall_corrections", _needed, _count, reads=("guard_key", "step_wall_corrections"), writes=("counters", "step_wall_corrections"),
             modules=(wall_penetration,))

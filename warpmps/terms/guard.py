"""The guard (kernels/guard.py): non-finite, out of the domain or too fast -> trip key; the speed
maximum for the next dt."""

from __future__ import annotations

from ..kernels import guard
from ..launch import launch
from .base import Term, always


def launch_guard(model, count, speed_limit, x, v, p, speed_max, guard_key):
    launch(guard.guard, model.capacity, [count, model.domain_lo, model.domain_hi, float(speed_limit), model.particle_kind, x, v, p],
           [speed_max, guard_key], model.device)


def launch_speed_maximum(model, count, v, speed_max):
    launch(guard.speed_maximum, model.capacity, [count, model.particle_kind, v], [speed_max], model.device)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_guard(m, s.particle_count, solver.speed_limit, b.particle_x_new, b.particle_v_new, b.particle_p_new, b.speed_max, b.guard_key)


TERM = Term("guard", always, _make, reads=("particle_x_new", "particle_v_new", "particle_p_new"), writes=("speed_max", "guard_key"),
            modules=(guard,))

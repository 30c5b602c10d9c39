"""The step size, on the device (kernels/timestep.py)."""

from __future__ import annotations

from ..kernels import timestep
from ..launch import launch
from .base import Term, always


def launch_compute_dt(model, ts_params, time, time_end, guard_key, speed_max, dt):
    launch(timestep.compute_dt, 1, [ts_params, time, time_end, guard_key], [speed_max, dt], model.device)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_compute_dt(m, solver.ts_params, s.time, b.time_end, b.guard_key, b.speed_max, s.dt)


CLOCK = Term("clock", always, _make, reads=("time", "time_end", "guard_key", "speed_max"), writes=("speed_max", "dt"), modules=(timestep,))

"""Initial-state velocity relaxation, a = -u / tau until damping_time (kernels/damping.py)."""

from __future__ import annotations

from ..kernels import damping
from ..launch import launch
from .base import Term


def launch_damping(model, count, t_damp, tau, time, dt, v):
    launch(damping.damping, model.capacity, [count, float(t_damp), float(tau), time, dt, model.particle_kind], [v], model.device)


def _make(solver):
    m, s, b, cfg = solver.model, solver.state, solver.buffers, solver.config
    return lambda: launch_damping(m, s.particle_count, cfg.damping_time, cfg.damping_tau, s.time, s.dt, b.particle_v_new)


TERM = Term("damping", lambda s: s.config.damping_time > 0.0, _make, reads=("time", "dt", "particle_v_new"), writes=("particle_v_new",),
            modules=(damping,))

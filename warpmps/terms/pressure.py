"""Pressure from the equation of state, p = EOS(n*) (kernels/pressure.py)."""

from __future__ import annotations

from ..kernels import pressure
from ..launch import launch
from .base import Term, always


def launch_pressure(model, count, n, p_out):
    launch(pressure.pressure_eos, model.capacity, [count, model.params, model.particle_kind, n], [p_out], model.device)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_pressure(m, s.particle_count, b.particle_n_new, b.particle_p_new)


TERM = Term("pressure", always, _make, reads=("particle_n_new",), writes=("particle_p_new",), modules=(pressure,))

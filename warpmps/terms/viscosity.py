"""Viscosity, nu <lap u> on x(t) (kernels/viscosity.py, eq. 3-4)."""

from __future__ import annotations

from ..kernels import viscosity
from ..launch import launch
from .base import Term, struct, with_list


def launch_viscosity(model, grid, count, x, v, a_out, nbr=None):
    inp = struct(viscosity.Inputs, count=count, params=model.params, props=model.particles, x=x, v=v)
    launch(viscosity.viscosity, model.capacity, [grid.id, model.nbr(nbr), inp], [struct(viscosity.Outputs, a=a_out)], model.device)


def _make(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_viscosity(m, solver.grid, s.particle_count, s.particle_x, s.particle_v, b.particle_a_visc, solver.neighbors)


TERM = Term("viscosity", lambda s: s.config.nu > 0.0, _make, reads=lambda s: with_list(s, "grid:particle_x", "particle_x", "particle_v"),
            writes=("particle_a_visc",), modules=(viscosity,))

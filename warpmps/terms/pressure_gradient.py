"""Pressure acceleration a^p = -grad p / rho on x* (kernels/pressure_gradient.py, eq. 2)."""

from __future__ import annotations

from ..kernels import pressure_gradient
from .base import Term, always, launch_pairs, with_list

MODES = {"standard": 0, "symmetric": 1, "conservative": 2}


def launch_pressure_gradient(model, grid, count, mode, alpha_rho_c_d, x, v, p, p_min, a_out, nbr=None, grid_slack=None):
    """p_min (p_hat) is read in the standard mode (0) only; pass any float array otherwise."""
    launch_pairs(model, pressure_gradient.pressure_gradient, grid, nbr, dict(a=a_out), count=count, mode=int(mode), alpha_rho_c_d=float(alpha_rho_c_d),
                 d0=model.d0, x=x, v=v, p=p, p_hat=p_min, grid_slack=grid_slack)


def _make(solver):
    m, s, b, cfg = solver.model, solver.state, solver.buffers, solver.config
    mode = MODES[cfg.pressure_gradient]
    arcd = cfg.artificial_viscosity * cfg.rho0 * m.sound_speed * m.d0
    p_hat = b.particle_p_hat if mode == 0 else b.particle_p_new  # read in the standard mode only
    return lambda: launch_pressure_gradient(m, solver.grid, s.particle_count, mode, arcd, b.particle_x_star, b.particle_v_star,
                                            b.particle_p_new, p_hat, b.particle_a_pressure, solver.neighbors, b.grid_slack_star)


def _reads(solver):
    hat = ("particle_p_hat",) if solver.config.pressure_gradient == "standard" else ()
    return with_list(solver, "grid:particle_x", "grid_slack_star", "particle_x_star", "particle_v_star", "particle_p_new") + hat


TERM = Term("pressure_gradient", always, _make, reads=_reads, writes=("particle_a_pressure",), modules=(pressure_gradient,))

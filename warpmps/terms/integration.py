"""Predictor, corrector and commit (kernels/integration.py): the explicit predictor-corrector
scheme, u* = u + dt (nu lap u + g), x* = x + dt u*; u(t+dt) = u* + dt a^p, x(t+dt) = x* + dt^2 a^p."""

from __future__ import annotations

from ..kernels import integration, rigid
from ..launch import launch
from .base import Term, always


def launch_predictor(model, count, dt, time, x, v, a_visc, x_star, v_star):
    launch(integration.predictor, model.capacity, [count, model.params, dt, time, model.particle_kind, x, v, a_visc], [x_star, v_star], model.device)


def launch_corrector(model, count, dt, x_star, v_star, a_p, x_new, v_new):
    launch(integration.corrector, model.capacity, [count, dt, model.particle_kind, x_star, v_star, a_p], [x_new, v_new], model.device)


def launch_commit(model, count, guard_key, x_new, v_new, n_new, p_new, x, v, n, p):
    launch(integration.commit, model.capacity, [count, guard_key, x_new, v_new, n_new, p_new], [x, v, n, p], model.device)


def launch_advance_clock(model, guard_key, dt, time_end, x_new, v_new, time, step, trip_xv, trip_dt):
    launch(integration.advance_clock, 1, [guard_key, dt, time_end, x_new, v_new], [time, step, trip_xv, trip_dt], model.device)


def launch_body_commit(model, guard_key, body_q_new, body_v_new, body_w_new, body_L_new, body_q, body_v, body_w, body_L):
    from .rigid import body_state

    launch(rigid.body_commit, model.body_count, [guard_key, body_state(body_q_new, body_v_new, body_w_new, body_L_new)],
           [body_state(body_q, body_v, body_w, body_L)], model.device)


def _predicted(solver):
    """The predictor's output: before the collision pass when there is one, else x* itself."""
    return ("particle_x_pred", "particle_v_pred") if solver.config.collision == "on" else ("particle_x_star", "particle_v_star")


def _predictor(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    a_visc = b.get("particle_a_visc", solver.zero_vec3)
    x_out, v_out = (getattr(b, n) for n in _predicted(solver))
    return lambda: launch_predictor(m, s.particle_count, s.dt, s.time, s.particle_x, s.particle_v, a_visc, x_out, v_out)


def _corrector(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_corrector(m, s.particle_count, s.dt, b.particle_x_star, b.particle_v_star, b.particle_a_pressure,
                                    b.particle_x_new, b.particle_v_new)


def _commit(solver):
    m, s, b = solver.model, solver.state, solver.buffers

    def run():
        if m.body_count:
            launch_body_commit(m, b.guard_key, b.body_q_new, b.body_v_new, b.body_w_new, b.body_L_new, s.body_q, s.body_v, s.body_w, s.body_L)
        launch_commit(m, s.particle_count, b.guard_key, b.particle_x_new, b.particle_v_new, b.particle_n_new, b.particle_p_new,
                      s.particle_x, s.particle_v, s.particle_n, s.particle_p)
        launch_advance_clock(m, b.guard_key, s.dt, b.time_end, b.particle_x_new, b.particle_v_new, s.time, s.step, b.trip_xv, b.trip_dt)

    return run


def _commit_reads(solver):
    bodies = ("body_q_new", "body_v_new", "body_w_new", "body_L_new") if solver.model.body_count else ()
    return ("guard_key", "particle_x_new", "particle_v_new", "particle_n_new", "particle_p_new", "dt", "time_end") + bodies


PREDICTOR = Term("predictor", always, _predictor,
                 reads=lambda s: ("dt", "time", "particle_x", "particle_v") + (("particle_a_visc",) if s.config.nu > 0.0 else ()),
                 writes=_predicted, modules=(integration,))
"""(When nu = 0 the predictor reads a zero acceleration.)"""
CORRECTOR = Term("corrector", always, _corrector, reads=("dt", "particle_x_star", "particle_v_star", "particle_a_pressure"),
                 writes=("particle_x_new", "particle_v_new"), modules=(integration,))
COMMIT = Term("commit", always, _commit, reads=_commit_reads,
              writes=lambda s: ("particle_x", "particle_v", "particle_n", "particle_p", "time", "step", "trip_xv", "trip_dt")
              + (("body_q", "body_v", "body_w", "body_L") if s.model.body_count else ()),
              modules=lambda s: (integration, rigid) if s.model.body_count else (integration,))
"""Copy the new state over the old unless the guard tripped; advance the clock."""

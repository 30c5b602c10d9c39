"""The rigid bodies by shape matching (kernels/rigid.py, eq. 10-21): per-body sums, the body
update, and the body particles placed from the rest shape."""

from __future__ import annotations

from ..kernels import rigid
from ..launch import launch
from .base import Term, struct
from .contact import has_bodies


def sum_replicas(model, body_mass):
    """R, the partial sums per body that the sum arrays hold: their length over max(K, 1) (the
    Solver sizes them Model.body_sum_replicas per body; arrays of one per body give R = 1)."""
    slots = max(model.body_count, 1)
    if body_mass.shape[0] % slots:
        raise ValueError(f"body sum arrays of length {body_mass.shape[0]}: must be a multiple of the {slots} body slots")
    return body_mass.shape[0] // slots


def launch_rigid_sum(model, count, dt, body_q, body_v, body_w, v, a_contact, a_friction, body_mass, body_momentum, body_angular_momentum):
    body_mass.zero_()
    body_momentum.zero_()
    body_angular_momentum.zero_()
    launch(rigid.rigid_sum, model.capacity,
           [count, dt, model.particles, body_q, body_v, body_w, v, a_contact,
            a_friction, sum_replicas(model, body_mass)], [body_mass, body_momentum, body_angular_momentum], model.device)


def launch_rigid_update(model, dt, body_q, body_v, body_w, body_L, body_mass, body_momentum, body_angular_momentum,
                        body_q_new, body_v_new, body_w_new, body_L_new):
    launch(rigid.rigid_update, model.body_count, [dt, model.body_inv_inertia, body_state(body_q, body_v, body_w, body_L),
                                                  sum_replicas(model, body_mass), body_mass, body_momentum, body_angular_momentum],
           [body_state(body_q_new, body_v_new, body_w_new, body_L_new)], model.device)


def body_state(q, v, w, L):
    """The BodyState struct of the four body arrays."""
    return struct(rigid.BodyState, q=q, v=v, w=w, L=L)


def launch_rigid_scatter(model, count, body_q_new, body_v_new, body_w_new, x_new, v_new):
    launch(rigid.rigid_scatter, model.capacity, [count, model.particles, body_q_new, body_v_new, body_w_new],
           [x_new, v_new], model.device)


def _sum(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    a_friction = b.get("particle_a_friction", solver.zero_vec3)  # zero without friction
    return lambda: launch_rigid_sum(m, s.particle_count, s.dt, s.body_q, s.body_v, s.body_w, b.particle_v_new, b.particle_a_contact, a_friction,
                                    b.body_mass_sum, b.body_momentum, b.body_angular_momentum)


def _update(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_rigid_update(m, s.dt, s.body_q, s.body_v, s.body_w, s.body_L, b.body_mass_sum, b.body_momentum, b.body_angular_momentum,
                                       b.body_q_new, b.body_v_new, b.body_w_new, b.body_L_new)


def _scatter(solver):
    m, s, b = solver.model, solver.state, solver.buffers
    return lambda: launch_rigid_scatter(m, s.particle_count, b.body_q_new, b.body_v_new, b.body_w_new, b.particle_x_new, b.particle_v_new)


SUM = Term("rigid_sum", has_bodies, _sum,
           reads=lambda s: ("dt", "body_q", "body_v", "body_w", "particle_v_new", "particle_a_contact")
           + (("particle_a_friction",) if s.config.friction_mu > 0.0 else ()),
           writes=("body_mass_sum", "body_momentum", "body_angular_momentum"), modules=(rigid,))
UPDATE = Term("rigid_update", has_bodies, _update, reads=("dt", "body_q", "body_v", "body_w", "body_L", "body_mass_sum", "body_momentum",
                                                          "body_angular_momentum"),
              writes=("body_q_new", "body_v_new", "body_w_new", "body_L_new"), modules=(rigid,))
SCATTER = Term("rigid_scatter", has_bodies, _scatter, reads=("body_q_new", "body_v_new", "body_w_new"), writes=("particle_x_new", "particle_v_new"),
               modules=(rigid,))

"""The step's buffers: each has one name and one role for the whole step.

A term of the step (:mod:`warpmps.terms`) declares the buffers it reads and writes by these names;
the Solver allocates each buffer that a term of the scene's step declares, once, and checks that
every buffer read is written earlier in the step (or holds over from the previous step). Names
and units (SI) are those of :data:`CATALOGUE`; a term that needs a buffer no other term uses
declares it in its own module (``Term.buffers``).

Besides these, a term may read the State's arrays (``particle_x``, ``particle_v``, ``particle_p``,
``particle_n``, ``body_q``, ``body_v``, ``body_w``, ``body_L``, ``dt``, ``time``, ``step``,
``particle_count``, ``counters``: they hold at the start of a step) and two structures of the
solver: ``grid:<positions>``, the hash grid built on those positions by a grid stage, and
``neighbors``, the step's neighbour list.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp


@dataclass(frozen=True)
class Buffer:
    """One step buffer: ``size`` "particles" (the capacity), "bodies" (max(K, 1)), "body_sums"
    (max(K, 1) R, R = Model.body_sum_replicas), ("members", k)
    (k per member of a batch) or a fixed length; ``fill`` its initial value (or a tuple: one per element); ``carried`` True for a buffer whose value holds from one
    step to the next (it counts as written at the start of a step)."""

    name: str
    dtype: object
    size: object
    meaning: str
    fill: float = 0.0
    carried: bool = False


def _p(name, dtype, meaning, size="particles"):
    return Buffer(name, dtype, size, meaning)


def _b(name, dtype, meaning):
    return _p(name, dtype, meaning, "bodies")


def _s(name, dtype, meaning):
    """A per-body sum in R copies a body (Model.body_sum_replicas): body k's copies at k R .. k R + R - 1."""
    return _p(name, dtype, meaning, "body_sums")


CATALOGUE = {b.name: b for b in (
    _p("particle_a_visc", wp.vec3, "viscous acceleration nu <lap u> on x(t) (m/s^2)"),
    _p("particle_x_pred", wp.vec3, "the predictor's positions x + dt u*, before collisions (m; only with collisions)"),
    _p("particle_v_pred", wp.vec3, "the predictor's velocities u*, before collisions (m/s; only with collisions)"),
    _p("particle_x_star", wp.vec3, "predicted positions x* the pressure passes use (m)"),
    _p("particle_v_star", wp.vec3, "predicted velocities u* (m/s)"),
    _p("particle_n_new", float, "number density n* on x* (dimensionless), committed to particle_n"),
    _p("particle_p_new", float, "pressure p(n*) (Pa), committed to particle_p"),
    _p("particle_p_hat", float, "local minimum pressure p_hat (Pa; standard gradient only)"),
    _p("particle_a_pressure", wp.vec3, "pressure acceleration -grad p / rho on x* (m/s^2)"),
    _p("particle_x_new", wp.vec3, "positions at t + dt (m), committed to particle_x"),
    _p("particle_v_new", wp.vec3, "velocities at t + dt (m/s), committed to particle_v"),
    _p("particle_a_contact", wp.vec3, "solid contact acceleration of body particles (m/s^2)"),
    _p("particle_a_friction", wp.vec3, "friction acceleration of body particles (m/s^2)"),
    _b("body_contacts", wp.int32, "contact pairs of each body this step"),
    _s("body_mass_sum", float, "mass of each body's active particles (kg; R partial sums per body)"),
    _s("body_momentum", wp.vec3, "change of each body's momentum from its particles (kg m/s; R partial sums per body)"),
    _s("body_angular_momentum", wp.vec3, "change of each body's angular momentum (kg m^2/s; R partial sums per body)"),
    _b("body_q_new", wp.transform, "body poses at t + dt (m, quaternion), committed to body_q"),
    _b("body_v_new", wp.vec3, "body velocities at t + dt (m/s), committed to body_v"),
    _b("body_w_new", wp.vec3, "body angular velocities at t + dt (rad/s), committed to body_w"),
    _b("body_L_new", wp.vec3, "body angular momenta at t + dt (kg m^2/s), committed to body_L"),
    Buffer("speed_max", float, 1, "largest particle speed of the last step (m/s): sets the next dt", carried=True),
    Buffer("guard_key", wp.int32, 1, "guard trip key: cause * 2^28 + slot, NO_TRIP when none", fill=2147483647, carried=True),
    Buffer("time_end", wp.float64, 1, "the output time the clock must land on (s)", carried=True),
    Buffer("trip_xv", wp.vec3, 2, "position (m) and velocity (m/s) of the particle that tripped the guard", carried=True),
    Buffer("trip_dt", float, 1, "the step (s) in which the guard tripped", carried=True),
)}

STATE_NAMES = ("particle_x", "particle_v", "particle_p", "particle_n", "particle_count", "time", "step", "dt", "counters",
               "body_q", "body_v", "body_w", "body_L", "escaped_mass")
"""State arrays a term may read or write under these names (they hold at the start of a step)."""


class StepBuffers:
    """The allocated step buffers, as attributes (``buffers.particle_x_star``): only those the
    step's terms declare. ``names`` lists them; ``describe()`` gives each one's meaning."""

    def __init__(self, specs, capacity, body_slots, device, members=1, body_sum_replicas=1):
        self._specs = dict(specs)
        for b in self._specs.values():
            if isinstance(b.size, tuple):  # ("members", k): k per member of a batch
                n = b.size[1] * members
            else:
                n = {"particles": capacity, "bodies": body_slots, "body_sums": body_slots * body_sum_replicas}.get(b.size, b.size)
            if isinstance(b.fill, tuple):  # one value per element (per member's block)
                arr = wp.array(np.tile(np.asarray(b.fill), int(n) // len(b.fill)), dtype=b.dtype, device=device)
            elif b.fill == 0.0:
                arr = wp.zeros(int(n), dtype=b.dtype, device=device)
            else:
                arr = wp.full(int(n), b.fill, dtype=b.dtype, device=device)
            setattr(self, b.name, arr)

    @property
    def names(self):
        return list(self._specs)

    def __contains__(self, name):
        return name in self._specs

    def get(self, name, default=None):
        """The buffer called name, or default if the step has none."""
        return getattr(self, name) if name in self._specs else default

    def describe(self):
        """{name: meaning} of the allocated buffers."""
        return {n: b.meaning for n, b in self._specs.items()}


class StepOrderError(RuntimeError):
    """A term reads a buffer that no earlier term of the step writes."""


def check_order(stages):
    """Raise StepOrderError unless every buffer a stage reads is written earlier in the step, held
    over from the previous step, or the State's; a ``grid:<positions>`` read needs the grid's last
    build to be on those positions. stages: (name, reads, writes) in step order."""
    carried = {n for n, b in CATALOGUE.items() if b.carried}
    written = set(STATE_NAMES) | carried
    grid_on = None
    for name, reads, writes in stages:
        for r in reads:
            if r.startswith("grid:"):
                if grid_on != r[5:]:
                    raise StepOrderError(f"stage {name!r} reads the hash grid on {r[5:]}, but the grid was last built on "
                                         f"{grid_on or 'nothing'}: put a grid stage on {r[5:]} before it")
            elif r not in written:
                raise StepOrderError(f"stage {name!r} reads {r!r}, which no earlier stage of the step writes")
        for w in writes:
            if w.startswith("grid:"):
                grid_on = w[5:]
            written.add(w)


def declared_buffers(stages, extra=()):
    """The Buffer specs of every name a stage reads or writes that is a step buffer (State
    arrays, grids and the neighbour list are not): from the catalogue or a term's own specs."""
    specs = {b.name: b for b in extra}
    out = {}
    for _, reads, writes in stages:
        for n in list(reads) + list(writes):
            b = specs.get(n) or CATALOGUE.get(n)
            if b is not None:
                out[n] = b
    return out



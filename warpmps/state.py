"""State: what changes during a run. Arrays of shape [capacity]; slots [0, particle_count) active."""

from __future__ import annotations

import numpy as np
import warp as wp

from .kernels.outflow import PARKED_Z
from .kernels.particles import ParticleState
from .model import make_record, record_arrays, record_fields


COUNTERS = {"added": 0, "removed": 1, "inflow_to_fluid": 2, "fluid_removed": 3, "next_id": 4, "logs_released": 5, "pending_removed": 6,
            "escaped": 7, "wall_corrections": 8}
"""Index of each event counter in ``State.counters`` (particles added, removed, inflow particles
turned into water, water particles removed, the next free particle id, logs released by the feeder,
removed slots not yet compacted away, water particles removed as escapes: ``on_escape = "remove"``, water particles put back out of a
wall: kernels/wall_penetration.py)."""


N_COUNTERS = 16
"""Length of ``State.counters`` (room for more counters; checkpoints with fewer are padded)."""


class StateClock:
    """``time`` (s) and ``steps`` of ``self.state`` (a :class:`State`), read from its device: each
    read is a host sync. What a Simulation and a Batch report of their clock."""

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.state.time.numpy()[0])

    @property
    def steps(self) -> int:
        """Steps taken."""
        return int(self.state.step.numpy()[0])


class State:
    """Time-dependent arrays on the model's device.

    Attributes:
        particles (:class:`.kernels.particles.ParticleState`): the per-particle state record;
            the four arrays below are its fields (``particle_x`` is ``particles.x``, ...).
        particle_x (vec3, m): positions.
        particle_v (vec3, m/s): velocities.
        particle_p (float32, Pa): pressure of the last step.
        particle_n (float32): number density of the last step (dimensionless).
        particle_count (int32[1]): number of active particles.
        time (float64[1], s), step (int32[1]): clock, on the device.
        dt (float32[2], s): the last step taken, and that step before its clip at an output time.
        counters (int32[N_COUNTERS]): event counters on the device, see COUNTERS (a batch of M
            members: [M * N_COUNTERS], member m's from m * N_COUNTERS).
        escaped_mass (float64[1], kg): mass of the water particles removed as escapes (a batch:
            [M], one per member).
        body_q (transform [max(K, 1)]): each body's centre of mass (m) and orientation (unit
            quaternion x, y, z, w), body frame to world.
        body_v (vec3, m/s), body_w (vec3, rad/s): linear velocity of the centre of mass and
            angular velocity of each body; body_L (vec3, kg m^2/s): angular momentum about the
            centre of mass (world frame), omega = I^+ L.
    """

    def __init__(self, model, x, v, body_q=None, body_v=None, body_w=None, body_L=None):
        dev = model.device
        cap = model.capacity
        n = len(x)
        xs = np.zeros((cap, 3), dtype=np.float32)
        xs[:n] = x
        if cap > n:
            # Parked slots: spread far below the domain so that they never meet active particles.
            k = np.arange(cap - n)
            xs[n:, 0] = (k % 1024) * 4.0 * model.d_max
            xs[n:, 1] = (k // 1024) * 4.0 * model.d_max
            xs[n:, 2] = PARKED_Z
        vs = np.zeros((cap, 3), dtype=np.float32)
        vs[:n] = v
        self.particles = make_record(ParticleState, cap, {"x": xs, "v": vs}, dev)
        for name, _ in record_fields(ParticleState):  # state.particle_x, ...: the record's arrays
            setattr(self, "particle_" + name, getattr(self.particles, name))
        self.particle_count = wp.array([n], dtype=wp.int32, device=dev)
        self.time = wp.zeros(1, dtype=wp.float64, device=dev)
        self.step = wp.zeros(1, dtype=wp.int32, device=dev)
        self.dt = wp.zeros(2, dtype=float, device=dev)
        members = model.member_count
        counters = np.zeros(N_COUNTERS * members, np.int32)
        counters[COUNTERS["next_id"]] = cap  # a batch sets each member's own (warpmps.batch)
        self.counters = wp.array(counters, dtype=wp.int32, device=dev)
        self.escaped_mass = wp.zeros(members, dtype=wp.float64, device=dev)
        nb = max(model.body_count, 1)

        def body_array(a, width, dtype, fill):
            out = np.zeros((nb, width), np.float32)
            out[:] = fill
            if a is not None and model.body_count:
                out[: model.body_count] = np.asarray(a, np.float64).reshape(-1, width)
            return wp.array(out, dtype=dtype, device=dev)

        self.body_q = body_array(body_q, 7, wp.transform, (0, 0, 0, 0, 0, 0, 1))
        self.body_v = body_array(body_v, 3, wp.vec3, 0.0)
        self.body_w = body_array(body_w, 3, wp.vec3, 0.0)
        self.body_L = body_array(body_L, 3, wp.vec3, 0.0)

    def per_particle_arrays(self):
        """The arrays of the particle-state record (:class:`.kernels.particles.ParticleState`),
        permuted together when particles are reordered and saved by checkpoints."""
        return record_arrays(ParticleState, self.particles)

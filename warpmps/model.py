"""Model: per-particle static arrays and the constants derived once from the ideal lattice.

Arrays are sized to a capacity; ``State.particle_count`` says how many slots are active (slots
``[0, count)``), so particles can later be added (inflow, log feeder) or removed (outflow) without
allocating inside a step. The per-particle arrays are reordered together with the state's by
:meth:`warpmps.solver.Solver.reorder`; ``particle_id`` keeps each particle's stable id.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .kernels.common import MPSParams
from .kernels.particles import Particles

KIND_NAMES = {"fluid": 0, "wall": 1, "dummy": 2, "rigid": 3, "small_rigid": 4, "small_wall": 5, "inflow": 6, "removed": 7}
"""Particle kinds by name, and the integer code kernels use."""
KIND_BY_CODE = {v: k for k, v in KIND_NAMES.items()}


def record_fields(record_type):
    """(name, Warp dtype) of each array field of a per-particle record struct, in declaration order."""
    return [(name, var.type.dtype) for name, var in record_type.vars.items()]


def make_record(record_type, capacity, values, device):
    """A record_type struct whose arrays hold values[name] (numpy, [capacity] or [capacity, 3]),
    zeros for a field not in values."""
    rec = record_type()
    for name, dtype in record_fields(record_type):
        a = values.get(name)
        setattr(rec, name, wp.zeros(capacity, dtype=dtype, device=device) if a is None else wp.array(a, dtype=dtype, device=device))
    return rec


def record_arrays(record_type, record):
    """The arrays of a record_type struct instance, in declaration order."""
    return [getattr(record, name) for name, _ in record_fields(record_type)]


def weight_np(r, re):
    """Eq. 7 in NumPy: re / r - 1 for 0 < r < re, else 0."""
    r = np.asarray(r, dtype=np.float64)
    out = np.zeros_like(r)
    m = (r > 0) & (r < re)
    out[m] = re / r[m] - 1.0
    return out


BODY_SUM_SHARE = 256
"""Particles of one body per copy of its sums that ``rigid_sum`` aims at on CUDA."""
BODY_SUM_REPLICAS_MAX = 64


def body_sum_replicas(body_particle_max: int, cuda: bool) -> int:
    """R, the copies of each body's sums that ``rigid_sum`` spreads its atomic adds over (particle
    slot i adds into copy i mod R; ``rigid_update`` adds the R copies up). On CUDA every add to one
    address is serialised by the memory system, so a body of N particles costs about 7 N adds in a
    row; R = the power of two nearest above N / BODY_SUM_SHARE (at most BODY_SUM_REPLICAS_MAX)
    keeps that at a few hundred per address. On the CPU a kernel runs on one thread, there is no
    contention, and R = 1 keeps the summation order (and the step hashes) of a plain sum."""
    if not cuda or body_particle_max <= BODY_SUM_SHARE:
        return 1
    r = 1
    while r * BODY_SUM_SHARE < body_particle_max and r < BODY_SUM_REPLICAS_MAX:
        r *= 2
    return r


def lattice_constants(re_ratio: float, re_lap_ratio: float, dim: int = 3):
    """n0 and the Laplacian normalisation of an interior particle of the ideal cubic lattice.

    Returns (n0, n0_grad, lap_norm) with n0 = sum_j w(r_j, re_ratio), n0_grad = sum_j re_ratio / r_j
    (r_j < re_ratio) and lap_norm = sum_j r_j^2 w(r_j, re_lap_ratio), in units of the lattice spacing (so they hold for any diameter).
    """
    m = int(np.ceil(max(re_ratio, re_lap_ratio))) + 1
    axis = np.arange(-m, m + 1, dtype=np.float64)
    grids = np.meshgrid(*([axis] * dim), indexing="ij")
    r = np.sqrt(sum(g**2 for g in grids)).ravel()
    r = r[r > 0]
    n0 = float(weight_np(r, re_ratio).sum())
    n0_grad = float(np.where(r < re_ratio, re_ratio / r, 0.0).sum())
    lap_norm = float((r**2 * weight_np(r, re_lap_ratio)).sum())
    return n0, n0_grad, lap_norm


class Model:
    """Static description of a particle system on one device.

    Attributes (arrays have shape [capacity]):
        particles (:class:`.kernels.particles.Particles`): the per-particle record; the arrays
            below are its fields (``particle_kind`` is ``particles.kind``, ...).
        particle_kind (int32): kind code, see KIND_NAMES.
        particle_diameter (float32, m): d_i.
        particle_volume (float32, m^3): V_i = d_i^3.
        particle_density (float32, kg/m^3): rho_i in the momentum equation.
        particle_body (int32): rigid body index, -1 for none.
        particle_id (int32): stable particle id (unchanged by reordering).
        particle_rest (vec3, m): a body particle's offset from its body's centre of mass, in the
            body frame (zero for other particles).
        particle_member (int32): the member of a batch the particle belongs to (0 outside one);
            member_count, members (:class:`.kernels.neighbors.Members`): the batch's layout in
            the hash grid (one member: no offset).
        body_count: number of rigid bodies; body_mass (numpy [K], kg); body_inv_inertia
            (mat33 [max(K, 1)], 1/(kg m^2)): pseudo-inverse of the inertia tensor about the centre of
            mass, in the body frame. body_particles (numpy [K]): particles of each body once placed
            (the larger of those given, by the builder, which knows the bodies a feeder releases
            later, and those counted from ``body``); body_particle_max: the largest;
            body_sum_replicas: copies of the per-body sums (:func:`body_sum_replicas`).
        n0, lap_norm: ideal-lattice constants (dimensionless).
        d0 (m): reference diameter; params: the MPSParams struct passed to kernels.
        domain_lo, domain_hi (m): guard box.
    """

    def __init__(self, *, device, kind, diameter, density, body, capacity, d0, solver, sound_speed, domain_lo, domain_hi,
                 rest=None, body_mass=None, body_inv_inertia=None, body_particles=None, ids=None, member=None, layout=None):
        self.device = wp.get_device(device)
        n = len(kind)
        if capacity < n:
            raise ValueError(f"capacity = {capacity} must be at least the particle count {n}")
        self.capacity = int(capacity)
        self.initial_count = n
        self.d0 = float(d0)
        self.solver_config = solver
        self.sound_speed = float(sound_speed)
        self.kinds_present = {KIND_BY_CODE[int(k)] for k in np.unique(kind)}

        def padded(a, dtype, fill):
            out = np.full(self.capacity, fill, dtype=dtype)
            out[:n] = a
            return out

        d = padded(diameter, np.float32, d0)
        rest = np.zeros((n, 3)) if rest is None else np.asarray(rest, np.float64).reshape(n, 3)
        rest_padded = np.zeros((self.capacity, 3), np.float32)
        rest_padded[:n] = rest
        self.particles = make_record(Particles, self.capacity, {
            "kind": padded(kind, np.int32, KIND_NAMES["dummy"]),
            "diameter": d,
            "volume": d.astype(np.float64) ** 3,
            "density": padded(density, np.float32, solver.rho0),
            "body": padded(body, np.int32, -1),
            "id": np.arange(self.capacity, dtype=np.int32) if ids is None else padded(ids, np.int32, 0),
            "rest": rest_padded,
            "member": None if member is None else padded(member, np.int32, 0),
        }, self.device)
        for name, _ in record_fields(Particles):  # model.particle_kind, ...: the record's arrays
            setattr(self, "particle_" + name, getattr(self.particles, name))

        # rigid bodies
        self.body_count = 0 if body_mass is None else len(body_mass)
        nb = max(self.body_count, 1)  # arrays of length >= 1 so that they can be passed around
        bm = np.zeros(nb, np.float64)
        bi = np.zeros((nb, 3, 3), np.float32)
        if self.body_count:
            bm[: self.body_count] = body_mass
            bi[: self.body_count] = np.asarray(body_inv_inertia, np.float64).reshape(-1, 3, 3)
        self.body_mass = bm[: self.body_count].copy()
        owned = np.asarray(body, np.int64)
        counted = np.bincount(owned[owned >= 0], minlength=self.body_count)[: self.body_count] if np.any(owned >= 0) else np.zeros(self.body_count, np.int64)
        given = np.zeros(self.body_count, np.int64) if body_particles is None else np.asarray(body_particles, np.int64).reshape(-1)
        self.body_particles = np.maximum(counted, given)  # bodies released later have no particle yet: the builder says how many
        self.body_particle_max = int(self.body_particles.max()) if len(self.body_particles) else 0
        self.body_sum_replicas = body_sum_replicas(self.body_particle_max, self.device.is_cuda)
        self.body_mass_array = wp.array(bm.astype(np.float32), dtype=float, device=self.device)
        self.body_inv_inertia = wp.array(bi, dtype=wp.mat33, device=self.device)
        self.small_particles = bool(np.any(np.isin(kind, [KIND_NAMES["small_rigid"], KIND_NAMES["small_wall"]])))

        self.d_max = float(np.max(diameter)) if n else float(d0)
        self.n0, self.n0_grad, self.lap_norm = lattice_constants(solver.re_ratio, solver.re_lap_ratio)
        self.domain_lo = wp.vec3(*[float(v) for v in domain_lo])
        self.domain_hi = wp.vec3(*[float(v) for v in domain_hi])

        # a batch's members side by side (warpmps.batch): layout = dict(count, pitch, nx, ny, eps)
        from .kernels.neighbors import Members

        lay = layout or {"count": 1, "pitch": (0.0, 0.0, 0.0), "nx": 1, "ny": 1, "eps": 0.0}
        self.member_count = int(lay["count"])
        mem = Members()
        mem.count = self.member_count
        mem.member = self.particles.member
        mem.pitch = wp.vec3(*[float(v) for v in lay["pitch"]])
        mem.nx, mem.ny = int(lay["nx"]), int(lay["ny"])
        mem.eps = float(lay["eps"])
        self.members = mem

        p = MPSParams()
        p.dim = 3.0
        p.n0 = self.n0
        p.n0_grad = self.n0_grad
        p.lap_norm = self.lap_norm
        p.re_ratio = solver.re_ratio
        p.re_lap_ratio = solver.re_lap_ratio
        p.query_radius = solver.re_ratio * self.d_max
        p.lap_query_radius = solver.re_lap_ratio * self.d_max
        p.rho0 = solver.rho0
        p.sound_speed = self.sound_speed
        p.eos = 0 if solver.eos == "linear" else 1
        p.tait_gamma = solver.tait_gamma
        p.allow_tension = 1 if solver.allow_tension else 0
        p.beta = solver.beta
        p.nu = solver.nu
        p.gravity = wp.vec3(*solver.gravity)
        p.gravity_ramp = solver.gravity_ramp
        self.params = p

    def per_particle_arrays(self):
        """The arrays of the particle record (:class:`.kernels.particles.Particles`), permuted
        together when particles are reordered and saved by checkpoints."""
        return record_arrays(Particles, self.particles)

    def nbr(self, nbr=None):
        """nbr, or the disabled neighbour list of this device (the pair passes then query the grid)."""
        if nbr is not None:
            return nbr
        from .terms.neighbors import no_neighbor_list

        return no_neighbor_list(self.device)

    def kind_count(self, name: str) -> int:
        k = self.particle_kind.numpy()[: self.initial_count]
        return int(np.count_nonzero(k == KIND_NAMES[name]))

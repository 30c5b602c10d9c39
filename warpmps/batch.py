"""Batched members: several simulations of one case advanced together in one set of launches.

A small scene leaves most of a GPU idle (a kernel of 235k threads is about one wave of an H100).
:class:`Batch` puts the particles of several members (e.g. the seeds of a sweep) side by side in
one particle array, each in its own coordinates and tagged with its member, and steps them with
one :class:`warpmps.solver.Solver`: every kernel then has M times the threads.

- **No pair across members.** The hash grid holds member m's particles at x + o_m, on a lattice
  of offsets larger than the domain, and a grid query keeps only its own member's candidates
  (kernels/neighbors.py ``Members``); the neighbour list holds its own member alone. Positions
  themselves are never offset (a float32 ulp tens of metres from the origin is 8-16 times coarser).
- **One clock, exact.** The members must have the same d0, sound speed, viscosity, Courant numbers
  and speed limit, and courant * c >= courant_sound * speed_limit (the defaults: both 0.2, speed
  limit c). Then the flow term C_u d0 / u_max never sets dt (the guard stops any particle past the
  speed limit), so dt is the same alone and together, and each member takes the steps it would
  take alone. A batch that cannot share a clock is refused, naming the parameter.
- **Per member:** counters and particle ids, the log feeder's schedule, escapes, and fates and
  diagnostics: at each output time every member's particles are copied into that member's own
  :class:`warpmps.Simulation` (built as for a run alone, never stepped), whose diagnostics,
  fates, recorder and run file work as alone.
- **A guard trip retires one member.** The tripped step is committed for nobody; the tripped
  member is recorded (its last good state, its trip) and its particles removed, and the others
  redo the step and go on.

A member in a batch agrees with the same member run alone up to round-off: same step count; the
sums visit neighbours in another order (other cells, other slots), which changes the last bits,
and those grow over a run as any round-off perturbation does (tests/test_batch.py measures it).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time as _time

import numpy as np
import warp as wp

from .config import ConfigError
from .kernels import members as member_kernels
from .kernels.common import NO_TRIP
from .launch import launch
from .model import Model, record_fields
from .kernels.particles import ParticleState, Particles
from .progress import ProgressBar
from .solver import GuardTrip, Solver, cell_size, list_reach
from .state import N_COUNTERS, State, StateClock, COUNTERS

_BODY_ARRAYS = ("body_q", "body_v", "body_w", "body_L")


def _differs(a, b, what):
    """The name of the first field where dataclasses a and b differ, prefixed by what, or None."""
    for f in dataclasses.fields(a):
        if getattr(a, f.name) != getattr(b, f.name):
            return f"{what}.{f.name}"
    return None


def _emitter_key(e):
    owner = getattr(e, "__self__", None)  # setup.post_stages holds the emitters' bound stage methods
    return owner


def _sums_in_steps(d):
    """Diagnostic.sums_in_steps; for an object not derived from Diagnostic, whether it has a stage
    method of its own."""
    from .diagnostics import Diagnostic

    if isinstance(d, Diagnostic):
        return d.sums_in_steps
    return getattr(type(d), "stage", Diagnostic.stage) is not Diagnostic.stage


def check_members(sims):
    """Refuse (ConfigError) a list of Simulations that cannot run as one batch, naming the first
    reason; returns nothing."""
    from .emitters import Inflow, LogFeeder, Outflow

    from .simulation import Simulation

    if not sims:
        raise ConfigError("members: an empty list; allowed one or more Simulations of one case")
    for k, sim in enumerate(sims):
        if not isinstance(sim, Simulation):
            raise ConfigError(f"member {k} = {sim!r} is not a warpmps.Simulation: a batch's members are Simulations of one case")
    first = sims[0]
    seen = {}
    for k, sim in enumerate(sims):
        where = f"member {k}"
        if id(sim) in seen:
            raise ConfigError(f"{where} is member {seen[id(sim)]}'s Simulation: give each member its own")
        seen[id(sim)] = k
        if sim.device != first.device:
            raise ConfigError(f"{where} is on {sim.device}, member 0 on {first.device}: a batch runs on one device")
        if sim.case.name != first.case.name:
            raise ConfigError(f"{where} is case {sim.case.name!r}, member 0 {first.case.name!r}: a batch holds one case")
        if sim.steps != 0 or sim.time != 0.0 or sim.stopped is not None:
            raise ConfigError(f"{where} has already run (t = {sim.time:.6g} s): a batch starts its members at t = 0")
        diff = _differs(sim.model.solver_config, first.model.solver_config, "solver")
        if diff:
            raise ConfigError(f"{where}: {diff} differs from member 0's: the members of a batch share the solver settings")
        for name, a, b in (("d0", sim.model.d0, first.model.d0), ("sound_speed", sim.model.sound_speed, first.model.sound_speed),
                           ("the largest particle diameter", sim.model.d_max, first.model.d_max),
                           ("output_interval", sim.case.run.output_interval, first.case.run.output_interval)):
            if a != b:
                raise ConfigError(f"{where}: {name} = {a!r} differs from member 0's {b!r}: a batch shares one clock and one grid")
        for name in ("domain_lo", "domain_hi"):
            if tuple(getattr(sim.model, name)) != tuple(getattr(first.model, name)):
                raise ConfigError(f"{where}: its domain ({name}) differs from member 0's: a batch shares one guard box")
        for d in sim.diagnostics:
            if _sums_in_steps(d):
                raise ConfigError(f"{where}: the diagnostic {d.name!r} adds a stage to the step (it sums during steps); "
                                  "a batch takes its members' diagnostics at output times only: run this case alone")
        own = [_emitter_key(e) for e in sim.emitters]
        ref = [_emitter_key(e) for e in first.emitters]
        if [type(e) for e in own] != [type(e) for e in ref]:
            raise ConfigError(f"{where}: its emitters ({', '.join(type(e).__name__ for e in own) or 'none'}) differ from member 0's")
        for e, e0 in zip(own, ref):
            params, params0 = ({k: v for k, v in vars(x).items() if not k.startswith("_")} for x in (e, e0))
            if isinstance(e, (Inflow, Outflow)) and params != params0:
                bad = next(k for k in params0 if params.get(k) != params0[k])
                raise ConfigError(f"{where}: the {type(e).__name__.lower()}'s {bad} differs from member 0's: a batch shares inflow and outflow")
            elif isinstance(e, LogFeeder):
                why = e.same_kind(e0)
                if why:
                    raise ConfigError(f"{where}: {why} differs from member 0's (a batch's members may differ in their log schedule only)")
            elif not isinstance(e, (Inflow, Outflow, LogFeeder)):
                raise ConfigError(f"{where}: the emitter {type(e).__name__} has no batched form; run this case alone")
    cfg = first.model.solver_config
    if cfg.dt_mode != "fixed":
        c = first.model.sound_speed
        limit = cfg.speed_limit if cfg.speed_limit is not None else c
        if cfg.courant * c < cfg.courant_sound * limit:
            raise ConfigError(f"solver.courant = {cfg.courant} with speed_limit = {limit:.6g} m/s: the flow could set dt, which would then "
                              f"differ between members; a batch needs courant * c >= courant_sound * speed_limit "
                              f"(c = {c:.6g} m/s, courant_sound = {cfg.courant_sound}): allowed courant >= {cfg.courant_sound * limit / c:.6g}")


def member_layout(model, members, list_radius):
    """The lattice of grid offsets for ``members`` copies of model's domain (kernels/neighbors.py
    Members): members in the y-z plane, a pitch of the domain's size plus two list radii (m)."""
    lo = np.array(model.domain_lo, np.float64)
    hi = np.array(model.domain_hi, np.float64)
    size = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    pitch = size + 2.0 * list_radius + 4.0 * model.d_max
    ny = int(math.ceil(math.sqrt(members)))
    nz = int(math.ceil(members / ny))
    far = float(np.max(np.abs(np.concatenate([lo, hi]))) + np.max(pitch) * max(ny, nz))
    eps = 8.0 * far * 2.0 ** -23  # |x + o| <= far: the float32 rounding of a grid point and of a query centre, with room
    return {"count": int(members), "pitch": (0.0, float(pitch[1]), float(pitch[2])), "nx": 1, "ny": ny, "eps": eps}


class Batch(StateClock):
    """Members (fresh :class:`warpmps.Simulation` objects of one case, e.g. seeds) advanced together
    on one device; see the module docstring. ``run(duration, outputs=[Recorder per member])``
    returns each member's GuardTrip or None.

    Attributes: members (the Simulations, whose state is each member's at the last output time or
    trip), model, state, solver (the batch's), trips (per member: None or its GuardTrip),
    wall_time (s of stepping and sampling, shared by all members)."""

    def __init__(self, members, grid_dim=None):
        sims = list(members)
        check_members(sims)
        self.members = sims
        self.count = len(sims)
        first = sims[0]
        dev = first.device
        self.device = dev
        cfg = first.model.solver_config
        if not np.all(np.isfinite(np.array(first.model.domain_hi) - np.array(first.model.domain_lo))):
            raise ConfigError("the case has no finite domain box: a batch places its members by the domain's size")
        # the grid offsets keep members two list radii apart
        r_max, skin = list_reach(first.model.params, cfg)
        layout = member_layout(first.model, self.count, r_max + skin)
        # a hash grid with about eight cells for every member cell, so that members rarely share one
        if grid_dim is None:
            cell = cell_size(first.model.params, cfg)
            size = np.array(first.model.domain_hi) - np.array(first.model.domain_lo)
            cells = float(np.prod(np.maximum(np.ceil(size / cell), 1.0))) * self.count
            grid_dim = int(min(512, max(cfg.grid_dim, math.ceil((8.0 * cells) ** (1.0 / 3.0)))))
        bcfg = dataclasses.replace(cfg, grid_dim=grid_dim)  # SolverConfig checks a given one (an int in [8, 1024])

        # one particle array: every member's active slots, in member order, its own ids, bodies shifted
        fields = [name for name, _ in record_fields(Particles)]
        parts = {name: [] for name in fields}
        sparts = {name: [] for name, _ in record_fields(ParticleState)}
        self.body_base, self.body_counts, self.capacities = [], [], []
        base = 0
        body_mass, body_inv = [], []
        for k, sim in enumerate(sims):
            n = sim.particle_count
            self.capacities.append(sim.model.capacity)
            for name in fields:
                a = getattr(sim.model.particles, name).numpy()[:n].copy()
                if name == "body":
                    a = np.where(a >= 0, a + base, -1)
                if name == "member":
                    a[:] = k
                parts[name].append(a)
            for name in sparts:
                sparts[name].append(getattr(sim.state.particles, name).numpy()[:n].copy())
            self.body_base.append(base)
            self.body_counts.append(sim.model.body_count)
            if sim.model.body_count:
                body_mass.append(sim.model.body_mass)
                body_inv.append(sim.model.body_inv_inertia.numpy()[: sim.model.body_count])
            base += sim.model.body_count
        cat = {name: np.concatenate(v) for name, v in parts.items()}
        scat = {name: np.concatenate(v) for name, v in sparts.items()}
        capacity = int(sum(self.capacities))
        bodies = base
        self.model = Model(device=dev, kind=cat["kind"], diameter=cat["diameter"], density=cat["density"], body=cat["body"],
                           capacity=capacity, d0=first.model.d0, solver=bcfg, sound_speed=first.model.sound_speed,
                           domain_lo=tuple(first.model.domain_lo), domain_hi=tuple(first.model.domain_hi), rest=cat["rest"],
                           body_mass=np.concatenate(body_mass) if bodies else None,
                           body_inv_inertia=np.concatenate(body_inv) if bodies else None,
                           body_particles=np.concatenate([s.model.body_particles for s in sims]) if bodies else None,
                           ids=cat["id"], member=cat["member"], layout=layout)
        self.model.body_density = np.concatenate([getattr(s.model, "body_density", np.zeros(0)) for s in sims])  # kg/m^3 (the contact check)
        n_all = len(cat["kind"])
        self.model.particle_volume.assign(wp.array(np.pad(cat["volume"], (0, capacity - n_all)), dtype=float, device=dev))

        def bodies_of(name):
            if not bodies:
                return None
            return np.concatenate([getattr(s.state, name).numpy()[: s.model.body_count] for s in sims if s.model.body_count])

        self.state = State(self.model, scat["x"], scat["v"], *(bodies_of(n) for n in _BODY_ARRAYS))
        for name in ("p", "n"):
            arr = getattr(self.state.particles, name)
            arr.assign(wp.array(np.pad(scat[name], (0, capacity - n_all)), dtype=arr.dtype, device=dev))
        counters = np.concatenate([s.state.counters.numpy()[:N_COUNTERS] for s in sims])
        self.state.counters.assign(wp.array(counters, dtype=wp.int32, device=dev))
        self.state.escaped_mass.assign(wp.array(np.concatenate([s.state.escaped_mass.numpy()[:1] for s in sims]), dtype=wp.float64, device=dev))

        # the emitters: inflow and outflow as member 0's (the same for all), one feeder for every member's logs
        from .emitters import LogFeeder, feeder_stage

        post = []
        for j, e in enumerate(first.emitters):
            owner = _emitter_key(e)
            if isinstance(owner, LogFeeder):
                feeders = [_emitter_key(s.emitters[j]) for s in sims]
                post.append(lambda solver, feeders=feeders: feeder_stage(solver, feeders, self.body_base))
            else:
                post.append(e)
        self.solver = Solver(self.model, self.state, post_stages=post, preload=(member_kernels,))
        self.trips = [None] * self.count
        self.active = [True] * self.count
        self.wall_time = 0.0
        self.output_index = 0
        cap = capacity
        self._mask = wp.zeros(cap, dtype=wp.int32, device=dev)
        self._offsets = wp.zeros(cap, dtype=wp.int32, device=dev)
        self._compact = bool(post)

    # ------------------------------------------------------------------ members (time and steps: StateClock)
    def member_count(self, k) -> int:
        """Active (not removed) particles of member k now."""
        launch(member_kernels.member_mask, self.model.capacity, [self.state.particle_count, int(k), self.model.particles], [self._mask],
               self.device)
        wp.utils.array_scan(self._mask, self._offsets, inclusive=False)
        return int(self._offsets[-1:].numpy()[0] + self._mask[-1:].numpy()[0])

    def load(self, k):
        """Copy member k's particles, counters, bodies and clock into its own Simulation
        (``members[k]``), where its diagnostics, fates and outputs read them. Raises GuardTrip
        (cause "particle capacity exhausted") when the member holds more particles than its own
        capacity (it drew on the others' share of the batch's slots)."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < self.count:
            raise ConfigError(f"k = {k!r} is not a member of this batch: allowed 0..{self.count - 1}")
        sim = self.members[k]
        m, s, dev = self.model, self.state, self.device
        launch(member_kernels.member_mask, m.capacity, [s.particle_count, int(k), m.particles], [self._mask], dev)
        wp.utils.array_scan(self._mask, self._offsets, inclusive=False)
        n = int(self._offsets[-1:].numpy()[0] + self._mask[-1:].numpy()[0])
        if n > sim.model.capacity:
            raise GuardTrip(f"guard stopped member {k} at t = {self.time:.6g} s: particle capacity exhausted: it holds {n} particles, more "
                            f"than its {sim.model.capacity} slots; raise the case's capacity (capacity_factor) or shorten the run",
                            step=self.steps, time=self.time, particle=-1, cause="particle capacity exhausted", position=None, velocity=None,
                            member=k)
        launch(member_kernels.gather_member, m.capacity, [self._mask, self._offsets, int(self.body_base[k]), m.particles, s.particles],
               [sim.model.particles, sim.state.particles], dev)
        for name in ("particle_p_hat",):  # per-particle step buffers a diagnostic reads (the solid force's p_hat)
            if name in self.solver.buffers and name in sim.solver.buffers:
                launch(member_kernels.gather_float, m.capacity, [self._mask, self._offsets, getattr(self.solver.buffers, name)],
                       [getattr(sim.solver.buffers, name)], dev)
        launch(member_kernels.park_slots, sim.model.capacity, [n, 4.0 * sim.model.d_max], [sim.state.particles], dev)
        ss = sim.state
        ss.particle_count.fill_(n)
        c = s.counters.numpy()[k * N_COUNTERS:(k + 1) * N_COUNTERS].copy()
        c[COUNTERS["pending_removed"]] = 0  # the removed slots were not copied
        ss.counters.assign(wp.array(c, dtype=wp.int32, device=dev))
        wp.copy(ss.escaped_mass, s.escaped_mass, 0, k, 1)
        for name in ("time", "step", "dt"):
            wp.copy(getattr(ss, name), getattr(s, name))
        nb = self.body_counts[k]
        if nb:
            for name in _BODY_ARRAYS:
                wp.copy(getattr(ss, name), getattr(s, name), 0, self.body_base[k], nb)
        if sim.solver.neighbors.use:
            sim.solver.neighbors.stale.fill_(1)  # its own list was never built on these positions
        wp.copy(sim.solver.buffers.speed_max, self.solver.buffers.speed_max)
        sim.output_index = self.output_index

    def _retire(self, k, trip, outputs):
        """Member k stops with trip: its last good state goes to its Simulation (and its outputs,
        closed), its particles leave the batch. A member over its own capacity, whose particles
        no longer fit its arrays, keeps the state of its last output."""
        try:
            self.load(k)
        except GuardTrip:
            pass  # over its capacity: the trip being recorded says so already, or this one will
        sim = self.members[k]
        sim.stopped = trip
        self.trips[k] = trip
        self.active[k] = False
        if outputs is not None and outputs[k] is not None:
            outputs[k].close(sim)
        m, s = self.model, self.state
        launch(member_kernels.retire_member, m.capacity, [s.particle_count, int(k), 4.0 * m.d_max], [m.particles, s.particles, s.counters],
               self.device)
        c = s.counters.numpy().copy()
        c[k * N_COUNTERS + COUNTERS["logs_released"]] = 1 << 29  # its feeder releases no more logs (the member's record is taken)
        s.counters.assign(wp.array(c, dtype=wp.int32, device=self.device))

    def _capacity_trip(self, trip, outputs):
        """The batch's shared slots ran out (the step is committed for nobody): compact them, and
        retire the members holding more particles than their own capacity (they drew on the
        others' share); the others redo the step. If none does, the slots are truly full: every
        member stops with the trip."""
        self._clear_trip()
        self.solver.reorder()
        over = [k for k in range(self.count) if self.active[k] and self.member_count(k) > self.members[k].model.capacity]
        for k in over:
            n = self.member_count(k)
            self._retire(k, GuardTrip(f"guard stopped member {k} at t = {self.time:.6g} s: particle capacity exhausted: it holds {n} "
                                      f"particles, more than its {self.members[k].model.capacity} slots, and the batch's shared slots ran "
                                      f"out; raise the case's capacity (capacity_factor) or shorten the run", step=self.steps, time=self.time,
                                      particle=-1, cause="particle capacity exhausted", position=None, velocity=None, member=k), outputs)
        if not over:
            for k in range(self.count):
                if self.active[k]:
                    self._retire(k, trip, outputs)

    def _clear_trip(self):
        b = self.solver.buffers
        b.guard_key.fill_(NO_TRIP)
        if "escape_tally" in b:
            fill = np.tile(np.array([0, NO_TRIP], np.int32), self.count)
            b.escape_tally.assign(wp.array(fill, dtype=wp.int32, device=self.device))

    def _sample(self, outputs, on_output):
        if self._compact:  # drop removed slots at each output, as a run alone does (with emitters)
            self.solver.check_guard()
            self.solver.reorder()
        for k in range(self.count):
            if not self.active[k]:
                continue
            try:
                self.load(k)
            except GuardTrip as trip:
                self._retire(k, trip, outputs)
                continue
            sim = self.members[k]
            sim._sample()
            if outputs is not None and outputs[k] is not None:
                outputs[k].on_output(sim)
            if on_output is not None:
                on_output(k, sim)

    # ------------------------------------------------------------------ running
    def run(self, duration=None, progress=False, outputs=None, on_output=None):
        """Run every member for ``duration`` simulated seconds (default: the case's), sampling
        each at every output interval. outputs: None or one :class:`warpmps.Recorder` (or None)
        per member; on_output(k, sim) after member k's sample. Returns, per member, its
        GuardTrip or None; the members' Simulations hold their end states and series."""
        first = self.members[0]
        duration = first.case.run.duration if duration is None else duration
        if isinstance(duration, (bool, np.bool_)) or not isinstance(duration, numbers.Real):
            raise ConfigError(f"duration = {duration!r} must be a number of seconds > 0 (simulated time; None: the case's)")
        duration = float(duration)
        if not (math.isfinite(duration) and duration >= 1e-9):
            raise ConfigError(f"duration = {duration!r} is out of range: allowed [1e-09, inf) s")
        if outputs is not None and len(outputs) != self.count:
            raise ConfigError(f"outputs: {len(outputs)} given for {self.count} members; allowed one Recorder (or None) per member")
        interval = first.case.run.output_interval
        t_end = self.time + float(duration)
        if outputs is not None:
            for k, rec in enumerate(outputs):
                if rec is not None:
                    rec.open(self.members[k], t_end)
        bar = ProgressBar(t_end, label=f"{first.case.name} x{self.count}", start=self.time, enabled=progress)
        t0 = _time.perf_counter()
        solver = self.solver
        try:
            while any(self.active) and not solver.reached(self.time, t_end):
                target = min((self.output_index + 1) * interval, t_end)
                try:
                    solver.advance_to(target, on_progress=(lambda t, n: bar.update(t, self.steps, float(self.state.dt.numpy()[1]))) if progress else None)
                except GuardTrip as trip:
                    if trip.member is not None:
                        self._retire(trip.member, trip, outputs)
                    else:
                        self._capacity_trip(trip, outputs)
                    self._clear_trip()
                    continue
                if solver.reached(self.time, (self.output_index + 1) * interval):
                    self.output_index += 1
                self._sample(outputs, on_output)
        except BaseException:
            if outputs is not None:  # an interrupt or a failed write: the members' last checkpoints stand
                for k, rec in enumerate(outputs):
                    if rec is not None and self.active[k]:
                        rec.close(self.members[k], write=False)
            raise
        finally:
            self.wall_time += _time.perf_counter() - t0
            for sim in self.members:
                sim.wall_time = self.wall_time
        bar.close()
        if outputs is not None:
            for k, rec in enumerate(outputs):
                if rec is not None and self.active[k]:
                    rec.close(self.members[k])
        return list(self.trips)


MAX_AUTO_BATCH = 64
"""The largest batch chosen from the device memory (more members than that gain little: the
measured step time grows with the particle count once the kernels fill the card)."""


def auto_batch_size(sim, wanted, device=None):
    """How many members like ``sim`` (a fresh Simulation) to batch, at most ``wanted``: on a CUDA
    device, as many as fit in USABLE_FRACTION of its free memory, counting each member twice (its
    slots in the batch and its own Simulation, already allocated for the first) and the batch's
    hash grid; on the CPU, 1 (Warp's CPU kernels run on one core: a batch shares no work there,
    so members run one after another, or in worker processes)."""
    from . import memory

    if isinstance(wanted, (bool, np.bool_)) or not isinstance(wanted, (int, np.integer)) or wanted < 1:
        raise ConfigError(f"wanted = {wanted!r} must be an integer >= 1 (the most members to batch)")
    dev = wp.get_device(device or sim.device)
    if not dev.is_cuda:
        return 1
    per = memory.device_bytes_per_particle(sim.model.solver_config.neighbor_list_size) * sim.model.capacity
    grid = 8 * 512 ** 3
    free = memory.device_available(dev) * memory.USABLE_FRACTION - grid
    n = 1 + int(max(free - per, 0.0) // (2 * per))
    return max(1, min(int(wanted), n, MAX_AUTO_BATCH))

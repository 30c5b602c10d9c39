"""Explicit-MPS solver: the step of the method as an ordered list of terms, built from the scene.

:data:`STEP` below is the step script: the terms of the method in their order (BRIEF sections
2-3), each declared by the module that owns its kernel (:mod:`warpmps.terms`). A term the scene
does not need (its ``needed(solver)`` is false) is left out, so its kernel is neither launched nor
compiled. The Solver allocates every buffer the step's terms declare (:mod:`warpmps.buffers`),
once, and checks that each buffer a term reads is written earlier in the step. The step
allocates nothing and never reads back to the host, so on CUDA it is captured once into a CUDA
graph and replayed. docs/architecture.md has the step as a table, and how to add a term.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from . import buffers as step_buffers
from .kernels import common
from .kernels.outflow import PARKED_Z
from .kernels.timestep import TimestepParams
from . import ops
from .state import COUNTERS, N_COUNTERS
from .terms.base import zero_slack
from .terms import (body_pressure, clock, collision, contact, damping, escape, friction, grid, guard, integration, neighbors, number_density,
                    pressure, pressure_gradient, pressure_min, rigid, shifting, viscosity, wall_penetration)

SCENE_STAGES = "<scene stages>"
"""Where the scene's own stages (probes, gauges) go: after the guard, before the commit."""
EMITTERS = "<emitters>"
"""Where the scene's emitters (inflow, outflow, log feeder) go: after the commit."""

STEP = (
    clock.CLOCK,                 # dt from the CFL, sound-speed and viscous limits, on the device
    grid.GRID_X,                 # the step's one hash grid, on x(t)
    neighbors.MOVED,             # lazy rebuilds: is the list due?
    neighbors.BUILD,             # the step's neighbour list on x(t), radius plus skin
    viscosity.TERM,              # nu <lap u> (eq. 3-4)                              (only if nu > 0)
    integration.PREDICTOR,       # u* = u + dt (nu lap u + g),  x* = x + dt u*
    collision.TERM,              # Koshizuka & Oka collision model -> (x*, u*)       (only with collisions; on the grid of x(t))
    grid.SLACK_STAR,             # how far x* is from x(t): the passes on x* query the grid of x(t) widened by it
    neighbors.CHECK,             # on x*: the list holds for every particle (largest move <= half the skin), else each tests itself
    number_density.TERM,         # n*(x*) (eq. 8)
    pressure.TERM,               # p = EOS(n*)
    body_pressure.TERM,          # body particles take the water's pressure        (only with bodies and water)
    pressure_min.TERM,           # p_hat                                           (only for the "standard" gradient)
    pressure_gradient.TERM,      # a^p = -grad p / rho (eq. 2)
    integration.CORRECTOR,       # u(t+dt) = u* + dt a^p,  x(t+dt) = x* + dt^2 a^p
    shifting.TERM,               # particle shifting of x(t+dt)                   (only if term_options asks)
    damping.TERM,                # initial-state velocity relaxation               (only if the scene asks)
    wall_penetration.TERM,       # water particles inside a wall or dummy cell put back on the surface (water and walls)
    grid.SLACK_NEW,              # how far x(t+dt) is from x(t), for the solid passes   (only with rigid bodies)
    contact.COUNT,               # contact pairs per body                          (only with rigid bodies)
    contact.TERM,                # solid contact between bodies and walls
    friction.TERM,               # eq. 9 friction at those contacts                (only with bodies and mu > 0)
    rigid.SUM,                   # per-body mass, momentum, angular momentum (eq. 10-13)
    rigid.UPDATE,                # per-body centre of mass and quaternion (eq. 12-18)
    rigid.SCATTER,               # body particles placed from the rest shape (eq. 19-21)
    guard.TERM,                  # non-finite / out of domain / too fast -> trip key; speed max for the next dt
    escape.CHECK,                # a burst of escaping water particles stops the run    (only with on_escape = "remove")
    SCENE_STAGES,                # e.g. probes
    integration.COMMIT,          # copy the new state over the old unless the guard tripped; advance the clock
    escape.REMOVE,               # escaped water particles removed and counted          (only with on_escape = "remove")
    wall_penetration.COUNT,      # the step's wall corrections added to the counters unless the guard tripped
    EMITTERS,                    # inflow (soluble moving wall), outflow, log feeder
)

CAUSES = {0: "non-finite value", 1: "particle left the domain", 2: "speed above the limit", 3: "particle capacity exhausted"}


def list_reach(params, cfg):
    """(r_max, skin) (m): the largest influence radius of the model (MPSParams) and the neighbour
    list's skin, a fraction of d_max; the list holds pairs within r_max + skin."""
    r_max = max(params.query_radius, params.lap_query_radius)
    return r_max, cfg.neighbor_skin * params.query_radius / params.re_ratio


def cell_size(params, cfg):
    """The hash grid's cell (m): the largest radius any pass queries (the list's, with its skin,
    when the step has a list), times grid_cell_fraction, so a query visits 3 x 3 x 3 cells (or
    5 x 5 x 5 at one half)."""
    r_max, skin = list_reach(params, cfg)
    reach = r_max + skin if cfg.neighbor_list_size > 0 else r_max
    return cfg.grid_cell_fraction * reach


def grid_dims(model, cfg, cell):
    """Cells per axis of the step's hash grid: ``grid_dim`` each, except on the CPU, where an
    axis gets only the cells the guard box spans plus a margin each side (at least 32, at most
    grid_dim). Every build of the grid clears all its cells, serially on the CPU: 2 ms a step at
    128^3, a quarter of a small case's step, to no use when the scene spans a few dozen cells.

    The results do not change, bit for bit: a query visits the same cells in the same order and
    a cell lists its particles in slot order whatever the dims, as long as no query spans more
    cells than the axis has (32 cells hold any query of radius up to 15 cells, e.g. 15 x 2.2 d0
    at grid_cell_fraction 1; the pair passes reach 1-4 cells, the hydrostatic probes' sensor
    3 d0; a longer query still finds every pair, summed in another order). The vertical axis
    is chosen so that the parked slots' layer (kernels/outflow.py PARKED_Z, far below) falls in
    cells that no query from inside the box visits: they cost nothing there. A batch (members
    side by side in the grid) keeps grid_dim."""
    full = (int(cfg.grid_dim),) * 3
    if not model.device.is_cpu or model.member_count > 1:
        return full
    lo, hi = model.domain_lo, model.domain_hi
    reach = int(math.ceil(1.0 / cfg.grid_cell_fraction)) + 1  # cells a pass's query reaches beyond its own (and some slack)
    first = [int(math.floor(lo[k] / cell)) - reach for k in range(3)]  # the cells a query from inside the box can visit
    last = [int(math.floor(hi[k] / cell)) + reach for k in range(3)]
    dims = [int(min(cfg.grid_dim, max(32, last[k] - first[k] + 1))) for k in range(3)]
    parked = int(math.floor(float(PARKED_Z) / cell)) - first[2]  # the parked layer's cell, counted from the first visited
    dims[2] = next((nz for nz in range(dims[2], int(cfg.grid_dim) + 1) if parked % nz > last[2] - first[2]), dims[2])
    return tuple(dims)


class GuardTrip(RuntimeError):
    """The guard stopped the run; the solver's state is the last good one."""

    def __init__(self, message, *, step, time, particle, cause, position, velocity, member=None, slot=None):
        super().__init__(message)
        self.member = member  # the member of a batch whose particle tripped (None: all of them, or not a batch)
        self.slot = slot
        self.step = step
        self.time = time
        self.particle = particle
        self.cause = cause
        self.position = position
        self.velocity = velocity


@dataclass
class Stage:
    """One stage of the step: a name, the launches, the Warp modules they need, and (optionally)
    the buffers it reads and writes (checked like a term's).

    keeps_neighbor_list: for a stage after the commit that adds, converts or removes particles
    (an emitter), True when it keeps the step's neighbour list valid: it marks the list stale
    (``solver.neighbors.stale[0] = 1``) whenever it appends a slot or changes a particle's kind
    to one that sees other pairs, and parks what it removes far from every particle (a list
    entry then fails the distance test). Lazy neighbour-list rebuilds stay on only if every such
    stage does; a stage that leaves it False turns them off (the list is rebuilt every step).
    """

    name: str
    run: callable
    modules: list = field(default_factory=list)
    reads: tuple = ()
    writes: tuple = ()
    keeps_neighbor_list: bool = False


class Solver:
    """Advances a State of a Model in place, one explicit-MPS step at a time.

    Public interface (what diagnostics, emitters and checkpoints use):
        model, state, config: what it steps, and how.
        buffers (:class:`warpmps.buffers.StepBuffers`): the step's buffers by name, e.g.
            ``buffers.particle_x_star``, ``buffers.particle_p_new``, ``buffers.guard_key``;
            ``buffers.get("particle_p_hat")`` is None unless the step computes it.
        grid, cell_size (m), grid_dims: the hash grid the step's pair passes query, its cell
            and its cells per axis (:func:`grid_dims`); :meth:`build_grid` builds it on other
            positions (outside the step).
        neighbors: the step's neighbour list (``neighbors.use`` 0 when the step has none).
        contact_params, body_arrays: the contact constants and body arrays (scenes with bodies).
        stages: the names of the step's stages, in order.
        steps_since_reorder, reorders: the reordering counters (saved by checkpoints with
            :meth:`carried_state`, restored by :meth:`restore_carried_state`).
    """

    def __init__(self, model, state, extra_stages=(), post_stages=(), preload=()):
        """extra_stages: callables taking the solver and returning a Stage (or None), run after
        the guard and before the commit; post_stages: the same, run after the commit (stages that
        add or remove particles: inflow, outflow, feeder); preload: more kernel modules to compile
        with the step's, in parallel (the diagnostics'). The seconds spent compiling or loading
        them: ``compile_seconds``."""
        self.model = model
        self.state = state
        cfg = model.solver_config
        dev = model.device
        cap = model.capacity
        self.config = cfg
        self.speed_limit = cfg.speed_limit if cfg.speed_limit is not None else model.sound_speed
        if cfg.dt_mode == "fixed":
            cfg.check_time_step(model.d0, model.sound_speed)
        cfg.check_step_floor(model.d0, model.sound_speed)
        if cap >= 1 << 28:
            raise ValueError(f"capacity = {cap} particles: allowed below 2^28 (the guard key holds the slot in 28 bits)")

        self.cell_size = cell_size(model.params, cfg)
        self.grid_dims = grid_dims(model, cfg, self.cell_size)
        self.grid = wp.HashGrid(*self.grid_dims, device=dev)
        self._grid_points = wp.zeros(cap, dtype=wp.vec3, device=dev) if model.member_count > 1 else None
        self.grid.reserve(cap)
        # the step's neighbour list (built on x(t), used by the passes on x(t) and x*)
        r_max, skin = list_reach(model.params, cfg)
        # lazy rebuilds: the list is kept until a particle has moved half the skin, or an emitter
        # (a stage after the commit) has added or converted particles and marked it stale; an
        # emitter that does not declare that it keeps the list valid (Stage.keeps_neighbor_list)
        # turns lazy rebuilds off (_assemble)
        self.lazy_neighbors = cfg.neighbor_rebuild == "when_moved"
        self.neighbors = (neighbors.neighbor_list(cap, cfg.neighbor_list_size, r_max + skin, 0.5 * skin, dev, lazy=self.lazy_neighbors)
                          if cfg.neighbor_list_size > 0 else neighbors.no_neighbor_list(dev))
        if self.neighbors.use:
            # a disordered packing holds about the sphere's volume in particles, 4/3 pi (R/d)^3: a
            # list shorter than that sends most particles to the grid, paying for both
            need = 4.0 / 3.0 * math.pi * (self.neighbors.radius / (model.params.query_radius / model.params.re_ratio)) ** 3
            if need > 0.9 * cfg.neighbor_list_size:
                warnings.warn(f"neighbor_list_size = {cfg.neighbor_list_size} is short for the list radius "
                              f"{self.neighbors.radius:.4g} m (about {need:.0f} neighbours per particle): most particles will "
                              f"query the hash grid instead; allowed [0, 1024], use about {int(1.4 * need)} or 0", stacklevel=3)
        # the device's shared constants of the pair passes (a disabled list for the grid-only
        # passes, a zero grid slack), made now: a step must not allocate (CUDA graph capture)
        neighbors.no_neighbor_list(dev)
        zero_slack(dev)

        ts = TimestepParams()
        ts.fixed = 1 if cfg.dt_mode == "fixed" else 0
        ts.dt_fixed = float(cfg.dt or 0.0)
        ts.dt_max = cfg.dt_max
        ts.d0 = model.d0
        ts.courant = cfg.courant
        ts.courant_sound = cfg.courant_sound
        ts.courant_viscous = cfg.courant_viscous
        ts.sound_speed = model.sound_speed
        ts.nu = cfg.nu
        self.ts_params = ts

        if model.body_count:
            self._check_contact_stiffness()
            self.contact_params = contact.contact_params(model, cfg)
        self._zero_vec3 = None
        self._stages = self._assemble(list(extra_stages), list(post_stages))
        self._graphs = {}
        self.steps_since_reorder = 0
        self.reorders = 0
        self.compile_seconds = self.load_modules(preload)  # every kernel of the step, in parallel, before the first launch
        # the initial speed for the first dt
        guard.launch_speed_maximum(model, state.particle_count, state.particle_v, self.buffers.speed_max)

    # ------------------------------------------------------------------ assembling the step
    def _assemble(self, extra, post):
        """The step's stages: the needed terms of STEP, the scene's stages and emitters in their
        places; every declared buffer allocated once, and the read-after-write order checked."""
        self.term_options = self._term_options()
        terms = []
        for t in STEP:
            if t is SCENE_STAGES or t is EMITTERS:
                terms.append(t)
            elif t.needed(self):
                terms.append(t)
        decl = [(t.name, t.reads_of(self), t.writes_of(self)) for t in terms if not isinstance(t, str)]
        own = [b for t in terms if not isinstance(t, str) for b in t.buffers]
        specs = step_buffers.declared_buffers(decl, own)
        specs.update({n: b for n, b in step_buffers.CATALOGUE.items() if b.carried})  # the clock and the guard's
        self.buffers = step_buffers.StepBuffers(specs, self.model.capacity, max(self.model.body_count, 1), self.model.device,
                                                members=self.model.member_count, body_sum_replicas=self.model.body_sum_replicas)
        if self.model.body_count:
            self.body_arrays = contact.body_arrays(self.model, self.state.body_q, self.buffers.body_contacts)
        stages, checked = [], []
        for t in terms:
            if t is SCENE_STAGES or t is EMITTERS:
                for make in (extra if t is SCENE_STAGES else post):  # callables solver -> Stage or None
                    stage = make(self)
                    if stage is not None and t is EMITTERS and not stage.keeps_neighbor_list and self.lazy_neighbors:
                        self.lazy_neighbors = False  # this emitter may leave the list wrong: rebuild it every step
                        self.neighbors.lazy = 0
                    if stage is not None:
                        stages.append(stage)
                        checked.append((stage.name, tuple(stage.reads), tuple(stage.writes)))
                continue
            stages.append(Stage(t.name, t.make(self), list(t.modules_of(self)), t.reads_of(self), t.writes_of(self)))
            checked.append((t.name, stages[-1].reads, stages[-1].writes))
        if not self.lazy_neighbors:  # an emitter turned lazy rebuilds off: the list is built every step
            keep = [k for k, st in enumerate(stages) if st.name != neighbors.MOVED.name]
            stages, checked = [stages[k] for k in keep], [checked[k] for k in keep]
        step_buffers.check_order(checked)
        return stages

    def _term_options(self):
        """{term name: its options dataclass} for every term of STEP that has options, from
        SolverConfig.term_options (term_options_of)."""
        return term_options_of(self.config.term_options)

    def array(self, name):
        """The array called name: a step buffer or a State array (particle_x, body_q, dt, ...)."""
        if name in self.buffers:
            return getattr(self.buffers, name)
        return getattr(self.state, name)

    @property
    def zero_vec3(self):
        """A zero vec3 array [capacity], for a term whose optional input is absent (no viscosity,
        no friction); allocated once, when the step is assembled."""
        if self._zero_vec3 is None:
            self._zero_vec3 = wp.zeros(self.model.capacity, dtype=wp.vec3, device=self.model.device)
        return self._zero_vec3

    def build_grid(self, x):
        """Build the solver's hash grid on the positions x (m) (no allocation, no sync: also
        inside the step; a batch's members each at their offset, kernels/neighbors.py Members)."""
        self.grid.build(self.grid_points(x), self.cell_size)

    def grid_points(self, x):
        """x itself, or in a batch (model.member_count > 1) x + each member's grid offset (m),
        written to a buffer allocated when the step is assembled."""
        if self.model.member_count == 1:
            return x
        ops.launch_grid_points(self.model, self.state.particle_count, x, self._grid_points)
        return self._grid_points

    def _check_contact_stiffness(self):
        """A contact of stiffness k_n = k rho0 c^2 gamma pi d on a particle of mass rho_b d^3 is a
        spring of omega = (c / d) sqrt(k gamma pi rho0 / rho_b); the step is stable for omega dt < sqrt 2.
        With dt <= C d / c (C = courant_sound, or dt c / d for a fixed dt) this needs
        C sqrt(k gamma pi rho0 / rho_b) <= 1 (a margin under sqrt 2, for deeper overlaps)."""
        from .config import ConfigError
        from .model import KIND_NAMES

        m, cfg = self.model, self.config
        n = m.initial_count
        kind = m.particle_kind.numpy()[:n]
        rho = m.particle_density.numpy()[:n][np.isin(kind, [KIND_NAMES["rigid"], KIND_NAMES["small_rigid"]])]
        rho = np.concatenate([rho, getattr(m, "body_density", np.zeros(0))])  # bodies without particles yet (log feeder)
        rho_min = float(rho.min())
        c_num = cfg.dt * m.sound_speed / m.d0 if cfg.dt_mode == "fixed" else cfg.courant_sound
        k_max = rho_min / (c_num**2 * cfg.friction_gamma * math.pi * cfg.rho0)
        if cfg.contact_stiffness > k_max:
            raise ConfigError(f"contact_stiffness = {cfg.contact_stiffness:g} is above the stable bound for the lightest body "
                              f"(density {rho_min:g} kg/m^3) at a time-step number {c_num:g}: allowed (0, {k_max:.4g}]")

    # ------------------------------------------------------------------ what a checkpoint holds
    def carried_state(self):
        """What the solver carries from step to step besides the State: {name: numpy array} of
        the speed maximum and, with a lazy neighbour list, its build positions and flags, and the
        reordering counters (ints). A checkpoint saves it; :meth:`restore_carried_state` puts it back."""
        out = {"speed_max": self.buffers.speed_max.numpy(), "steps_since_reorder": self.steps_since_reorder, "reorders": self.reorders}
        nbr = self.neighbors
        if nbr.use and self.lazy_neighbors:  # the lazy list's build positions: a restart rebuilds the same list, so the run continues bit for bit
            out["neighbor_list"] = {name: getattr(nbr, name).numpy() for name in ("x_ref", "ok", "stale", "fallbacks", "builds")}
        return out

    def restore_carried_state(self, carried):
        """Put back what :meth:`carried_state` returned (after the State has been restored)."""
        def put(arr, values):
            arr.assign(wp.array(np.asarray(values), dtype=arr.dtype, device=arr.device))

        m, s, nbr = self.model, self.state, self.neighbors
        put(self.buffers.speed_max, carried["speed_max"])
        lst = carried.get("neighbor_list")
        if nbr.use and lst is not None:
            n = int(s.particle_count.numpy()[0])
            xr = s.particle_x.numpy().copy()
            xr[:n] = np.asarray(lst["x_ref"])[:n]
            x_ref = wp.array(xr, dtype=wp.vec3, device=m.device)
            self.build_grid(x_ref)
            nbr.stale.fill_(1)
            neighbors.launch_build_neighbor_list(m, self.grid, s.particle_count, x_ref, nbr)  # the list as it was built, on its build positions
            for name in ("ok", "stale", "fallbacks", "builds"):
                put(getattr(nbr, name), lst[name])
        self.steps_since_reorder = int(carried["steps_since_reorder"])
        self.reorders = int(carried["reorders"])

    @property
    def neighbor_builds(self):
        """Neighbour-list builds so far (one small read from the device)."""
        return int(self.neighbors.builds.numpy()[0]) if self.neighbors.use else 0

    @property
    def neighbor_fallbacks(self):
        """Steps (up to the previous one) whose passes on x* queried the grid because a particle
        had moved more than half the neighbour list's skin (one small read from the device)."""
        return int(self.neighbors.fallbacks.numpy()[0]) if self.neighbors.use else 0

    @property
    def stages(self):
        """Names of the stages of one step, in order."""
        return [st.name for st in self._stages]

    @property
    def stage_list(self):
        """The Stage objects of one step, in order (``run()`` launches one: benchmarks time them)."""
        return list(self._stages)

    # ------------------------------------------------------------------ stepping
    def step(self):
        """Launch one step (no host sync, no allocation)."""
        for st in self._stages:
            st.run()

    def load_modules(self, extra=()):
        """Compile (or load from Warp's kernel cache) every kernel module the step uses, and only
        those (with the reordering's when the step reorders, and ``extra``: e.g. the diagnostics'),
        in parallel, saying so when it takes a while (warpmps.runtime.load_kernels)."""
        from . import runtime
        from .kernels import reorder

        mods = [mod for st in self._stages for mod in st.modules]
        if self.config.reorder_interval > 0:
            mods.append(reorder)
        return runtime.load_kernels(self.model.device, mods + list(extra))

    def _graph(self, k):
        g = self._graphs.get(k)
        if g is None:
            self.load_modules()  # loaded before the capture (which must not compile)
            with wp.ScopedCapture(device=self.model.device, force_module_load=False) as cap:
                for _ in range(k):
                    self.step()
            g = self._graphs[k] = cap.graph
        return g

    @property
    def uses_graphs(self):
        return self.model.device.is_cuda

    def simulate(self, n):
        """Launch n steps: replays captured CUDA graphs of 64, 8 and 1 steps on CUDA."""
        if not self.uses_graphs:
            for _ in range(n):
                self.step()
            return
        # Warp (1.19) writes a hash grid's device descriptor from one host variable shared by every
        # grid of the process, and a captured build replays that copy from what the variable holds
        # at replay: the descriptor of whichever grid was updated last on the host. After another
        # solver's (or anyone's) grid was built, this solver's graphs would query that grid. One
        # eager build of this solver's own grid puts its descriptor back (measured on an H100: a
        # dam break stepped alternately with a reordered twin went wrong without it).
        if n > 0:
            self.build_grid(self.state.particle_x)
        for k in (64, 8, 1):
            while n >= k:
                wp.capture_launch(self._graph(k))
                n -= k

    @staticmethod
    def reached(t, target):
        """Whether the clock t (s) has reached target (s); the clock lands on output times exactly."""
        return t >= target - 1e-12 * max(1.0, abs(target))

    def advance_to(self, t_target, max_steps=None, on_progress=None, should_stop=None):
        """Step until the clock reaches t_target (s), or until ``should_stop()`` says so between
        batches of steps (an interrupt: whole steps only). Raises GuardTrip on a guard trip."""
        s = self.state
        self.buffers.time_end.fill_(float(t_target))
        taken = 0
        while True:
            self.check_guard()
            t = float(s.time.numpy()[0])
            if self.reached(t, t_target):
                break
            dt = float(s.dt.numpy()[1])  # the unclipped step: batches sized by the real dt
            if dt <= 0.0:
                dt = self._dt_estimate()
            n = max(1, min(int(math.ceil((t_target - t) / dt)), 256))
            if self.config.reorder_interval:
                n = max(1, min(n, self.config.reorder_interval - self.steps_since_reorder))
            if max_steps is not None:
                n = min(n, max_steps - taken)
                if n <= 0:
                    break
            step0 = int(s.step.numpy()[0])
            self.run_steps(n)
            taken += n
            if on_progress is not None:
                on_progress(float(s.time.numpy()[0]), int(s.step.numpy()[0]) - step0)
            if should_stop is not None and should_stop():
                break
        self.check_guard()

    def run_steps(self, n):
        """Launch n steps, reordering the particles whenever reorder_interval steps have passed."""
        interval = self.config.reorder_interval
        while n > 0:
            k = min(n, interval - self.steps_since_reorder) if interval else n
            self.simulate(k)
            n -= k
            self.steps_since_reorder += k
            if interval and self.steps_since_reorder >= interval:
                self.check_guard()
                self.reorder()

    def _dt_estimate(self):
        cfg = self.config
        if cfg.dt_mode == "fixed":
            return cfg.dt
        return min(cfg.dt_max, cfg.courant_sound * self.model.d0 / self.model.sound_speed)

    def check_guard(self):
        """Raise GuardTrip if the guard tripped (one small read from the device)."""
        key = int(self.buffers.guard_key.numpy()[0])
        if key == common.NO_TRIP:
            return
        cause_code, slot = divmod(key, 1 << 28)
        s, m = self.state, self.model
        step = int(s.step.numpy()[0]) + 1
        time = float(s.time.numpy()[0]) + float(self.buffers.trip_dt.numpy()[0])
        pid = int(m.particle_id.numpy()[slot]) if slot < m.capacity else -1  # (a capacity overflow's slot may be the capacity)
        x, v = self.buffers.trip_xv.numpy()
        cause = CAUSES[cause_code]
        detail = ""
        if cause_code == 3:
            msg = (f"guard stopped the run at step {step - 1}, t = {float(s.time.numpy()[0]):.6g} s: {cause}: all {m.capacity} particle "
                   f"slots are in use and the inflow or the log feeder needs more; raise the case's capacity (capacity_factor) "
                   f"or shorten the run")
            raise GuardTrip(msg, step=step - 1, time=float(s.time.numpy()[0]), particle=-1, cause=cause, position=None, velocity=None,
                            slot=slot)
        if cause_code == 1:
            lo = ", ".join(f"{float(v):.4g}" for v in m.domain_lo)
            hi = ", ".join(f"{float(v):.4g}" for v in m.domain_hi)
            detail = f" (domain ({lo}) to ({hi}) m)"
        elif cause_code == 2:
            detail = f" (|v| = {np.linalg.norm(v):.4g} m/s > speed_limit = {self.speed_limit:.4g} m/s)"
        member = int(m.particle_member.numpy()[slot]) if m.member_count > 1 else None
        if member is not None:
            detail += f" (member {member} of the batch)"
        burst = int(self.buffers.escape_tally.numpy()[2 * (member or 0)]) if "escape_tally" in self.buffers else 0
        if burst > self.config.escape_burst:
            detail += (f" ({burst} water particles escaped in this step, more than escape_burst = {self.config.escape_burst}: "
                       f"a blow-up, not a splash)")
        msg = (f"guard stopped the run at step {step}, t = {time:.6g} s: {cause}{detail}, particle {pid} "
               f"at x = ({x[0]:.4g}, {x[1]:.4g}, {x[2]:.4g}) m, v = ({v[0]:.4g}, {v[1]:.4g}, {v[2]:.4g}) m/s; "
               f"the state is the last good one (step {step - 1}, t = {float(s.time.numpy()[0]):.6g} s)")
        raise GuardTrip(msg, step=step, time=time, particle=pid, cause=cause, position=x, velocity=v, member=member, slot=slot)

    # ------------------------------------------------------------------ reordering
    def reorder(self):
        """Permute all per-particle arrays so that particles of one cell are adjacent in memory, and
        drop the slots of particles removed by the outflow since the last reordering."""
        m, s = self.model, self.state
        cap = m.capacity
        if not hasattr(self, "_sort_keys"):
            self._sort_keys = wp.zeros(2 * cap, dtype=wp.int32, device=m.device)
            self._sort_values = wp.zeros(2 * cap, dtype=wp.int32, device=m.device)
            self._scratch = {dt: wp.zeros(cap, dtype=dt, device=m.device) for dt in (wp.vec3, wp.float32, wp.int32)}
        count = int(s.particle_count.numpy()[0])
        counters = s.counters.numpy().reshape(-1, N_COUNTERS)  # one row per member of a batch
        pending = int(counters[:, COUNTERS["pending_removed"]].sum())
        dims = (self.config.grid_dim,) * 3
        ops.launch_cell_keys(m, s.particle_count, self.cell_size, dims, self.grid_points(s.particle_x), self._sort_keys, self._sort_values)
        wp.utils.radix_sort_pairs(self._sort_keys, self._sort_values, count)
        order = self._sort_values
        for arr in m.per_particle_arrays() + s.per_particle_arrays():
            tmp = self._scratch[arr.dtype]
            ops.launch_gather(m, s.particle_count, order, arr, tmp)
            wp.copy(arr, tmp, count=count)
        if pending:  # removed slots were sorted to the end: drop them
            s.particle_count.fill_(count - pending)
            counters[:, COUNTERS["pending_removed"]] = 0
            s.counters.assign(wp.array(counters.ravel(), dtype=wp.int32, device=m.device))
        self.steps_since_reorder = 0
        self.reorders += 1
        if self.neighbors.use:
            self.neighbors.stale.fill_(1)  # the slots moved: the list must be rebuilt


def term_options_of(given: dict) -> dict:
    """{term name: its options dataclass} for every term of STEP that has options, built from
    SolverConfig.term_options (term name -> {option: value}); an unknown term or option is
    refused with the allowed names, a bad value by the options dataclass."""
    import dataclasses

    from .config import ConfigError

    known = {t.name: t for t in STEP if not isinstance(t, str) and t.options is not None}
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ConfigError(f"term_options names {', '.join(map(repr, unknown))}: allowed the optional terms "
                          f"{', '.join(map(repr, sorted(known))) or '(none)'}")
    out = {}
    for name, t in known.items():
        options = given.get(name, {})
        fields = [f.name for f in dataclasses.fields(t.options)]
        extra = sorted(set(options) - set(fields))
        if extra:
            raise ConfigError(f"term_options['{name}'] names {', '.join(map(repr, extra))}: allowed {', '.join(map(repr, fields))}")
        out[name] = t.options(**options)
    return out

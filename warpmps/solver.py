"""Explicit-MPS solver: the ordered list of stages of one time step, built from the scene.

One step, in the order of the method (BRIEF sections 2-3):

    clock            dt from the CFL, sound-speed and viscous limits, on the device
    grid             hash grid on x(t)                           (with viscosity or the neighbour list)
    neighbors_moved  with lazy rebuilds: the list is due if a particle moved more than half the skin since it was built
    neighbors        the step's neighbour list on x(t), radius plus skin (unless neighbor_list_size = 0); lazy: only when due
    viscosity        nu <lap u> (eq. 3-4)                        (only if nu > 0)
    predictor        u* = u + dt (nu lap u + g),  x* = x + dt u*
    grid_predicted   hash grid on the predicted positions            (only with collisions)
    collision        Koshizuka & Oka collision model -> (x*, u*)     (only with collisions)
    grid_star        hash grid on x* (the passes' fallback where the list does not hold)
    neighbors_check  the list stays in use on x* only if no particle moved more than half the skin
    number_density   n*(x*) (eq. 8)
    pressure         p = EOS(n*)
    body_pressure    body particles take the water's extrapolated pressure (only with bodies and water)
    pressure_min     p_hat (only for the "standard" gradient)
    pressure_gradient a^p = -grad p / rho (eq. 2)
    corrector        u(t+dt) = u* + dt a^p,  x(t+dt) = x* + dt^2 a^p
    damping          initial-state velocity relaxation               (only if the scene asks)
    contact_count    contact pairs per body                          (only with rigid bodies)
    contact          solid contact between bodies and walls          (only with rigid bodies)
    friction         eq. 9 friction at those contacts                (only with bodies and mu > 0)
    rigid_sum        per-body mass, momentum, angular momentum (eq. 10-13, atomic reductions)
    rigid_update     per-body centre of mass and quaternion (eq. 12-18)
    rigid_scatter    body particles placed from the rest shape (eq. 19-21)
    guard            non-finite / out of domain / too fast -> trip key; speed max for next dt
    <scene stages>   e.g. probes
    commit           copy the new state over the old unless the guard tripped; advance the clock
    <emitters>       scene stages that add or remove particles, after the commit: inflow
                     (soluble moving wall), outflow, log feeder (only where the scene has them)

A stage the scene does not need is not in the list, so its kernel is neither launched nor
compiled. The step allocates nothing and never reads back to the host, so on CUDA it is captured
once into a CUDA graph and replayed.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from . import ops
from .kernels import body_pressure, collision, common, contact, damping, friction, rigid, guard as guard_kernels, integration, neighbors, number_density, pressure, pressure_gradient, pressure_min, timestep, viscosity
from .kernels.timestep import TimestepParams
from .state import COUNTERS

CAUSES = {0: "non-finite value", 1: "particle left the domain", 2: "speed above the limit", 3: "particle capacity exhausted"}


class GuardTrip(RuntimeError):
    """The guard stopped the run; the solver's state is the last good one."""

    def __init__(self, message, *, step, time, particle, cause, position, velocity):
        super().__init__(message)
        self.step = step
        self.time = time
        self.particle = particle
        self.cause = cause
        self.position = position
        self.velocity = velocity


def contact_params(model, cfg):
    """The ContactParams struct of the contact and friction stages."""
    cp = contact.ContactParams()
    cp.pressure_scale = cfg.contact_stiffness * cfg.rho0 * model.sound_speed**2
    cp.area_factor = cfg.friction_gamma * math.pi
    cp.damping_ratio = cfg.contact_damping
    cp.mu = cfg.friction_mu
    cp.query_radius = 1.1 * model.d_max  # contact distances are at most d_max; 10 % slack for x_new vs the grid's x*
    return cp


@dataclass
class Stage:
    """One stage of the step: a name, the launches, and the Warp modules they need."""

    name: str
    run: callable
    modules: list = field(default_factory=list)


class Solver:
    """Advances a State of a Model in place, one explicit-MPS step at a time."""

    def __init__(self, model, state, extra_stages=(), post_stages=()):
        """extra_stages: callables taking the solver and returning a Stage (or None), run after
        the guard and before the commit; post_stages: the same, run after the commit (stages that
        add or remove particles: inflow, outflow, feeder)."""
        self.model = model
        self.state = state
        cfg = model.solver_config
        dev = model.device
        cap = model.capacity
        self.config = cfg
        self.speed_limit = cfg.speed_limit if cfg.speed_limit is not None else model.sound_speed
        if cfg.dt_mode == "fixed":
            cfg.check_time_step(model.d0, model.sound_speed)

        # scratch, allocated once
        self.x_star = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.v_star = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.x_new = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.v_new = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.a_visc = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.a_p = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.n_new = wp.zeros(cap, dtype=float, device=dev)
        self.p_new = wp.zeros(cap, dtype=float, device=dev)
        self.p_min = self.p_new  # aliased unless the standard gradient needs its own array
        self.speed_max = wp.zeros(1, dtype=float, device=dev)
        self.guard_key = wp.full(1, common.NO_TRIP, dtype=wp.int32, device=dev)
        self.time_end = wp.zeros(1, dtype=wp.float64, device=dev)
        self.trip_xv = wp.zeros(2, dtype=wp.vec3, device=dev)
        self.trip_dt = wp.zeros(1, dtype=float, device=dev)
        if cap >= 1 << 28:
            raise ValueError(f"capacity = {cap} particles: allowed below 2^28 (the guard key holds the slot in 28 bits)")

        self.grid = wp.HashGrid(cfg.grid_dim, cfg.grid_dim, cfg.grid_dim, device=dev)
        self.grid.reserve(cap)
        # the step's neighbour list (built on x(t), used by the passes on x(t) and x*)
        r_max = max(model.params.query_radius, model.params.lap_query_radius)
        skin = cfg.neighbor_skin * model.params.query_radius / model.params.re_ratio  # a fraction of d_max
        # lazy rebuilds need the slots, kinds and count to stay as they were built: scenes whose
        # emitters add, convert or remove particles after the commit rebuild every step
        self.lazy_neighbors = cfg.neighbor_rebuild == "when_moved" and not post_stages
        self.neighbors = (ops.neighbor_list(cap, cfg.neighbor_list_size, r_max + skin, 0.5 * skin, dev, lazy=self.lazy_neighbors)
                          if cfg.neighbor_list_size > 0 else ops.no_neighbor_list(dev))
        if self.neighbors.use:
            # a disordered packing holds about the sphere's volume in particles, 4/3 pi (R/d)^3: a
            # list shorter than that sends most particles to the grid, paying for both
            need = 4.0 / 3.0 * math.pi * (self.neighbors.radius / (model.params.query_radius / model.params.re_ratio)) ** 3
            if need > 0.9 * cfg.neighbor_list_size:
                warnings.warn(f"neighbor_list_size = {cfg.neighbor_list_size} is short for the list radius "
                              f"{self.neighbors.radius:.4g} m (about {need:.0f} neighbours per particle): most particles will "
                              f"query the hash grid instead; allowed [0, 1024], use about {int(1.4 * need)} or 0", stacklevel=3)
        # Cell size: the largest radius any pass queries (the list's, with its skin), times
        # grid_cell_fraction, so a query visits 3 x 3 x 3 cells (or 5 x 5 x 5 at one half).
        self.cell_size = cfg.grid_cell_fraction * (self.neighbors.radius if self.neighbors.use else r_max)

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
        self._stages = self._build_stages(list(extra_stages), list(post_stages))
        self._graphs = {}
        self._steps_since_reorder = 0
        self.reorders = 0
        # the initial speed for the first dt
        ops.launch_speed_maximum(model, state.particle_count, state.particle_v, self.speed_max)

    # ------------------------------------------------------------------ stage list
    def _build_stages(self, extra, post=()):
        m, s, cfg = self.model, self.state, self.config
        c = s.particle_count
        st = []
        st.append(Stage("clock", lambda: ops.launch_compute_dt(m, self.ts_params, s.time, self.time_end, self.guard_key, self.speed_max, s.dt), [timestep]))
        nbr = self.neighbors
        if cfg.nu > 0.0 or nbr.use:
            st.append(Stage("grid", lambda: self.grid.build(s.particle_x, self.cell_size)))
        if nbr.use and self.lazy_neighbors:
            st.append(Stage("neighbors_moved", lambda: ops.launch_check_neighbor_list(m, c, s.particle_x, nbr, invalidate=False), [neighbors]))
        if nbr.use:
            st.append(Stage("neighbors", lambda: ops.launch_build_neighbor_list(m, self.grid, c, s.particle_x, nbr), [neighbors]))
        if cfg.nu > 0.0:
            st.append(Stage("viscosity", lambda: ops.launch_viscosity(m, self.grid, c, s.particle_x, s.particle_v, self.a_visc, nbr), [viscosity]))
        if cfg.collision == "on":
            # predictor -> (x_new, v_new) used as scratch; collision on their grid -> (x*, v*)
            st.append(Stage("predictor", lambda: ops.launch_predictor(m, c, s.dt, s.time, s.particle_x, s.particle_v, self.a_visc, self.x_new, self.v_new), [integration]))
            st.append(Stage("grid_predicted", lambda: self.grid.build(self.x_new, self.cell_size)))
            st.append(Stage("collision", lambda: ops.launch_collision(m, self.grid, c, cfg.collision_distance, cfg.restitution, s.dt,
                                                                       self.x_new, self.v_new, self.x_star, self.v_star), [collision]))
        else:
            st.append(Stage("predictor", lambda: ops.launch_predictor(m, c, s.dt, s.time, s.particle_x, s.particle_v, self.a_visc, self.x_star, self.v_star), [integration]))
        st.append(Stage("grid_star", lambda: self.grid.build(self.x_star, self.cell_size)))
        if nbr.use:
            st.append(Stage("neighbors_check", lambda: ops.launch_check_neighbor_list(m, c, self.x_star, nbr), [neighbors]))
        st.append(Stage("number_density", lambda: ops.launch_number_density(m, self.grid, c, self.x_star, self.n_new, nbr), [number_density]))
        st.append(Stage("pressure", lambda: ops.launch_pressure(m, c, self.n_new, self.p_new), [pressure]))
        if m.body_count and "fluid" in m.kinds_present:
            st.append(Stage("body_pressure", lambda: ops.launch_body_pressure(m, self.grid, c, self.x_star, self.p_new), [body_pressure]))
        mode = {"standard": 0, "symmetric": 1, "conservative": 2}[cfg.pressure_gradient]
        if mode == 0:
            self.p_min = wp.zeros(m.capacity, dtype=float, device=m.device)
            st.append(Stage("pressure_min", lambda: ops.launch_pressure_min(m, self.grid, c, self.x_star, self.p_new, self.p_min, nbr), [pressure_min]))
        arcd = cfg.artificial_viscosity * cfg.rho0 * m.sound_speed * m.d0
        st.append(Stage("pressure_gradient", lambda: ops.launch_pressure_gradient(m, self.grid, c, mode, arcd, self.x_star, self.v_star,
                                                                                  self.p_new, self.p_min, self.a_p, nbr), [pressure_gradient]))
        st.append(Stage("corrector", lambda: ops.launch_corrector(m, c, s.dt, self.x_star, self.v_star, self.a_p, self.x_new, self.v_new), [integration]))
        if cfg.damping_time > 0.0:
            st.append(Stage("damping", lambda: ops.launch_damping(m, c, cfg.damping_time, cfg.damping_tau, s.time, s.dt, self.v_new), [damping]))
        if m.body_count:
            st += self._rigid_stages()
        st.append(Stage("guard", lambda: ops.launch_guard(m, c, self.speed_limit, self.x_new, self.v_new, self.p_new, self.speed_max, self.guard_key), [guard_kernels]))
        for make in extra:  # scene stages: callables solver -> Stage or None
            stage = make(self)
            if stage is not None:
                st.append(stage)
        st.append(Stage("commit", self._commit, [integration, rigid] if m.body_count else [integration]))
        for make in post:
            stage = make(self)
            if stage is not None:
                st.append(stage)
        return st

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

    def _rigid_stages(self):
        m, s, cfg = self.model, self.state, self.config
        c, dev, cap, nb = s.particle_count, m.device, m.capacity, max(m.body_count, 1)
        cp = self.contact_params = contact_params(m, cfg)
        self.a_contact = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.a_friction = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.body_q_new = wp.zeros(nb, dtype=wp.transform, device=dev)
        self.body_v_new = wp.zeros(nb, dtype=wp.vec3, device=dev)
        self.body_w_new = wp.zeros(nb, dtype=wp.vec3, device=dev)
        self.body_L_new = wp.zeros(nb, dtype=wp.vec3, device=dev)
        self.body_mass_sum = wp.zeros(nb, dtype=float, device=dev)
        self.body_momentum = wp.zeros(nb, dtype=wp.vec3, device=dev)
        self.body_angular_momentum = wp.zeros(nb, dtype=wp.vec3, device=dev)
        self.body_contacts = wp.zeros(nb, dtype=wp.int32, device=dev)
        self.body_arrays = ops.body_arrays(m, s.body_q, self.body_contacts)
        st = [Stage("contact_count", lambda: ops.launch_contact_count(m, self.grid, c, cp, self.x_new, self.body_contacts), [contact]),
              Stage("contact", lambda: ops.launch_contact(m, self.grid, c, cp, self.body_arrays, self.x_new, self.v_new, self.a_contact), [contact])]
        if cfg.friction_mu > 0.0:
            st.append(Stage("friction", lambda: ops.launch_friction(m, self.grid, c, cp, s.dt, self.body_arrays, self.x_new, self.v_new,
                                                                    self.a_friction), [friction]))
        st.append(Stage("rigid_sum", lambda: ops.launch_rigid_sum(m, c, s.dt, s.body_q, s.body_v, s.body_w, self.v_new, self.a_contact, self.a_friction,
                                                                  self.body_mass_sum, self.body_momentum, self.body_angular_momentum), [rigid]))
        st.append(Stage("rigid_update", lambda: ops.launch_rigid_update(m, s.dt, s.body_q, s.body_v, s.body_w, s.body_L, self.body_mass_sum, self.body_momentum,
                                                                        self.body_angular_momentum, self.body_q_new, self.body_v_new,
                                                                        self.body_w_new, self.body_L_new), [rigid]))
        st.append(Stage("rigid_scatter", lambda: ops.launch_rigid_scatter(m, c, self.body_q_new, self.body_v_new, self.body_w_new,
                                                                          self.x_new, self.v_new), [rigid]))
        return st

    def _commit(self):
        m, s = self.model, self.state
        if m.body_count:
            ops.launch_body_commit(m, self.guard_key, self.body_q_new, self.body_v_new, self.body_w_new, self.body_L_new,
                                   s.body_q, s.body_v, s.body_w, s.body_L)
        ops.launch_commit(m, s.particle_count, self.guard_key, self.x_new, self.v_new, self.n_new, self.p_new, s.particle_x, s.particle_v, s.particle_n, s.particle_p)
        ops.launch_advance_clock(m, self.guard_key, s.dt, self.time_end, self.x_new, self.v_new, s.time, s.step, self.trip_xv, self.trip_dt)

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

    # ------------------------------------------------------------------ stepping
    def step(self):
        """Launch one step (no host sync, no allocation)."""
        for st in self._stages:
            st.run()

    def load_modules(self):
        """Compile (or load from Warp's kernel cache) every kernel module the step uses, and only
        those, in parallel, saying so when it takes a while (warpmps.runtime.load_kernels)."""
        from . import runtime

        return runtime.load_kernels(self.model.device, [mod for st in self._stages for mod in st.modules])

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
            self.grid.build(self.state.particle_x, self.cell_size)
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
        self.time_end.fill_(float(t_target))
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
                n = max(1, min(n, self.config.reorder_interval - self._steps_since_reorder))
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
            k = min(n, interval - self._steps_since_reorder) if interval else n
            self.simulate(k)
            n -= k
            self._steps_since_reorder += k
            if interval and self._steps_since_reorder >= interval:
                self.check_guard()
                self.reorder()

    def _dt_estimate(self):
        cfg = self.config
        if cfg.dt_mode == "fixed":
            return cfg.dt
        return min(cfg.dt_max, cfg.courant_sound * self.model.d0 / self.model.sound_speed)

    def check_guard(self):
        """Raise GuardTrip if the guard tripped (one small read from the device)."""
        key = int(self.guard_key.numpy()[0])
        if key == common.NO_TRIP:
            return
        cause_code, slot = divmod(key, 1 << 28)
        s, m = self.state, self.model
        step = int(s.step.numpy()[0]) + 1
        time = float(s.time.numpy()[0]) + float(self.trip_dt.numpy()[0])
        pid = int(m.particle_id.numpy()[slot])
        x, v = self.trip_xv.numpy()
        cause = CAUSES[cause_code]
        detail = ""
        if cause_code == 3:
            msg = (f"guard stopped the run at step {step - 1}, t = {float(s.time.numpy()[0]):.6g} s: {cause}: all {m.capacity} particle "
                   f"slots are in use and the inflow or the log feeder needs more; raise the case's capacity (capacity_factor) "
                   f"or shorten the run")
            raise GuardTrip(msg, step=step - 1, time=float(s.time.numpy()[0]), particle=-1, cause=cause, position=None, velocity=None)
        if cause_code == 1:
            lo = ", ".join(f"{float(v):.4g}" for v in m.domain_lo)
            hi = ", ".join(f"{float(v):.4g}" for v in m.domain_hi)
            detail = f" (domain ({lo}) to ({hi}) m)"
        elif cause_code == 2:
            detail = f" (|v| = {np.linalg.norm(v):.4g} m/s > speed_limit = {self.speed_limit:.4g} m/s)"
        msg = (f"guard stopped the run at step {step}, t = {time:.6g} s: {cause}{detail}, particle {pid} "
               f"at x = ({x[0]:.4g}, {x[1]:.4g}, {x[2]:.4g}) m, v = ({v[0]:.4g}, {v[1]:.4g}, {v[2]:.4g}) m/s; "
               f"the state is the last good one (step {step - 1}, t = {float(s.time.numpy()[0]):.6g} s)")
        raise GuardTrip(msg, step=step, time=time, particle=pid, cause=cause, position=x, velocity=v)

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
        pending = int(s.counters.numpy()[COUNTERS["pending_removed"]])
        dims = (self.config.grid_dim,) * 3
        ops.launch_cell_keys(m, s.particle_count, self.cell_size, dims, s.particle_x, self._sort_keys, self._sort_values)
        wp.utils.radix_sort_pairs(self._sort_keys, self._sort_values, count)
        order = self._sort_values
        for arr in m.per_particle_arrays() + s.per_particle_arrays():
            tmp = self._scratch[arr.dtype]
            ops.launch_gather(m, s.particle_count, order, arr, tmp)
            wp.copy(arr, tmp, count=count)
        if pending:  # removed slots were sorted to the end: drop them
            s.particle_count.fill_(count - pending)
            c = s.counters.numpy()
            c[COUNTERS["pending_removed"]] = 0
            s.counters.assign(wp.array(c, dtype=wp.int32, device=m.device))
        self._steps_since_reorder = 0
        self.reorders += 1
        if self.neighbors.use:
            self.neighbors.stale.fill_(1)  # the slots moved: the list must be rebuilt

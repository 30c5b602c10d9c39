"""Simulation: the Python API. Build a case, step or run it, read diagnostics and particle arrays.

    import warpmps
    sim = warpmps.Simulation("dam_break", device="cpu", d0=0.005, sound_speed=25.0)
    sim.run(0.1)                    # simulated seconds, samples diagnostics every output interval
    sim.series["front_position"]    # numpy array, one value per sample
    x = sim.positions("fluid")      # numpy [N, 3] (m)
    sim.write("out/dam_break.h5")
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time as _time

import numpy as np
import warp as wp

from . import scenes
from .config import Case, ConfigError
from .model import KIND_NAMES
from . import runtime
from .progress import ProgressBar
from .solver import GuardTrip, Solver
from .state import StateClock


class Interrupted(KeyboardInterrupt):
    """A run stopped early by a signal (SIGINT: Ctrl-C, or SIGTERM) or ``request_stop``, after
    whole steps, with its outputs written for the state it stopped at."""

    def __init__(self, reason, time, step, run_file=None):
        self.reason, self.time, self.step, self.run_file = reason, time, step, run_file
        where = f"; {run_file} holds this state" if run_file else ""
        super().__init__(f"interrupted ({reason}) at t = {time:.6g} s, step {step}{where}")


class _stop_on_signals:
    """While a run is in progress (in the main thread), the first of ``signals`` asks it to stop
    cleanly after whole steps; a second SIGINT interrupts at once (KeyboardInterrupt)."""

    def __init__(self, sim, signals):
        self.sim, self.names, self.saved = sim, signals, {}

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return self
        for name in self.names:
            num = getattr(signal, name, None)
            if num is None:
                continue
            try:
                self.saved[num] = signal.signal(num, self._handler)
            except (ValueError, OSError):  # not allowed here (an embedded interpreter)
                pass
        return self

    def _handler(self, num, frame):
        import signal

        name = signal.Signals(num).name
        if self.sim._stop_reason is not None and num == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C: stop now (the last checkpoint stands)
        self.sim.request_stop(name)

    def __exit__(self, *exc):
        import signal

        for num, old in self.saved.items():
            signal.signal(num, old if old is not None else signal.SIG_DFL)  # None: a handler set from C
        return False


def resolve_device(device):
    """'cpu', 'cuda', 'cuda:N', a Warp device or None (CUDA when present, else CPU) -> a Warp
    device. A device that is not present here raises ConfigError listing the ones that are."""
    runtime.init()
    if device is None:
        return wp.get_device("cuda:0" if wp.is_cuda_available() else "cpu")
    if isinstance(device, wp.Device):
        return device
    if device == "cuda" and not wp.is_cuda_available():
        raise ConfigError("device = 'cuda' was asked for but no CUDA device is available: use 'cpu'")
    available = [d.alias for d in wp.get_devices()]  # 'cpu', then 'cuda:N' present
    name = "cuda:0" if device == "cuda" else device
    if not isinstance(name, str) or name not in available:
        raise ConfigError(f"device = {device!r} is not available here: allowed {', '.join(map(repr, available))}")
    return wp.get_device(name)



RUN_STATUSES = ("running", "completed", "interrupted")
"""What ``Simulation.write(status=...)`` may record (a stopped run is recorded as "stopped")."""


def _check_run_path(path):
    """A run file's path: text or a PathLike, not a frames file (its name ends in .frames.h5)."""
    import os

    if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
        raise ConfigError(f"path = {path!r}: give the run file's path (CASE.h5)")
    if os.fspath(path).endswith(".frames.h5"):
        raise ConfigError(f"path = {os.fspath(path)!r} is a frames file's name: give the run file's (CASE.h5)")


class Simulation(StateClock):
    """A running case on one device.

    Args:
        case: a case name (see ``warpmps.case_names()``), a :class:`warpmps.Scene` (instance or
            subclass), a scene file (``path/to/scene.py``) or a :class:`Case` from make_case.
        device: 'cpu', 'cuda' (or 'cuda:N'); None picks CUDA when present.
        **overrides: case parameters by key (scene, solver or run settings), validated first.
    """

    def __init__(self, case=scenes.DEFAULT_CASE, device=None, **overrides):
        if not isinstance(case, Case):
            case = scenes.make_case(case, overrides)  # case = None raises ConfigError naming the choices
        elif case.scene is None or not dataclasses.is_dataclass(case.scene):
            raise ConfigError(f"case.scene = {case.scene!r} must be the scene's Params: build the Case with make_case")
        elif overrides:
            raise ConfigError("pass overrides with a case name or a Scene, or build the Case with make_case")
        self.case = case
        self.device = resolve_device(device)
        setup = scenes.build(case, self.device)
        self.model, self.state = setup.model, setup.state
        self.diagnostics = list(setup.diagnostics)
        if self.model.solver_config.on_escape == "remove":
            from .diagnostics import Escapes

            self.diagnostics += Escapes(self.model.solver_config.escape_warn_fraction).diagnostics()
        self.attrs = dict(setup.attrs)
        from .io.hdf5 import check_attrs

        check_attrs(self.attrs, f"case {case.name!r}")  # every attribute fits the run file, before any work
        from .kernels import reorder

        # the step's kernels and the sampling's, compiled once per machine (in parallel, with a word
        # when it takes a while; seconds spent: compile_seconds)
        sampling = [mod for d in self.diagnostics for mod in getattr(d, "modules", ())] + ([reorder] if setup.post_stages else [])  # compaction
        self.solver = Solver(self.model, self.state, extra_stages=[d.stage for d in self.diagnostics], post_stages=setup.post_stages,
                             preload=sampling)
        self.compile_seconds = self.solver.compile_seconds
        self.emitters = list(setup.post_stages)  # the emitters' stage makers (a batch combines its members')
        self.body_fates = setup.body_fates
        self.body_shapes = setup.body_shapes
        self.solids = setup.solids
        self.part_names = list(setup.part_names)  # the boundary's named parts, and each initial particle's part code by id
        self.particle_part = setup.particle_part if setup.particle_part is not None else np.zeros(0, np.int16)
        self.memory_estimate = setup.memory_estimate  # bytes of particle arrays on the device (estimated before allocation)
        self._compact = bool(setup.post_stages)  # particles come and go: compact the arrays at each sample
        self.series = {"time": []}
        self.series_meta = {"time": {"units": "s", "attrs": {}}}
        for d in self.diagnostics:
            self.series[d.name] = []
            self.series_meta[d.name] = {"units": d.units, "attrs": d.attrs}
        self.body_names = list(setup.body_names) if setup.body_names else [f"body_{k}" for k in range(self.model.body_count)]
        self.bodies = {"position": [], "orientation": [], "velocity": [], "angular_velocity": []}
        self.wall_time = 0.0
        self.stopped = None  # the GuardTrip that stopped the run, if any
        self.restarted_from = None  # the run file this simulation was restarted from
        self.interrupted = None  # why the last run stopped early (a signal's name), if it did
        self._stop_reason = None
        self.stop_signals = ("SIGINT",)  # signal names that run() turns into a clean stop (the CLI adds SIGTERM)
        self.on_batch = None  # callable(sim, t_end) after each batch of steps (the CLI's run-time estimate)
        self.output_index = 0  # samples taken after the initial one (output time k = k * output_interval)
        self._sample()

    # ------------------------------------------------------------------ clock and arrays
    @property
    def dt(self) -> float:
        """The last time step (s), as taken (shortened when it landed on an output time)."""
        return float(self.state.dt.numpy()[0])

    @property
    def dt_limit(self) -> float:
        """The last step's size from the stability limits (s), before any shortening to land on
        an output time: the step size the run is actually making."""
        return float(self.state.dt.numpy()[1])

    @property
    def particle_count(self) -> int:
        return int(self.state.particle_count.numpy()[0])

    @property
    def stages(self):
        return self.solver.stages

    def _select(self, kind):
        n = self.particle_count
        if kind is None:
            return slice(0, n)
        if kind not in KIND_NAMES:
            raise ValueError(f"kind = {kind!r}: choose one of {', '.join(KIND_NAMES)}")
        return np.nonzero(self.model.particle_kind.numpy()[:n] == KIND_NAMES[kind])[0]

    def _of_kind(self, arr, kind):
        """The active particles' values of arr (numpy copy), of one kind or all."""
        return arr.numpy()[self._select(kind)].copy()

    def positions(self, kind=None):
        """Particle positions (m), numpy [N, 3], of one kind or all active particles."""
        return self._of_kind(self.state.particle_x, kind)

    def velocities(self, kind=None):
        """Particle velocities (m/s), numpy [N, 3]."""
        return self._of_kind(self.state.particle_v, kind)

    def pressures(self, kind=None):
        """Particle pressures (Pa) of the last step."""
        return self._of_kind(self.state.particle_p, kind)

    def number_densities(self, kind=None):
        return self._of_kind(self.state.particle_n, kind)

    def ids(self, kind=None):
        return self._of_kind(self.model.particle_id, kind)

    def diameters(self, kind=None):
        return self._of_kind(self.model.particle_diameter, kind)

    # ------------------------------------------------------------------ running
    def step(self, n: int = 1):
        """Advance n time steps (no diagnostics sampled). Raises GuardTrip on a trip."""
        if not isinstance(n, numbers.Integral) or isinstance(n, (bool, np.bool_)) or n < 1:
            raise ConfigError(f"n = {n!r} is not a number of steps: allowed an int >= 1")
        n = int(n)
        self.solver.buffers.time_end.fill_(math.inf)
        t0 = _time.perf_counter()
        try:
            self.solver.run_steps(n)
            self.solver.check_guard()
        except GuardTrip as trip:
            self.stopped = trip
            raise
        finally:
            self.wall_time += _time.perf_counter() - t0

    def body_state(self):
        """Per-body centre of mass (m) [K, 3], orientation (x, y, z, w) [K, 4], velocity (m/s) and
        angular velocity (rad/s) [K, 3], as numpy arrays."""
        k = self.model.body_count
        q = self.state.body_q.numpy()[:k].astype(np.float64)
        return {"position": q[:, :3], "orientation": q[:, 3:], "velocity": self.state.body_v.numpy()[:k].astype(np.float64),
                "angular_velocity": self.state.body_w.numpy()[:k].astype(np.float64)}

    def _sample(self):
        if self._compact:  # drop removed slots (and sort by cell) so that every output sees active particles only
            self.solver.check_guard()
            self.solver.reorder()
        self.series["time"].append(self.time)
        for d in self.diagnostics:
            self.series[d.name].append(np.asarray(d.sample(self), dtype=np.float64))
        if self.model.body_count:
            for key, val in self.body_state().items():
                self.bodies[key].append(val)

    def fates(self):
        """Each body's fate now (strings), where the scene defines fates (the bridge's logs), else None."""
        return self.body_fates(self) if self.body_fates is not None else None

    def bodies_array(self, name):
        """/bodies/<name> as a numpy array [T, K, 3 or 4]."""
        if name not in self.bodies:
            raise KeyError(f"no body series {name!r}: allowed {', '.join(map(repr, self.bodies))}")
        return np.asarray(self.bodies[name])

    def run(self, duration: float | None = None, progress: bool = False, raise_on_trip: bool = True, on_output=None, outputs=None):
        """Run for ``duration`` simulated seconds (default: the case's), sampling diagnostics every
        output interval. On a guard trip the run stops with the last good state and the samples so
        far; the GuardTrip is raised (or returned, with raise_on_trip=False). ``on_output(sim)`` is
        called after each sample (off the step's hot path). ``outputs``: a
        :class:`warpmps.Recorder` that writes the run file, USD stage and frames as the CLI does
        (its final run file is written at the end, also after a guard trip)."""
        duration = self.case.run.duration if duration is None else duration
        if not isinstance(duration, numbers.Real) or isinstance(duration, (bool, np.bool_)):
            raise ConfigError(f"duration = {duration!r} must be a number of seconds > 0 (simulated time; None: the case's)")
        duration = float(str(duration)) if isinstance(duration, np.floating) and duration.dtype.itemsize < 8 else float(duration)
        for key, flag in (("progress", progress), ("raise_on_trip", raise_on_trip)):
            if not isinstance(flag, (bool, np.bool_)):
                raise ConfigError(f"{key} = {flag!r} must be True or False")
        if not (math.isfinite(duration) and duration >= 1e-9):
            raise ConfigError(f"duration = {duration!r} is out of range: allowed [1e-09, inf) s")
        if on_output is not None and not callable(on_output):
            raise ConfigError(f"on_output = {on_output!r} must be a function of the Simulation, called after each sample, or None")
        if self.on_batch is not None and not callable(self.on_batch):  # else a TypeError after the first batch of steps
            raise ConfigError(f"on_batch = {self.on_batch!r} must be a function (sim, t_end), called after each batch of steps, or None")
        if outputs is not None and not all(callable(getattr(outputs, k, None)) for k in ("open", "on_output", "close")):
            raise ConfigError(f"outputs = {outputs!r} must be a warpmps.Recorder (or None)")
        interval = self.case.run.output_interval
        t_start = self.time
        t_end = t_start + duration
        if outputs is not None:
            outputs.open(self, t_end)
            user_cb = on_output

            def on_output(sim):
                outputs.on_output(sim)
                if user_cb is not None:
                    user_cb(sim)
        try:
            with _stop_on_signals(self, self.stop_signals):
                result = self._run(t_start, t_end, interval, progress, raise_on_trip, on_output)
            if self.interrupted is not None:  # stopped between steps by a signal: the outputs hold this state
                if outputs is not None:
                    outputs.close(self, status="interrupted")
                raise Interrupted(self.interrupted, self.time, self.steps, outputs.run_file if outputs is not None else None)
        except (GuardTrip, Interrupted):
            if outputs is not None:
                outputs.close(self)  # the samples up to the last good state
            raise
        except BaseException:
            if outputs is not None:
                outputs.close(self, write=False)  # a failed write or an interrupt: the last checkpoint stands
            raise
        if outputs is not None:
            outputs.close(self)
        return result

    def _run(self, t_start, t_end, interval, progress, raise_on_trip, on_output):
        bar = ProgressBar(t_end, label=self.case.name, start=t_start, enabled=progress)
        t0 = _time.perf_counter()
        try:
            def after_batch(t, n):
                if progress:
                    bar.update(t, self.steps, self.dt_limit)
                if self.on_batch is not None:
                    self.on_batch(self, t_end)

            progress_cb = after_batch if progress or self.on_batch is not None else None
            self.interrupted = None
            while not self.solver.reached(self.time, t_end):
                target = (self.output_index + 1) * interval
                if self.solver.reached(self.time, target):  # already there (a run that ended between output times)
                    self.output_index += 1
                    continue
                target = min(target, t_end)
                self.solver.advance_to(target, on_progress=progress_cb, should_stop=self._stop_requested)
                at_output = self.solver.reached(self.time, (self.output_index + 1) * interval)
                if self._stop_reason is not None and not (at_output or self.solver.reached(self.time, t_end)):
                    self.interrupted = self._stop_reason  # between output times: no sample, the checkpoint holds the state
                    break
                if at_output:
                    self.output_index += 1
                self._sample()
                if on_output is not None:
                    on_output(self)
                if self._stop_reason is not None and not self.solver.reached(self.time, t_end):
                    self.interrupted = self._stop_reason
                    break
        except GuardTrip as trip:
            self.stopped = trip
            bar.close(f"stopped: {trip}")
            self.wall_time += _time.perf_counter() - t0
            if raise_on_trip:
                raise
            return trip
        finally:
            if self.stopped is None:
                self.wall_time += _time.perf_counter() - t0
        bar.close(f"interrupted ({self.interrupted}) at t = {self.time:.6g} s, step {self.steps}" if self.interrupted else None)
        self._stop_reason = None
        return None

    # ------------------------------------------------------------------ interrupts
    def request_stop(self, reason="stop requested"):
        """Ask a running ``run`` to stop after the current batch of whole steps (safe from a
        signal handler or another thread): the outputs are written for that state and ``run``
        raises :class:`Interrupted`, from which ``Simulation.restart`` continues bit for bit."""
        self._stop_reason = str(reason)

    def _stop_requested(self):
        return self._stop_reason is not None

    def series_array(self, name):
        """The series ``name`` (sampled at the output times ``series_array("time")``) as a numpy array."""
        if name not in self.series:
            raise KeyError(f"no series {name!r} in this run: allowed {', '.join(map(repr, self.series))}")
        return np.asarray(self.series[name])

    # ------------------------------------------------------------------ restart
    @classmethod
    def restart(cls, path, device=None, changed_scene=None):
        """A Simulation continued from the checkpoint in the run file ``path``. A scene from a
        file is rebuilt from the source stored in the run file; if that file has changed since,
        ``changed_scene`` must say which to use, ``"stored"`` or ``"file"``."""
        import os

        import h5py

        from .io.checkpoint import case_from_file, read_checkpoint

        _check_run_path(path)
        if not os.path.isfile(path):
            raise ConfigError(f"path = {os.fspath(path)!r} is {'a folder' if os.path.isdir(path) else 'not there'}: give a run file (CASE.h5)")
        with h5py.File(path, "r") as f:
            if "checkpoint" not in f:
                raise ValueError(f"{path} holds no checkpoint (write one with write(path, checkpoint=True))")
            sim = cls(case_from_file(f, changed_scene=changed_scene), device=device)
            read_checkpoint(sim, f)
        sim.restarted_from = str(path)
        return sim

    # ------------------------------------------------------------------ output
    def write(self, path, checkpoint=True, status=None):
        """Write the HDF5 run file (atomically: written beside, then renamed; missing parent
        folders are created)."""
        import os

        from .io.hdf5 import write_run

        _check_run_path(path)
        if not isinstance(checkpoint, (bool, np.bool_)):
            raise ConfigError(f"checkpoint = {checkpoint!r} must be True or False")
        if status is not None and status not in RUN_STATUSES:
            raise ConfigError(f"status = {status!r}: allowed None or {', '.join(map(repr, RUN_STATUSES))}")
        if os.path.isdir(path):
            raise ConfigError(f"path = {os.fspath(path)!r} is a folder: give the run file's path (CASE.h5)")
        parent = os.path.dirname(os.fspath(path))
        if parent:
            os.makedirs(parent, exist_ok=True)

        write_run(self, path, checkpoint=checkpoint, status=status)

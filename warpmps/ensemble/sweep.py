"""Ensembles of runs: seeds x a parameter grid, run serially or as Dask tasks, summarised per member.

    from warpmps.ensemble import Sweep, plan, probabilities, table
    members = plan("bridge_small", seeds=20, grid={"deck_clearance": [1.7, 2.0, 2.3], "jitter_yaw": [10.0]})
    Sweep("bridge_small", members, duration=3.6, out_dir="out/sweep", scheduler="local").run()
    rows = probabilities(table("out/sweep"), by=["deck_clearance"])   # P(blocked) with its Wilson interval

Members
-------
``plan(case, seeds, grid)`` gives one :class:`Member` per (seed, grid point): the seeds outer,
the grid points (``itertools.product`` of the grid's value lists, in the grid's key order) inner,
numbered 0, 1, 2, ... in that order. A member's randomness comes from its seed alone: the scene's
``seed`` parameter (the bridge's release jitter, ``jitter_position`` / ``jitter_yaw``; with both 0
the seeds change nothing, and ``plan`` warns). Every member's configuration is validated by
``make_case`` before any work. A grid value list of one value is a fixed override for every member.

Files (``out_dir``)
-------------------
- ``sweep.json``: the sweep's arguments (case, duration, hold time, members). A sweep started
  again into the same folder with the same arguments runs only the members without a summary;
  with other arguments it is refused.
- ``members/m0000/CASE.h5``: each member's run file (the Recorder's, no USD), written when the run opens its files and at its end
  (also after a guard trip: the samples up to the last good state).
- ``members/m0000/summary.json``: the member's summary with the duration and hold time it was
  made with, written atomically when it finishes (in a batched sweep, as its batch ends; on a
  Dask worker, by the worker). A member without it, or with one of another duration or hold
  time, has not finished (a killed sweep) and is run again.
- ``sweep.h5`` / ``sweep.csv``: one row per finished member (index, seed, the parameters, every
  summary field; ``seed`` is -1 for a case without a seed parameter, a parameter's None is NaN),
  rebuilt after each finished member. ``sweep.h5`` holds one dataset per column under
  ``/columns`` and the attributes ``case``, ``duration``, ``hold_time``, ``grid`` (JSON),
  ``seeds`` (JSON), ``parameters`` and ``columns`` (JSON, the order), ``units`` (JSON),
  ``members_total``, ``members_done``. :func:`table` reads it back.
- ``.warpmps.lock``: one sweep at a time in a folder (each member's folder has its run's lock).

Summaries
---------
Every member: ``status`` ("ok", or "tripped" when the guard stopped it; its summary is then over
the samples up to the last good state), ``message`` (the GuardTrip's text, or ""), ``time_end``
(s, model time reached), ``steps``, ``particles`` (at the end), ``wall_s`` (s: build, run and
writing), ``run_wall_s`` (s: the Simulation's own stepping and sampling), ``device`` and
``run_file`` (relative to ``out_dir``).

Bridge cases (a scene with log fates and the ``level_upstream`` and ``deck_force`` series: the
built-in ``bridge`` and ``bridge_small``) add, with the fates of
:mod:`warpmps.scenes.bridge.fates` evaluated at every output time:

- ``blocked``: the blocking rule. The bridge is blocked when some log is "held at the bridge" at
  consecutive output times spanning at least ``hold_time`` seconds of model time (default 1 s;
  a log held at m consecutive samples has been held (m - 1) output intervals; ``hold_time`` = 0:
  held at any one sample).
- ``first_hold_time`` (s): the first output time at which any log is held at the bridge (NaN:
  never); ``blocked_time`` (s): the first output time at which the rule is met (NaN: never);
  ``longest_hold`` (s): the longest such hold of any log.
- ``logs_released``, ``logs_held``, ``logs_passed``, ``logs_on_roads``, ``logs_upstream``: the
  logs' fates at the end ("held at the bridge", "passed under the bridge", "on a road", "in the
  channel upstream").
- ``level_upstream_max`` (m): the largest upstream level (``level_upstream``, 1 m x scale
  upstream of the deck face). ``level_reference`` (m): the level at ``level_reference_time``, the
  last output time at or before the first log's scheduled release (the unblocked flow just before
  any log is in the water; the run's start for a case without logs). ``backwater_rise`` (m): the
  largest upstream level from then on minus ``level_reference``.
- ``deck_force_max`` (N): the largest |horizontal deck force| (``deck_force``, world horizontal
  component) over the output times.
- ``mass_balance_max`` (kg): the largest |``mass_balance``| (water mass against inflow minus
  outflow, :class:`warpmps.diagnostics.ParticleAccounting`); ``mass_balance_rel``: that over the
  initial water mass; ``escaped_mass`` (kg): the water removed as escapes by the end.

Other cases: ``<series>_last``, ``<series>_max`` and ``<series>_min`` of every scalar series.

Engines
-------
``scheduler=None`` (the Python default): the members one after another in this process.
``scheduler="auto"`` (the default of ``warpmps sweep``): a local cluster as below when Dask is
installed and it would have two or more workers (several GPUs, or a CPU sweep on a machine with
several cores), else serial; ``Sweep.engine`` (and the command's first line) says which and why.
``scheduler="local"``: a Dask
``LocalCluster`` of ``workers`` worker processes of one thread each (default: one per GPU on a
CUDA sweep, worker k on ``cuda:{k mod GPUs}``; else the CPU cores, as Warp's CPU kernels use one);
any other string: the address of a running Dask scheduler (``tcp://host:8786``), whose workers
must see ``out_dir`` (a shared file system) and have warpmps installed. Each worker starts Warp
itself in its process; the kernels it compiles land in Warp's kernel cache on disk, which the
workers share (Warp builds each module in a folder of its own process and renames it into
place). Results stream back as members finish; this process writes the summaries and the table.
Dask is needed only there (``pip install warpmps[ensemble]``). A Python script that uses
``scheduler="local"`` must start the sweep under ``if __name__ == "__main__":`` (the worker
processes are spawned and import the script). A sweep on ``"cuda:N"`` keeps every worker on that
GPU; more workers than GPUs (``workers=``) share them.
A member stopped mid-run (a killed sweep) is run again from its start: the members write no
intermediate checkpoints.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import numbers
import os
import sys
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..config import ConfigError

DASK_MISSING = "the Dask engine needs `pip install warpmps[ensemble]` (dask[distributed])"
FORMAT = "warpmps-sweep 1"

UNITS = {"time_end": "s", "wall_s": "s", "run_wall_s": "s", "first_hold_time": "s", "blocked_time": "s", "longest_hold": "s",
         "level_upstream_max": "m", "level_reference": "m", "level_reference_time": "s", "backwater_rise": "m",
         "deck_force_max": "N", "mass_balance_max": "kg", "mass_balance_rel": "1", "escaped_mass": "kg"}
"""Units of the summary fields (the other bridge fields are counts, flags or text)."""


class SweepError(RuntimeError):
    """Some members failed with an error other than a guard trip (a guard trip is a result, not a
    failure). The others finished and are in the table; a failed member has no summary, so
    running the sweep again retries it."""

    def __init__(self, message, failed):
        super().__init__(message)
        self.failed = failed


class ClusterError(RuntimeError):
    """The Dask cluster could not be started or reached."""


# ---------------------------------------------------------------------------------- members


@dataclass(frozen=True)
class Member:
    """One run of a sweep: its number, its seed (the scene's ``seed`` parameter; None for a case
    without one) and its parameters (name -> value, every grid key)."""

    index: int
    seed: int | None
    params: dict = field(default_factory=dict, hash=False)

    def overrides(self) -> dict:
        """The keyword arguments of its Simulation: the parameters and the seed."""
        out = dict(self.params)
        if self.seed is not None:
            out["seed"] = self.seed
        return out

    @property
    def name(self) -> str:
        """Its folder's name, ``m0000``."""
        return f"m{self.index:04d}"

    def label(self) -> str:
        parts = ([f"seed={self.seed}"] if self.seed is not None else []) + [f"{k}={v!r}" for k, v in self.params.items()]
        return f"{self.name} ({', '.join(parts)})" if parts else self.name

    def to_dict(self) -> dict:
        return {"index": self.index, "seed": self.seed, "params": _jsonable(self.params)}

    @classmethod
    def from_dict(cls, d) -> Member:
        return cls(int(d["index"]), None if d.get("seed") is None else int(d["seed"]), dict(d.get("params") or {}))


def member_dir(out_dir, index) -> str:
    """``out_dir/members/m{index:04d}``: a member's folder."""
    return os.path.join(os.fspath(out_dir), "members", f"m{int(index):04d}")


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _jsonable(v):
    """Python natives for JSON: numpy scalars as numbers, tuples and arrays as lists, NaN as None."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if _is_int(v):
        return int(v)
    if isinstance(v, numbers.Real):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def _scene(case):
    from ..scenes import resolve_scene

    return resolve_scene(case)


def _case_label(case) -> str:
    """How sweep.json names the case: a case name, a scene file's absolute path, or a Scene's name."""
    if isinstance(case, str):
        return os.path.abspath(case) if case.endswith(".py") else case
    return _scene(case).name


def _task_case(case):
    """The case as a Dask task gets it: a name or a scene file's absolute path (each worker
    resolves it), else the Scene itself (pickled)."""
    if isinstance(case, str):
        return os.path.abspath(case) if case.endswith(".py") else case
    return case


MAX_MEMBERS = 100_000
"""The most members a sweep plans (seeds x grid points): each is validated when planned."""


def _seed_list(seeds, seed0):
    if _is_int(seeds):
        if not 1 <= seeds <= MAX_MEMBERS:  # 1e8 seeds used to hang in planning, gigabytes deep
            raise ConfigError(f"seeds = {seeds!r} is out of range: allowed 1..{MAX_MEMBERS:,} seeds (or a list of seeds)")
        if not _is_int(seed0) or seed0 < 0:
            raise ConfigError(f"seed0 = {seed0!r} must be an integer >= 0 (the first seed)")
        return [int(seed0) + k for k in range(int(seeds))], False
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
        raise ConfigError(f"seeds = {seeds!r} must be a number of seeds >= 1 or a list of seeds (integers >= 0)")
    out = list(seeds)
    if not out:
        raise ConfigError("seeds = []: give at least one seed")
    for s in out:
        if not _is_int(s) or s < 0:
            raise ConfigError(f"seeds: {s!r} is not a seed: allowed integers >= 0")
    out = [int(s) for s in out]
    dup = sorted({s for s in out if out.count(s) > 1})
    if dup:
        raise ConfigError(f"seeds: {', '.join(map(str, dup))} given twice: give each seed once")
    return out, True


def check_grid_name(name, types, case_name, where="grid"):
    """Refuse a swept parameter that is not one (``types``: the case's parameter types): the seed
    and the duration are given otherwise. ``where``: how the message names the option."""
    if name == "seed":
        raise ConfigError(f"{where}: 'seed' is given by seeds (--seeds N and --seed0 S, or a list of seeds), not by the grid")
    if name == "duration":
        raise ConfigError(f"{where}: 'duration' is the Sweep's duration (--duration; every member runs as long), not a grid parameter")
    if name not in types:
        allowed = ", ".join(sorted(set(types) - {"seed", "duration"}))
        raise ConfigError(f"{where}: unknown parameter {name!r} for case {case_name!r}: allowed keys are {allowed}")


def plan(case, seeds=1, grid=None, seed0=0):
    """The members of a sweep: ``seeds`` x the parameter grid, validated before any work.

    Args:
        case: a case name, a scene file (.py) or a :class:`warpmps.Scene`.
        seeds: a number N of seeds (``seed0``, ..., ``seed0 + N - 1``) or an explicit list of seeds
            (integers >= 0). A case without a ``seed`` parameter takes only ``seeds = 1``.
        grid: parameter name -> list of values (scene, solver or run settings; not ``seed``, which
            ``seeds`` gives, nor ``duration``, which the Sweep gives). None: no parameters.
        seed0: the first seed when ``seeds`` is a number.

    Returns:
        a list of :class:`Member`, seeds outer and grid points inner.

    Raises:
        ConfigError naming the parameter (an unknown key, a bad value, a value list that is empty
        or repeats a value) or the member whose combination of values the case refuses.
    """
    from ..config import check_type
    from ..scenes import allowed_keys

    sc = _scene(case)
    keys = allowed_keys(sc)
    types = {k: t for group in keys.values() for k, t in group.items()}
    grid = {} if grid is None else grid
    if not isinstance(grid, dict):
        raise ConfigError(f"grid = {grid!r} must be a dict: parameter name -> list of values")
    values = {}
    for name, vals in grid.items():
        if not isinstance(name, str):
            raise ConfigError(f"grid: key {name!r} must be a parameter name (str)")
        check_grid_name(name, types, sc.name)
        if isinstance(vals, (str, bytes, dict)) or not hasattr(vals, "__iter__"):
            raise ConfigError(f"grid[{name!r}] = {vals!r} must be a list of values (one value: [{vals!r}])")
        vals = [check_type(name, v, types[name]) for v in vals]
        if not vals:
            raise ConfigError(f"grid[{name!r}] = []: give at least one value")
        seen = []
        for v in vals:
            if v in seen:
                raise ConfigError(f"grid[{name!r}]: {v!r} given twice: give each value once")
            seen.append(v)
        values[name] = vals
    seed_list, explicit = _seed_list(seeds, seed0)
    total = len(seed_list) * math.prod(len(v) for v in values.values())
    if total > MAX_MEMBERS:
        raise ConfigError(f"the sweep would have {total:,} members ({len(seed_list):,} seeds x "
                          f"{' x '.join(str(len(v)) for v in values.values()) or '1'} grid points): allowed at most {MAX_MEMBERS:,}")
    has_seed = "seed" in keys["scene"]
    if not has_seed:
        if explicit or len(seed_list) > 1:
            raise ConfigError(f"seeds = {seeds!r}: case {sc.name!r} has no 'seed' parameter, so every seed would give the same run: "
                              "allowed seeds = 1")
        if seed0 != 0:
            raise ConfigError(f"seed0 = {seed0!r}: case {sc.name!r} has no 'seed' parameter; leave seed0 out")
        seed_list = [None]
    names = list(values)
    members = []
    for seed in seed_list:
        for point in itertools.product(*(values[n] for n in names)):
            members.append(Member(len(members), seed, dict(zip(names, point))))
    cases = [_validated_case(sc, m) for m in members]
    if len(seed_list) > 1 and all(getattr(c.scene, "jitter_position", None) == 0 and getattr(c.scene, "jitter_yaw", None) == 0
                                  for c in cases):
        warnings.warn(f"case {sc.name!r}: jitter_position = jitter_yaw = 0 in every member, so the seeds change nothing (the seed draws "
                      "only the release jitter): set jitter_position and / or jitter_yaw in the grid", stacklevel=2)
    return members


def _validated_case(scene, member):
    from ..scenes import make_case

    try:
        return make_case(scene, member.overrides())
    except ConfigError as e:
        raise ConfigError(f"{e} (member {member.label()})") from None


# ---------------------------------------------------------------------------------- one member


def _is_bridge(sim) -> bool:
    return sim.body_fates is not None and "level_upstream" in sim.series and "deck_force" in sim.series and "release_time" in sim.attrs


def blocking(times, held, hold_time=1.0) -> dict:
    """The blocking rule over fates sampled at output times.

    Args:
        times: the output times (s), [T].
        held: [T, K] booleans, log k "held at the bridge" at time j.
        hold_time: how long (s) a log must be held, at consecutive output times, to block.

    Returns:
        ``blocked``, ``first_hold_time``, ``blocked_time``, ``longest_hold`` (see the module
        docstring; NaN where undefined).
    """
    from ..config import check_range

    check_range("hold_time", hold_time, 0.0, None)  # -1 s made every held log "blocked"
    t = np.asarray(times, np.float64)
    h = np.asarray(held, bool)
    if len(t) and (h.ndim not in (1, 2) or h.shape[0] != len(t)):
        raise ValueError(f"held has the shape {h.shape}: it must be [T, K] with T = {len(t)}, one row per output time")
    h = h.reshape(len(t), -1) if len(t) else np.zeros((0, 0), bool)
    tol = 1e-9 * max(1.0, abs(float(hold_time)))
    first = float(t[np.argmax(h.any(axis=1))]) if h.size and h.any() else math.nan
    blocked_at = math.inf
    longest = math.nan
    for k in range(h.shape[1]):
        start = None
        for j in range(len(t)):
            if not h[j, k]:
                start = None
                continue
            if start is None:
                start = j
            span = float(t[j] - t[start])
            longest = span if math.isnan(longest) else max(longest, span)
            if span >= hold_time - tol:
                blocked_at = min(blocked_at, float(t[j]))
    blocked = math.isfinite(blocked_at)
    return {"blocked": bool(blocked), "first_hold_time": first, "blocked_time": blocked_at if blocked else math.nan,
            "longest_hold": longest}


def backwater(times, level, release_times) -> dict:
    """``level_upstream_max``, ``level_reference``, ``level_reference_time`` and
    ``backwater_rise`` (see the module docstring) of the upstream level series."""
    t = np.asarray(times, np.float64)
    lvl = np.asarray(level, np.float64)
    rel = np.asarray(release_times, np.float64).ravel()
    t_ref = float(rel[0]) if rel.size else float(t[0])
    j = max(0, int(np.searchsorted(t, t_ref + 1e-9 * max(1.0, abs(t_ref)), side="right")) - 1)
    ref = float(lvl[j])
    return {"level_upstream_max": float(lvl.max()), "level_reference": ref, "level_reference_time": float(t[j]),
            "backwater_rise": float(lvl[j:].max() - ref)}


def _bridge_summary(sim, fates_at, hold_time):
    from ..scenes.bridge.fates import FATES

    t = sim.series_array("time")
    held = np.array([[f == FATES[2] for f in row] for row in fates_at], bool).reshape(len(t), -1)
    out = blocking(t, held, hold_time)
    last = fates_at[-1] if fates_at else []
    out.update({"logs_released": sum(f != FATES[0] for f in last), "logs_held": last.count(FATES[2]), "logs_passed": last.count(FATES[1]),
                "logs_on_roads": last.count(FATES[3]), "logs_upstream": last.count(FATES[4])})
    out.update(backwater(t, sim.series_array("level_upstream"), sim.attrs["release_time"]))
    force = sim.series_array("deck_force").reshape(len(t), -1)
    out["deck_force_max"] = float(np.max(np.abs(force[:, 0])))
    if "mass_balance" in sim.series:
        mb = np.abs(sim.series_array("mass_balance"))
        out["mass_balance_max"] = float(mb.max())
        m0 = float(sim.series_array("water_mass")[0]) if "water_mass" in sim.series else 0.0
        out["mass_balance_rel"] = out["mass_balance_max"] / m0 if m0 > 0 else math.nan
    out["escaped_mass"] = float(sim.series_array("escaped_mass")[-1]) if "escaped_mass" in sim.series else 0.0
    return out


def _series_summary(sim):
    out = {}
    for name in sim.series:
        if name == "time":
            continue
        a = np.asarray(sim.series[name], np.float64)
        if a.ndim != 1 or not a.size:
            continue  # vectors (forces, ...) are left out
        out[f"{name}_last"], out[f"{name}_max"], out[f"{name}_min"] = float(a[-1]), float(a.max()), float(a.min())
    return out


def _fates_now(sim):
    with warnings.catch_warnings():  # "no log released yet": expected early in a run
        warnings.simplefilter("ignore")
        return list(sim.fates())


def run_member(case, member, duration, out_dir, device=None, hold_time=1.0, progress=False):
    """Run one member and return its summary (a dict; see the module docstring).

    Builds ``Simulation(case, device=device, seed=member.seed, **member.params)``, runs it for
    ``duration`` model seconds writing its run file ``out_dir/members/m{index:04d}/CASE.h5``
    (HDF5 through the Recorder, no USD), and summarises it. A guard trip is a result: status
    "tripped" and its message (the run file holds the samples up to the last good state).
    Writes no summary.json (the Sweep does)."""
    t0 = time.perf_counter()
    return _run_prepared(_prepare_member(case, member, duration, out_dir, device), duration, hold_time, out_dir, t0, progress=progress)


def _run_prepared(prepared, duration, hold_time, out_dir, t0, progress=False):
    """Run a member built by :func:`_prepare_member` alone and summarise it (``wall_s`` from t0)."""
    sim, rec, fates_at = prepared
    trip = sim.run(float(duration), progress=progress, raise_on_trip=False, outputs=rec,
                   on_output=(lambda s: fates_at.append(_fates_now(s))) if fates_at is not None else None)
    return _summarise(sim, rec, trip, fates_at, hold_time, out_dir, time.perf_counter() - t0)


def _prepare_member(case, member, duration, out_dir, device):
    """(sim, recorder, fates_at) of a member about to run: fates_at lists the fates at each sample
    (the initial one's so far) for the bridge, else None."""
    from ..recorder import Recorder
    from ..simulation import Simulation

    sim = Simulation(case, device=device, **member.overrides())
    folder = member_dir(out_dir, member.index)
    rec = Recorder(folder, usd=False, checkpoint_interval=2.0 * float(duration))  # one run file, at the end: a member reruns from its start
    fates_at = [_fates_now(sim)] if _is_bridge(sim) else None
    return sim, rec, fates_at


def _summarise(sim, rec, trip, fates_at, hold_time, out_dir, wall_s, batch_size=1):
    summary = {"status": "tripped" if trip is not None else "ok", "message": str(trip) if trip is not None else "",
               "time_end": sim.time, "steps": sim.steps, "particles": sim.particle_count}
    summary.update(_bridge_summary(sim, fates_at, hold_time) if fates_at is not None else _series_summary(sim))
    summary.update({"wall_s": wall_s, "run_wall_s": sim.wall_time, "device": str(sim.device), "batch_size": int(batch_size),
                    "run_file": os.path.relpath(rec.run_file, os.fspath(out_dir))})
    return summary


class _Failure(str):
    """A member's failure as run_batch returns it: "ExceptionType: message" (a plain string, so
    that it pickles back from a Dask worker whatever the exception was)."""

    @classmethod
    def of(cls, exc):
        return cls(f"{type(exc).__name__}: {exc}")


def run_batch(case, members, duration, out_dir, device=None, hold_time=1.0, batch="auto", progress=False, on_done=None):
    """Run members of one parameter point (they differ by seed) in batches of ``batch`` members on
    one device (warpmps.batch.Batch; "auto": as many as the device memory holds,
    :func:`warpmps.batch.auto_batch_size`, one on the CPU), and return [(member, summary or the
    _Failure that failed it)], each summarised as :func:`run_member` does (``wall_s``: the
    batch's, ``batch_size``: its members). A batch of one, or members that cannot share a batch
    (warpmps.batch.check_members says why, in a warning), run alone, each built once.

    A member that fails to build fails alone: the batch is made of the next members that build.
    ``on_done(results)``, if given, is called with each batch's [(member, summary or _Failure)] as
    soon as it is done (so that a caller records them before the next batch runs: a killed sweep
    then loses only the batch it was running). The batch is freed before the next one's size is
    measured."""
    from ..batch import Batch, auto_batch_size, check_members
    from ..simulation import Interrupted

    members = list(members)
    out = []

    def emit(done):
        out.extend(done)
        if done and on_done is not None:
            on_done(done)

    while members:
        t0 = time.perf_counter()
        group, chunk, built_s, size = [], [], [], None
        while members and (size is None or len(group) < size):
            m = members.pop(0)
            t_build = time.perf_counter()
            try:
                prepared = _prepare_member(case, m, duration, out_dir, device)
                if size is None:
                    size = auto_batch_size(prepared[0], len(members) + 1) if batch == "auto" else min(int(batch), len(members) + 1)
            except (Interrupted, KeyboardInterrupt):
                raise
            except Exception as e:  # noqa: BLE001  (this member failed to build: the others go on)
                emit([(m, _Failure.of(e))])
                continue
            group.append(prepared)
            chunk.append(m)
            built_s.append(time.perf_counter() - t_build)
            prepared = None
        for done in _run_group(group, chunk, built_s, t0, duration, hold_time, out_dir, progress, Batch, check_members):
            emit(done)
        group = chunk = None
        _release(device)
    return out


def _run_group(group, chunk, built_s, t0, duration, hold_time, out_dir, progress, Batch, check_members):
    """Run built members (``group``: _prepare_member's, of ``chunk``) as one batch, or one by one
    when there is one or check_members refuses them; yields [(member, summary or _Failure)] as
    they finish. Each member alone is dropped from ``group`` once it has run."""
    from ..simulation import Interrupted

    if not group:
        return
    why = None
    if len(group) > 1:
        try:
            check_members([g[0] for g in group])
        except ConfigError as e:
            why = str(e)
            warnings.warn(f"members {chunk[0].name}-{chunk[-1].name} run alone, not as a batch: {why}", stacklevel=3)
    if len(group) == 1 or why is not None:
        for k, m in enumerate(chunk):
            prepared, group[k] = group[k], None
            try:  # wall_s: its own build and run
                result = _run_prepared(prepared, duration, hold_time, out_dir, time.perf_counter() - built_s[k])
            except (Interrupted, KeyboardInterrupt):
                raise
            except Exception as e:  # noqa: BLE001
                result = _Failure.of(e)
            prepared = None
            yield [(m, result)]
        return
    try:
        b = Batch([g[0] for g in group])

        def on_output(k, sim):
            if group[k][2] is not None:
                group[k][2].append(_fates_now(sim))

        trips = b.run(float(duration), progress=progress, outputs=[g[1] for g in group], on_output=on_output)
    except (Interrupted, KeyboardInterrupt):
        raise
    except Exception as e:  # noqa: BLE001  (this batch failed: its members are retried by a rerun, the next batches go on)
        yield [(m, _Failure.of(e)) for m in chunk]
        return
    wall = time.perf_counter() - t0
    yield [(m, _summarise(sim, rec, trip, fates_at, hold_time, out_dir, wall, batch_size=len(group)))
           for (sim, rec, fates_at), m, trip in zip(group, chunk, trips)]


def _release(device):
    """Free what the last batch held before the next one's size is measured from the free memory."""
    import gc

    gc.collect()
    if device is None or str(device).startswith("cuda"):
        from .. import runtime

        wp = runtime.init()
        if wp.is_cuda_available():
            wp.synchronize()


def pick_device(device, rank, gpu_count):
    """The device of worker ``rank`` (an integer) for a sweep on ``device``: with several GPUs,
    ``"cuda"`` (or None, where CUDA is present) becomes ``cuda:{rank mod gpu_count}``, so that a
    local cluster of one worker per GPU puts one worker on each; anything else is kept."""
    if gpu_count > 1 and device in (None, "cuda"):
        return f"cuda:{int(rank) % int(gpu_count)}"
    return device


def _gpu_count():
    from .. import runtime

    wp = runtime.init()
    return int(wp.get_cuda_device_count()) if wp.is_cuda_available() else 0


def _member_task(case, members, duration, out_dir, device, hold_time, batch=1):
    """A Dask task: members (one, or a batch's: :func:`run_batch`) in a worker process; returns
    [(member, summary)]. Warp is started here, in the worker's own
    process (quietly, once per process); its kernels load from the shared on-disk cache. With
    several GPUs, worker k runs on ``cuda:{k mod GPUs}`` (:func:`pick_device`)."""
    count = _gpu_count()
    if count > 1:
        try:
            from distributed import get_worker

            rank = int(get_worker().name)
        except (ImportError, ValueError, TypeError):  # not in a worker, or a worker named otherwise: the first GPU
            rank = 0
        device = pick_device(device, rank, count)
    if batch == 1:
        return [(m, run_member(case, m, duration, out_dir, device=device, hold_time=hold_time)) for m in members]

    def on_done(done):  # each batch's summaries written here as it ends: a killed sweep keeps them (out_dir is shared)
        for m, summary in done:
            if not isinstance(summary, _Failure):
                write_summary(out_dir, m, summary, duration, hold_time)

    return run_batch(case, members, duration, out_dir, device=device, hold_time=hold_time, batch=batch, on_done=on_done)


# ---------------------------------------------------------------------------------- files


def _write_text_atomic(path, text):
    from ..io import replaced_atomically

    with replaced_atomically(path) as tmp:
        with open(tmp, "w", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())


def write_summary(out_dir, member, summary, duration, hold_time):
    """Write ``members/m0000/summary.json`` atomically: the member, the duration and hold time it
    was run and judged with, and its summary (JSON-safe: NaN as null). Returns the summary as written."""
    summary = _jsonable(summary)
    folder = member_dir(out_dir, member.index)
    os.makedirs(folder, exist_ok=True)
    record = {"member": member.to_dict(), "duration": float(duration), "hold_time": float(hold_time), "summary": summary}
    _write_text_atomic(os.path.join(folder, "summary.json"), json.dumps(record, indent=1, allow_nan=False) + "\n")
    return summary


def _column(values):
    """A list of cell values as one numpy column: bool, int64, float64 (None -> NaN) or str."""
    vals = list(values)
    if vals and all(isinstance(v, (bool, np.bool_)) for v in vals):
        return np.array(vals, bool)
    if vals and all(_is_int(v) for v in vals):
        return np.array(vals, np.int64)
    if all(v is None or (isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))) for v in vals):  # all None too: NaN
        return np.array([math.nan if v is None else float(v) for v in vals], np.float64)
    return np.array(["" if v is None else (v if isinstance(v, str) else json.dumps(_jsonable(v))) for v in vals], dtype=str)


def _rows(members, done):
    names = []
    for m in members:
        for k in m.params:
            if k not in names:
                names.append(k)
    fields = []
    for m in members:
        for k in done.get(m.index, {}):
            if k not in fields and k not in names and k not in ("index", "seed"):
                fields.append(k)
    cols = ["index", "seed"] + names + fields
    rows = []
    for m in members:
        if m.index not in done:
            continue
        r = {"index": m.index, "seed": -1 if m.seed is None else m.seed}
        r.update(m.params)
        r.update({k: v for k, v in done[m.index].items() if k in fields})
        rows.append(r)
    return cols, names, rows


def _fmt_csv(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(_jsonable(v))
    return v


# ---------------------------------------------------------------------------------- the sweep


class Sweep:
    """Runs the members of a sweep and keeps its folder (see the module docstring).

    Args:
        case: a case name, a scene file (.py) or a :class:`warpmps.Scene` (for Dask, a name or a
            file; a Scene object must pickle).
        members: from :func:`plan` (or hand-made :class:`Member` objects, validated here too).
        duration: model seconds each member runs.
        out_dir: the sweep's folder.
        device: 'cpu', 'cuda', 'cuda:N' or None (CUDA when present), for every member.
        scheduler: None (serial, here), "local" (a Dask LocalCluster), "auto" (a LocalCluster when
            Dask is installed and it would have 2 or more workers, else serial: ``engine`` says
            which and why; the command line's default) or a Dask scheduler address.
        workers: worker processes of the local cluster (default: one per GPU on a CUDA sweep, else the CPU cores).
        progress: a tqdm line of members done.
        hold_time: seconds a log must be held at the deck to count as blocked (bridge cases).
        batch: members of one parameter point advanced together in one batch (:class:`warpmps.batch.Batch`):
            an integer in [1, 4096], or "auto" (as many as the GPU's memory holds, at most 64; 1 on the
            CPU, where a batch shares no work); default 1 (the command line's default is "auto").

    ``run()`` runs the unfinished members and returns the :func:`table`. ``ran`` lists the
    members it ran this time, ``summaries`` every finished member's summary by index.
    """

    def __init__(self, case, members, duration, out_dir, device=None, scheduler=None, workers=None, progress=True, hold_time=1.0, batch=1):
        self.case = case
        self.case_label = _case_label(case)
        self.scene = _scene(case)
        members = list(members)
        if not members:
            raise ConfigError("members: the sweep has no member (plan(case, seeds, grid) gives them)")
        for m in members:
            if not isinstance(m, Member):
                raise ConfigError(f"members: {m!r} is not a Member (plan(case, seeds, grid) gives them)")
        idx = [m.index for m in members]
        if len(set(idx)) != len(idx) or any(not _is_int(i) or i < 0 for i in idx):
            raise ConfigError("members: the indexes must be distinct integers >= 0")
        seen = {}
        for m in members:
            key = (m.seed, json.dumps(_jsonable(m.params), sort_keys=True))
            if key in seen:
                raise ConfigError(f"members: {m.label()} repeats {seen[key].label()} (the same seed and parameters give the same run, "
                                  "which would count twice): give each (seed, parameters) once")
            seen[key] = m
        for m in members:
            _validated_case(self.scene, m)
        self.members = members
        if not (isinstance(duration, numbers.Real) and not isinstance(duration, (bool, np.bool_)) and math.isfinite(duration) and duration >= 1e-9):
            raise ConfigError(f"duration = {duration!r} must be a number of model seconds: allowed [1e-09, inf) s (what a run accepts)")
        self.duration = float(duration)
        if not (isinstance(hold_time, numbers.Real) and not isinstance(hold_time, (bool, np.bool_)) and math.isfinite(hold_time)
                and hold_time >= 0):
            raise ConfigError(f"hold_time = {hold_time!r} must be a number of model seconds >= 0")
        if hold_time > duration:  # a short trial sweep may mean it; a study may not
            warnings.warn(f"hold_time = {hold_time!r} s is longer than duration = {duration!r} s: no member can meet the blocking rule, "
                          "so every P(blocked) of this sweep is 0 by construction (give hold_time <= duration)", stacklevel=2)
        self.hold_time = float(hold_time)
        if not isinstance(out_dir, (str, os.PathLike)) or not os.fspath(out_dir):
            raise ConfigError(f"out_dir = {out_dir!r} must be a folder")
        self.out_dir = os.fspath(out_dir)
        if device is not None and not (isinstance(device, str) and (device in ("cpu", "cuda") or device.startswith("cuda:"))):
            raise ConfigError(f"device = {device!r}: allowed 'cpu', 'cuda', 'cuda:N' or None")
        self.device = device
        if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
            raise ConfigError(f"scheduler = {scheduler!r}: allowed None (serial), 'local', 'auto' or a Dask scheduler address")
        if workers is not None:
            if not _is_int(workers) or workers < 1:
                raise ConfigError(f"workers = {workers!r} must be an integer >= 1")
            if scheduler not in ("local", "auto"):
                raise ConfigError(f"workers = {workers}: the number of workers is for scheduler = 'local' (a cluster at an address has its own)")
        self.workers = workers
        if not (batch == "auto" or (_is_int(batch) and 1 <= batch <= 4096)):
            raise ConfigError(f"batch = {batch!r}: allowed an integer in [1, 4096] (members of one parameter point run together on one "
                              "device, warpmps.batch) or 'auto' (from the device memory; 1 on the CPU)")
        remote = scheduler not in (None, "local", "auto")
        if batch == "auto" and not remote and (device == "cpu" or (device is None and _gpu_count() == 0)):
            batch = 1  # on the CPU a batch shares no work (warpmps.batch.auto_batch_size)
        self.batch = batch
        self.requested_scheduler = scheduler
        self.scheduler, self.engine = self._resolve_scheduler(scheduler)
        self.progress = bool(progress)
        self.summaries = {}
        self.ran = []
        self.failed = {}

    def _local_workers(self):
        """The worker count of a local cluster: ``workers``, else one per GPU on a CUDA sweep, else the CPU cores."""
        gpus = _gpu_count() if self.device in (None, "cuda") else 0
        return self.workers or (gpus if gpus > 1 else None) or (1 if gpus == 1 else None) or os.cpu_count() or 1

    def _resolve_scheduler(self, scheduler):
        """(scheduler, engine): "auto" becomes "local" when Dask is installed and the local cluster
        would have 2 or more workers, else None (serial); engine says which, and why."""
        if scheduler is None:
            return None, "serial (in this process)"
        if scheduler != "auto":
            return scheduler, ("a Dask LocalCluster" if scheduler == "local" else f"the Dask scheduler at {scheduler}")
        try:
            _import_dask()
        except ImportError:
            return None, "serial (in this process: Dask is not installed; pip install 'warpmps[ensemble]' for a local cluster)"
        n = self._local_workers()
        if n < 2:
            what = "one GPU" if self.device != "cpu" and _gpu_count() == 1 else "one CPU core"
            return None, f"serial (in this process: {what}, a local cluster would have one worker)"
        return "local", f"a Dask LocalCluster of {n} worker processes"

    # ------------------------------------------------------------------ arguments and resume
    def arguments(self) -> dict:
        """What sweep.json holds: the arguments that fix the members' results."""
        return {"format": FORMAT, "case": self.case_label, "duration": self.duration, "hold_time": self.hold_time,
                "grid": self.grid(), "seeds": self.seeds(), "members": [m.to_dict() for m in self.members]}

    def grid(self) -> dict:
        """Parameter name -> its values, in the members' order of first appearance."""
        out = {}
        for m in self.members:
            for k, v in m.params.items():
                vals = out.setdefault(k, [])
                if v not in vals:
                    vals.append(v)
        return _jsonable(out)

    def seeds(self) -> list:
        out = []
        for m in self.members:
            if m.seed not in out:
                out.append(m.seed)
        return out

    @property
    def json_path(self):
        return os.path.join(self.out_dir, "sweep.json")

    def _check_arguments(self):
        mine = json.loads(json.dumps(self.arguments()))
        if not os.path.exists(self.json_path):
            return False
        try:
            with open(self.json_path) as f:
                stored = json.load(f)
        except (OSError, ValueError) as e:
            raise ConfigError(f"out_dir = {self.out_dir!r}: {self.json_path} cannot be read ({e}): give another out_dir, or remove it") from None
        diff = [k for k in ("format", "case", "duration", "hold_time", "members") if stored.get(k) != mine.get(k)]
        if diff:
            what = []
            for k in diff:
                if k == "members":
                    what.append(f"members ({len(stored.get('members') or [])} there, grid {stored.get('grid')}, seeds {stored.get('seeds')}; "
                                f"{len(mine['members'])} now, grid {mine['grid']}, seeds {mine['seeds']})")
                else:
                    what.append(f"{k} ({stored.get(k)!r} there, {mine.get(k)!r} now)")
            raise ConfigError(f"out_dir = {self.out_dir!r} holds a sweep with other arguments: {'; '.join(what)}. Give another folder, or "
                              "start it again with the same arguments to continue it")
        return True

    def _load_done(self):
        done = {}
        for m in self.members:
            path = os.path.join(member_dir(self.out_dir, m.index), "summary.json")
            try:
                with open(path) as f:
                    d = json.load(f)
            except (OSError, ValueError):
                continue
            if not isinstance(d, dict) or d.get("member") != json.loads(json.dumps(m.to_dict())) or not isinstance(d.get("summary"), dict):
                continue
            # run as long and judged by the same rule (a summary of another duration, left behind
            # when sweep.json was removed, is run again)
            if d.get("duration") != self.duration or d.get("hold_time") != self.hold_time:
                continue
            done[m.index] = d["summary"]
        return done

    # ------------------------------------------------------------------ outputs
    def _finish(self, member, summary):
        self.summaries[member.index] = write_summary(self.out_dir, member, summary, self.duration, self.hold_time)
        self.write_table()

    def write_table(self):
        """Rebuild ``sweep.h5`` and ``sweep.csv`` from the finished members' summaries."""
        import h5py

        cols, names, rows = _rows(self.members, self.summaries)
        h5 = os.path.join(self.out_dir, "sweep.h5")
        from ..io import replaced_atomically

        with replaced_atomically(h5) as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = FORMAT
                f.attrs["case"] = self.case_label
                f.attrs["duration"] = self.duration
                f.attrs["hold_time"] = self.hold_time
                f.attrs["grid"] = json.dumps(self.grid())
                f.attrs["seeds"] = json.dumps(self.seeds())
                f.attrs["parameters"] = json.dumps(names)
                f.attrs["columns"] = json.dumps(cols)
                f.attrs["units"] = json.dumps({k: UNITS[k] for k in cols if k in UNITS})
                f.attrs["members_total"] = len(self.members)
                f.attrs["members_done"] = len(rows)
                f.attrs["blocking_rule"] = (f"a log 'held at the bridge' at consecutive output times spanning >= hold_time = {self.hold_time:g} s "
                                            "(model time)")
                g = f.create_group("columns")
                for c in cols:
                    col = _column([r.get(c) for r in rows])
                    if col.dtype.kind == "U":
                        g.create_dataset(c, data=np.array(col.tolist(), dtype=h5py.string_dtype()))
                    else:
                        g.create_dataset(c, data=col)
                    if c in UNITS:
                        g[c].attrs["units"] = UNITS[c]
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(cols)
        for r in rows:
            w.writerow([_fmt_csv(r.get(c)) for c in cols])
        _write_text_atomic(os.path.join(self.out_dir, "sweep.csv"), buf.getvalue())
        return h5

    # ------------------------------------------------------------------ running
    def run(self):
        """Run the members without a summary (serially or on Dask), writing each one's summary
        and the table as it finishes. Returns the :func:`table`. Raises :class:`SweepError`
        after the others finished when some members failed (a guard trip is not a failure)."""
        from ..recorder import FolderBusy, OutputLock, check_out_dir

        if self.scheduler is not None:
            _import_dask()  # before any work: a clear error when Dask is missing
        if self.device is not None and self.scheduler in (None, "local"):
            from ..simulation import resolve_device

            resolve_device(self.device)  # a device that is not here is refused before any member runs (ConfigError)
        check_out_dir(self.out_dir, "out_dir")
        lock = OutputLock(self.out_dir, f"sweep {self.case_label}")
        try:
            lock.acquire()
        except FolderBusy as e:
            raise FolderBusy(str(e).replace("--out = ", "out_dir = ", 1)) from None
        try:
            known = self._check_arguments()
            self.summaries = self._load_done()
            self.ran, self.failed = [], {}
            todo = [m for m in self.members if m.index not in self.summaries]
            client, cluster = self._connect() if self.scheduler is not None and todo else (None, None)
            try:
                if not known:
                    _write_text_atomic(self.json_path, json.dumps(self.arguments(), indent=1) + "\n")
                self.write_table()
                bar = _bar(len(self.members), len(self.summaries), self.case_label, self.progress)
                try:
                    if client is None:
                        self._run_serial(todo, bar)
                    else:
                        self._run_dask(client, todo, bar)
                finally:
                    if bar is not None:
                        bar.close()
            finally:
                if client is not None:
                    client.close()
                if cluster is not None:
                    cluster.close()
        finally:
            lock.release()
        if self.failed:
            lines = "; ".join(f"{self._member(i).label()}: {msg}" for i, msg in sorted(self.failed.items()))
            raise SweepError(f"{len(self.failed)} of {len(self.members)} members failed ({lines}); the others are in "
                             f"{os.path.join(self.out_dir, 'sweep.h5')}. Run the sweep again to retry the failed ones", dict(self.failed))
        return table(self.out_dir)

    def _member(self, index):
        return next(m for m in self.members if m.index == index)

    def _done_one(self, member, summary, bar):
        self._finish(member, summary)
        self.ran.append(member.index)
        if bar is not None:
            tripped = sum(1 for s in self.summaries.values() if s.get("status") != "ok")
            bar.set_postfix_str(f"last {member.name}" + (f", {tripped} tripped" if tripped else ""), refresh=False)
            bar.update(1)

    def _failed_one(self, member, exc, bar):
        self.failed[member.index] = f"{type(exc).__name__}: {exc}"
        if bar is not None:
            bar.set_postfix_str(f"{member.name} failed", refresh=True)

    def groups(self, todo):
        """The tasks of a run: single members (batch = 1), or the members of one parameter point
        (same params, other seeds) in chunks of ``batch`` (all of them for "auto": the task
        chunks them by the device memory)."""
        if self.batch == 1:
            return [[m] for m in todo]
        by_point = {}
        for m in todo:
            by_point.setdefault(json.dumps(_jsonable(m.params), sort_keys=True), []).append(m)
        size = None if self.batch == "auto" else int(self.batch)
        workers = self._local_workers() if self.scheduler == "local" else 1
        out = []
        for ms in by_point.values():
            n = size or -(-len(ms) // workers)  # auto on a local cluster: a point spread over its workers (GPUs)
            out += [ms[i:i + n] for i in range(0, len(ms), n)]
        return out

    def _run_serial(self, todo, bar):
        from ..simulation import Interrupted

        for group in self.groups(todo):
            try:
                if len(group) == 1 and self.batch == 1:
                    done = [(group[0], run_member(self.case, group[0], self.duration, self.out_dir, device=self.device, hold_time=self.hold_time))]
                    self._record(done, bar)
                else:  # each batch recorded as soon as it ends
                    run_batch(self.case, group, self.duration, self.out_dir, device=self.device, hold_time=self.hold_time,
                              batch=self.batch, on_done=lambda done: self._record(done, bar))
            except (Interrupted, KeyboardInterrupt):
                raise
            except Exception as e:  # noqa: BLE001  (a failed member or batch; the others go on)
                for m in group:
                    if m.index not in self.summaries and m.index not in self.failed:
                        self._failed_one(m, e, bar)
                continue

    def _record(self, done, bar):
        """[(member, summary or _Failure)] of a task: each finished member's summary, each failure."""
        for m, summary in done:
            if isinstance(summary, _Failure):
                self.failed[m.index] = str(summary)
                if bar is not None:
                    bar.set_postfix_str(f"{m.name} failed", refresh=True)
            else:
                self._done_one(m, summary, bar)

    def _connect(self):
        """(client, cluster): a new LocalCluster and its client, or a client of the scheduler at
        the address (cluster None)."""
        import logging

        Client, LocalCluster, _ = _import_dask()
        if self.scheduler != "local":
            try:
                return Client(self.scheduler, timeout="10s"), None
            except (OSError, TimeoutError, ValueError) as e:
                raise ConfigError(f"scheduler = {self.scheduler!r}: cannot reach a Dask scheduler there ({e})") from None
            except Exception as e:  # something else answered: Dask's handshake reads its reply as a message header
                # (an HTTP server's bytes became a 3 EiB allocation: MemoryError), or fails another way
                raise ConfigError(f"scheduler = {self.scheduler!r}: the service at that address did not complete Dask's handshake "
                                  f"(not a Dask scheduler, or one of another Dask version or security setting; "
                                  f"{type(e).__name__}: {str(e)[:200]})") from None
        n = self._local_workers()
        try:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR)
        except RuntimeError as e:  # a worker process failed to start
            raise ClusterError(f"the local Dask cluster did not start ({e}). A Python script that runs a sweep with scheduler='local' "
                               "must do so under `if __name__ == \"__main__\":`, because each worker process imports the script") from e
        try:
            return Client(cluster), cluster
        except BaseException:
            cluster.close()
            raise

    def _run_dask(self, client, todo, bar):
        _, _, as_completed = _import_dask()
        case = _task_case(self.case)
        token = f"{os.getpid()}-{time.time_ns()}"
        groups = self.groups(todo)
        futures = [client.submit(_member_task, case, g, self.duration, os.path.abspath(self.out_dir), self.device, self.hold_time,
                                 self.batch, key=f"warpmps-{g[0].name}-{token}", pure=False) for g in groups]
        by_key = {f.key: g for f, g in zip(futures, groups)}
        try:
            for fut in as_completed(futures):
                group = by_key[fut.key]
                try:
                    done = fut.result()
                except Exception as e:  # noqa: BLE001  (a failed member or batch; the others go on)
                    for m in group:
                        self._failed_one(m, e, bar)
                    continue
                self._record(done, bar)
        except BaseException:
            client.cancel(futures)
            raise


def _import_dask():
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ImportError(DASK_MISSING) from None
    return Client, LocalCluster, as_completed


def _bar(total, initial, label, enabled):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    try:
        return tqdm(total=total, initial=initial, desc=f"sweep {os.path.basename(label)}", unit="member", file=sys.stderr,
                    bar_format="{desc}: {n_fmt}/{total_fmt} members |{bar}| {elapsed}<{remaining} {postfix}", leave=True)
    except ImportError:  # tqdm.notebook without ipywidgets
        return None


# ---------------------------------------------------------------------------------- reading


class SweepTable(dict):
    """Column name -> numpy array, one row per finished member; ``attrs`` holds the sweep's
    attributes (case, duration, hold_time, grid, seeds, parameters, columns, units, ...)."""

    attrs: dict

    @property
    def parameters(self) -> list:
        return list(self.attrs.get("parameters", []))

    def rows(self) -> list:
        """The table as one dict per member."""
        n = len(next(iter(self.values()))) if self else 0
        return [{k: v[i].item() if hasattr(v[i], "item") else v[i] for k, v in self.items()} for i in range(n)]


def table(out_dir) -> SweepTable:
    """``out_dir/sweep.h5`` (or that file's path) as a :class:`SweepTable` of numpy columns."""
    import h5py

    path = os.fspath(out_dir)
    if os.path.isdir(path):
        path = os.path.join(path, "sweep.h5")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path} does not exist: no sweep has written its table there")
    out = SweepTable()
    with h5py.File(path, "r") as f:
        attrs = {}
        for k, v in f.attrs.items():
            v = v.decode() if isinstance(v, bytes) else v
            if k in ("grid", "seeds", "columns", "units", "parameters"):
                v = json.loads(v)
            elif isinstance(v, np.generic):
                v = v.item()
            attrs[k] = v
        for c in attrs.get("columns", list(f["columns"])):
            ds = f["columns"][c]
            if h5py.check_string_dtype(ds.dtype) is not None:
                out[c] = np.array([s.decode() if isinstance(s, bytes) else s for s in ds[...]], dtype=str)
            else:
                out[c] = ds[...]
    out.attrs = attrs
    return out


def _key(v):
    if isinstance(v, float) and math.isnan(v):
        return None
    return v.item() if hasattr(v, "item") else v


def probabilities(tab, by=None, confidence=0.95) -> list:
    """The blocking probability per parameter point, with its Wilson interval.

    Args:
        tab: a :func:`table` (or a dict of columns with ``blocked``, ``status`` and
            ``backwater_rise``), or a sweep folder.
        by: parameter names that define a point; None: the swept parameters (those with more than
            one value).
        confidence: of the Wilson interval.

    Returns:
        one dict per point (in the members' order): the ``by`` values, ``n`` (members whose
        outcome is known: those that ran to the end, status "ok", and those whose guard tripped
        after the blocking rule was met, which blocked), ``tripped`` (members whose guard tripped
        before any blocking: their outcome is unknown and they are left out of n; a warning says
        how many), ``blocked`` (count), ``probability`` (blocked / n; NaN for n = 0), ``lo``,
        ``hi`` (the Wilson interval), ``rise_mean``, ``rise_min``, ``rise_max`` (backwater rise
        over the members that ran to the end, m: a tripped member's rise stops at its trip).
    """
    from .stats import wilson_interval

    if isinstance(tab, (str, os.PathLike)):
        tab = table(tab)
    if "blocked" not in tab:
        raise ValueError("the table has no 'blocked' column: blocking probabilities are for bridge sweeps (a case with log fates)")
    if by is None:
        attrs = getattr(tab, "attrs", {}) or {}
        grid = attrs.get("grid") or {}
        by = [k for k, v in grid.items() if len(v) > 1]
    elif isinstance(by, str):
        by = [by]
    by = list(by)
    for b in by:
        if b not in tab:
            params = ", ".join(getattr(tab, "parameters", []) or []) or "none"
            raise ValueError(f"by: {b!r} is not a column of the table: the parameters are {params}")
    n_rows = len(tab["blocked"])
    status = tab["status"] if "status" in tab else np.array(["ok"] * n_rows)
    rise = tab["backwater_rise"] if "backwater_rise" in tab else np.full(n_rows, math.nan)
    points = {}
    for i in range(n_rows):
        key = tuple(_key(tab[b][i]) for b in by)
        points.setdefault(key, []).append(i)
    out = []
    censored = 0
    for key, rows in points.items():
        ok = [i for i in rows if str(status[i]) == "ok"]
        known = [i for i in rows if str(status[i]) == "ok" or bool(tab["blocked"][i])]  # blocked, then tripped: it blocked
        k = int(sum(bool(tab["blocked"][i]) for i in known))
        n = len(known)
        censored += len(rows) - n
        lo, hi = wilson_interval(k, n, confidence) if n else (math.nan, math.nan)
        r = np.array([rise[i] for i in ok], np.float64)
        r = r[np.isfinite(r)]
        row = dict(zip(by, key))
        row.update({"n": n, "tripped": len(rows) - n, "blocked": k, "probability": k / n if n else math.nan, "lo": lo, "hi": hi,
                    "rise_mean": float(r.mean()) if r.size else math.nan, "rise_min": float(r.min()) if r.size else math.nan,
                    "rise_max": float(r.max()) if r.size else math.nan})
        out.append(row)
    if censored:
        warnings.warn(f"{censored} member(s) tripped the guard before any blocking: their outcome is unknown and they are left out of n "
                      "(a probability over the others is biased if trips and jams go together)", stacklevel=2)
    return out


def format_probabilities(rows, confidence=0.95) -> str:
    """The rows of :func:`probabilities` as an aligned text table."""
    if not rows:
        return "(no finished member)\n"
    by = [k for k in rows[0] if k not in ("n", "tripped", "blocked", "probability", "lo", "hi", "rise_mean", "rise_min", "rise_max")]
    head = by + ["n", "tripped", "blocked", "P(blocked)", f"{100 * confidence:g}% interval", "rise mean", "rise min", "rise max (m)"]

    def num(v, fmt="{:.3f}"):
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)

    body = []
    for r in rows:
        body.append([str(r[b]) for b in by] + [str(r["n"]), str(r["tripped"]), str(r["blocked"]), num(r["probability"]),
                                              f"[{num(r['lo'])}, {num(r['hi'])}]" if r["n"] else "-", num(r["rise_mean"]),
                                              num(r["rise_min"]), num(r["rise_max"])])
    width = [max(len(h), *(len(b[j]) for b in body)) for j, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, width))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(b, width)) for b in body]
    return "\n".join(lines) + "\n"

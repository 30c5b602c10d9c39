"""Stiff and extreme cases (GitHub issue 7, part 2): each must end stable, stopped by the guard with
a clear reason, or rejected as bad input before any work, and never write a non-finite value.

    import warpmps.stability
    rows = warpmps.stability.run_all(device="cpu", out="out/study", quick=True)
    # -> out/study/stability.csv and out/study/stability.md

    warpmps study stability --device cpu --out out/study [--quick]

Every case is tiny (a few hundred to a few thousand particles). A row holds:

- ``name``, ``outcome``: ``stable`` (ran to its end), ``stopped: <cause> (step, t)`` (a
  :class:`warpmps.solver.GuardTrip`: non-finite value, particle left the domain, speed above the
  limit) or ``rejected: <exception>: <message>`` (bad input refused before a model was built).
- ``expected`` and ``as_expected``: what the case must give (``stable or stopped``, a given guard
  cause, or a rejection) and whether it did.
- ``max_speed`` (m/s): the largest speed of a moving particle (water and bodies) over the samples.
- ``mass_drift``: relative change of the total mass of the moving particles, first to last sample
  (for a stopped run the last sample is the last good state, which the solver keeps).
- ``energy_drift``: relative change of kinetic + potential energy of the moving particles,
  E = sum m (|u|^2 / 2 - g . (x - x_ref)), x_ref the lowest initial particle of the scene, walls
  included (so E > 0 at the start); ``n/a`` where nothing ran or E = 0 at the start. It is a dissipation measure: viscosity, the artificial
  viscous pressure, the collision model and contact damping all take energy out (E falls); a rise
  would mean the method pumps energy in. The EOS's elastic energy is not counted.
- ``nonfinite``: the number of non-finite values over every output array: particle positions,
  velocities, pressures and number densities at the end, every series sample (the case's
  diagnostics and this study's), and the bodies' poses and velocities at every sample.
- ``particles``, ``steps``, ``sim_time`` (s), ``wall_s`` (s), ``note`` (case-specific figures, e.g.
  the closest approach of two solids in units of d0).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass

import numpy as np

from .config import SOUND_COURANT_BOUND, ConfigError, SolverConfig

_MOVING = (0, 3, 4)  # fluid, rigid, small_rigid (warpmps.model.KIND_NAMES)
_SOLID_FIXED = (1, 2, 5)  # wall, dummy, small_wall

COLUMNS = ["name", "outcome", "expected", "as_expected", "max_speed", "mass_drift", "energy_drift", "nonfinite", "particles",
           "steps", "sim_time", "wall_s", "note"]


@dataclass
class Result:
    name: str
    description: str
    expected: str
    outcome: str = ""
    max_speed: float = float("nan")
    mass_drift: float = float("nan")
    energy_drift: float = float("nan")
    nonfinite: int = 0
    particles: int = 0
    steps: int = 0
    sim_time: float = 0.0
    wall_s: float = 0.0
    note: str = ""

    @property
    def as_expected(self) -> bool:
        return _matches(self.outcome, self.expected) and self.nonfinite == 0

    def row(self):
        d = {k: getattr(self, k) for k in COLUMNS if k != "as_expected"}
        d["as_expected"] = self.as_expected
        d["description"] = self.description
        return d


def _matches(outcome, expected):
    """expected: 'stable or stopped', 'stopped: <cause>' or 'rejected: <ExceptionName>'."""
    if expected == "stable or stopped":
        return outcome == "stable" or outcome.startswith("stopped: ")
    return outcome.startswith(expected)


# ---------------------------------------------------------------------------------- measuring


class _Recorder:
    """Samples the moving particles' largest speed, mass and energy (and the bodies) at output times."""

    def __init__(self, model, gravity):
        self.model = model
        self.g = np.asarray(gravity, np.float64)
        self.series = {"time": [], "max_speed": [], "mass": [], "energy": []}
        self.bodies = []
        self.z_ref = None

    def sample(self, state, t):
        m = self.model
        n = int(state.particle_count.numpy()[0])
        kind = m.particle_kind.numpy()[:n]
        mov = np.isin(kind, _MOVING)
        x = state.particle_x.numpy()[:n][mov].astype(np.float64)
        v = state.particle_v.numpy()[:n][mov].astype(np.float64)
        mass = (m.particle_density.numpy()[:n] * m.particle_volume.numpy()[:n])[mov].astype(np.float64)
        up = -self.g / np.linalg.norm(self.g) if np.linalg.norm(self.g) > 0 else np.array([0.0, 0.0, 1.0])
        h = x @ up
        if self.z_ref is None:
            self.z_ref = float((state.particle_x.numpy()[:n].astype(np.float64) @ up).min())
        gmag = float(np.linalg.norm(self.g))
        e = float(np.sum(mass * (0.5 * np.einsum("ij,ij->i", v, v) + gmag * (h - self.z_ref)))) if len(mass) else 0.0
        self.series["time"].append(float(t))
        self.series["max_speed"].append(float(np.linalg.norm(v, axis=1).max()) if len(v) else 0.0)
        self.series["mass"].append(float(mass.sum()))
        self.series["energy"].append(e)
        if m.body_count:
            k = m.body_count
            self.bodies.append(np.concatenate([state.body_q.numpy()[:k], state.body_v.numpy()[:k], state.body_w.numpy()[:k]], axis=1))

    def fill(self, res: Result, state, extra_arrays=()):
        s = {k: np.asarray(v, np.float64) for k, v in self.series.items()}
        n = int(state.particle_count.numpy()[0])
        arrays = [state.particle_x.numpy()[:n], state.particle_v.numpy()[:n], state.particle_p.numpy()[:n],
                  state.particle_n.numpy()[:n], *s.values(), *[np.asarray(b) for b in self.bodies], *extra_arrays]
        res.nonfinite = int(sum(np.size(a) - np.count_nonzero(np.isfinite(np.asarray(a, np.float64))) for a in arrays))
        finite = np.isfinite(s["max_speed"])
        res.max_speed = float(s["max_speed"][finite].max()) if np.any(finite) else float("nan")
        if len(s["mass"]) >= 2 and s["mass"][0] > 0:
            res.mass_drift = float((s["mass"][-1] - s["mass"][0]) / s["mass"][0])
        if len(s["energy"]) >= 2 and s["energy"][0] > 1e-12:
            res.energy_drift = float((s["energy"][-1] - s["energy"][0]) / s["energy"][0])
        res.particles = n
        res.steps = int(state.step.numpy()[0])
        res.sim_time = float(state.time.numpy()[0])


def _stopped(trip):
    return f"stopped: {trip.cause} (step {trip.step}, t = {trip.time:.4g} s, particle {trip.particle})"


def _rejected(err):
    return f"rejected: {type(err).__name__}: {err}"


def _run_sampled(res, sim, gravity, during=None):
    """Run ``sim`` to its end or a guard trip, sampled (:class:`_Recorder`) at the start, at every
    output and, after a trip, at the last good state; ``during(sim)`` after each sample but that
    last. Sets ``res.outcome`` and ``res.wall_s``; returns the recorder, for its ``fill``."""
    rec = _Recorder(sim.model, gravity)

    def on_output(s):
        rec.sample(s.state, s.time)
        if during is not None:
            during(s)

    on_output(sim)
    trip = sim.run(raise_on_trip=False, on_output=on_output)
    if trip is not None:
        rec.sample(sim.state, sim.time)  # the last good state
    res.outcome = _stopped(trip) if trip is not None else "stable"
    res.wall_s = sim.wall_time
    return rec


def _run_case(res, case_name, device, duration, interval, **overrides):
    """A built-in case through the Simulation API, sampled every ``interval`` (s)."""
    from . import scenes
    from .simulation import Simulation

    try:
        case = scenes.make_case(case_name, dict(overrides, duration=duration, output_interval=interval))
    except ConfigError as e:
        res.outcome = _rejected(e)
        return None
    sim = Simulation(case, device=device)
    rec = _run_sampled(res, sim, case.solver.gravity)
    extra = [np.asarray(v, np.float64) for v in sim.series.values()]
    extra += [np.asarray(v, np.float64) for v in sim.bodies.values() if len(v)]
    rec.fill(res, sim.state, extra)
    return sim


def _run_scene(res, name, d0, fill, cfg, device, duration, interval, during=None, domain_margin=None):
    """A scene that no built-in case covers, written on the public Scene API and run by
    Simulation: ``fill(builder)`` adds its particles and bodies; the solver settings are ``cfg``.
    Samples every ``interval`` (s) to ``duration`` (s); ``during(sim)`` after each sample."""
    import dataclasses

    from .scene import Scene
    from .simulation import Simulation

    spacing = d0

    @dataclasses.dataclass(frozen=True)
    class Params:
        d0: float = spacing

    class Fixture(Scene):
        description = "a stability-study scene"
        solver_defaults = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
        run_defaults = {"duration": duration, "output_interval": interval}

        def build(self, b, p, solver):
            fill(b)
            b.domain_margin = domain_margin

    Fixture.name, Fixture.Params = name, Params
    sim = Simulation(Fixture(), device=device)
    _run_sampled(res, sim, cfg.gravity, during).fill(res, sim.state)
    return sim


def _closest(model, state, sel_a, sel_b):
    """Smallest distance (m) between particles selected by sel_a(kind, body) and sel_b(kind, body)."""
    n = int(state.particle_count.numpy()[0])
    x = state.particle_x.numpy()[:n].astype(np.float64)
    kind = model.particle_kind.numpy()[:n]
    body = model.particle_body.numpy()[:n]
    a, b = sel_a(kind, body), sel_b(kind, body)
    if not np.any(a) or not np.any(b):
        return float("inf")
    xa, xb = x[a], x[b]
    best = np.inf
    for i in range(0, len(xa), 256):
        r = np.linalg.norm(xa[i:i + 256, None, :] - xb[None, :, :], axis=-1)
        best = min(best, float(r.min()))
    return best


# ---------------------------------------------------------------------------------- the cases

_D0_DAM = 0.025  # dam_break at a/d0 = 4 (2,192 particles)


def _dam_break_c(factor):
    def run(res, device, quick):
        from . import scenes

        c0 = scenes.make_case("dam_break", {"d0": _D0_DAM}).solver.sound_speed
        # dt = 0.2 d0 / c adapts: 10x c is 10x the steps; the run is sized to 3,000 steps (quick: 800)
        steps = 800 if quick else 3000
        duration = steps * 0.2 * _D0_DAM / (factor * c0)
        sim = _run_case(res, "dam_break", device, duration, duration / 10, d0=_D0_DAM, sound_speed=factor * c0)
        if sim is not None:
            res.note = f"c = {factor * c0:.4g} m/s, dt = {sim.dt:.3g} s"
    return run


def _fixed_dt(multiple):
    def run(res, device, quick):
        from . import scenes

        c0 = scenes.make_case("dam_break", {"d0": _D0_DAM}).solver.sound_speed
        bound = SOUND_COURANT_BOUND * _D0_DAM / c0
        duration = 0.1 if quick else 0.24
        sim = _run_case(res, "dam_break", device, duration, 0.01, d0=_D0_DAM, dt_mode="fixed", dt=multiple * bound)
        res.note = f"dt = {multiple:g} x {SOUND_COURANT_BOUND:g} d0 / c = {multiple * bound:.4g} s"
        if sim is None:
            res.note += "; refused by make_case, no model built"
    return run


_LOG = dict(d0=0.1, trunk_length=0.6, trunk_diameter=0.2, root_length=0.0, margin=0.2, side_margin=0.2, depth=0.4)


def _floating(sg):
    def run(res, device, quick):
        duration = 0.8 if quick else 2.0
        sim = _run_case(res, "floating_log", device, duration, 0.02, specific_gravity=sg, damping_time=0.2, **_LOG)
        if sim is not None:
            f = sim.series_array("submerged_fraction")
            z = sim.bodies_array("position")[:, 0, 2]
            res.note = f"submerged fraction {f[0]:.2f} -> {f[-1]:.2f}, centre z {z[0]:.3f} -> {z[-1]:.3f} m"
    return run


def _log_hits_slab(res, device, quick):
    """A log (0.6 m trunk, 0.3 m of roots) at 10 m/s, roots first, into a slab of wall particles."""
    from .bodies import LogParams, log_shape

    d = 0.1
    shape = log_shape(LogParams(d0=d, trunk_length=0.6, root_length=0.3))
    tip = shape.points[:, 0].max()

    def fill(b):
        b.add_body(shape, (-tip - 0.2, 0.0, 0.0), velocity=(10.0, 0.0, 0.0), name="log")
        # the deck: a box of wall particles 0.3 m thick, 1.2 m across, 0.6 m high, face at x = 0
        b.add_particles(b.lattice((0.0, -0.6, -0.3), (0.3, 0.6, 0.3)), "wall")

    cfg = SolverConfig(nu=0.0, sound_speed=100.0, reorder_interval=0)  # c = 10 x the impact speed
    worst = [np.inf]
    log_ = lambda k, bd: bd == 0  # noqa: E731
    wall = lambda k, bd: np.isin(k, _SOLID_FIXED)  # noqa: E731

    def during(r):
        worst[0] = min(worst[0], _closest(r.model, r.state, log_, wall))

    sim = _run_scene(res, "log_hits_slab", d, fill, cfg, device, 0.06 if quick else 0.15, 0.005, during, domain_margin=2.0)
    v = sim.state.body_v.numpy()[0]
    res.note = f"closest log-slab pair {worst[0] / d:.2f} d0; log velocity after {res.sim_time:.3g} s: ({v[0]:.2f}, {v[1]:.2f}, {v[2]:.2f}) m/s"


def _head_on(res, device, quick):
    """Two logs root first into each other at 5 m/s each (10 m/s closing), no gravity."""
    from .bodies import LogParams, log_shape, quat_from_axis_angle

    d = 0.1
    shape = log_shape(LogParams(d0=d))
    tip = shape.points[:, 0].max()

    def fill(b):
        b.add_body(shape, (-tip - 0.15, 0.0, 0.0), velocity=(5.0, 0.0, 0.0), name="log_0")
        b.add_body(shape, (tip + 0.15, 0.05, 0.02), quat_from_axis_angle((0, 0, 1), math.pi), velocity=(-5.0, 0.0, 0.0), name="log_1")

    cfg = SolverConfig(gravity=(0.0, 0.0, 0.0), nu=0.0, sound_speed=100.0, reorder_interval=0)
    worst = [np.inf]
    a = lambda k, bd: bd == 0  # noqa: E731
    c = lambda k, bd: bd == 1  # noqa: E731

    def during(r):
        worst[0] = min(worst[0], _closest(r.model, r.state, a, c))

    sim = _run_scene(res, "head_on_logs", d, fill, cfg, device, 0.06 if quick else 0.15, 0.005, during, domain_margin=5.0)
    v = sim.state.body_v.numpy()[:2, 0]
    res.note = f"closest pair of different logs {worst[0] / d:.2f} d0; x velocities after: {v[0]:.2f}, {v[1]:.2f} m/s"


def _splash(res, device, quick):
    """Six isolated water particles and one two-particle droplet thrown about in an open tank."""
    d = 0.05
    rng = np.random.default_rng(7)
    x = np.column_stack([rng.uniform(0.1, 0.4, 6), rng.uniform(0.1, 0.4, 6), rng.uniform(0.1, 0.25, 6)])
    x = 0.5 * d + np.round((x - 0.5 * d) / d) * d  # on the lattice, so no pair is closer than d
    x = np.unique(x, axis=0)
    v = rng.normal(0.0, 1.5, (len(x), 3))

    def fill(b):
        b.add_tank((0, 0, 0), (0.5, 0.5, 0.3))
        b.add_particles(x, "fluid", velocity=v)
        b.add_particles([[0.275, 0.275, 0.275], [0.325, 0.275, 0.275]], "fluid", velocity=(0.0, 0.0, -2.0))

    cfg = SolverConfig(sound_speed=30.0)
    sim = _run_scene(res, "splash_particles", d, fill, cfg, device, 0.3 if quick else 0.6, 0.02)
    z = sim.positions("fluid")[:, 2]
    if len(z) == 0:  # every water particle escaped and was removed (on_escape = "remove")
        res.note = "no water particle left (all escaped and were removed)"
    else:
        res.note = f"{len(z)} water particles; lowest at z = {z.min():.3f} m (floor at 0)"


def _leaves_domain(res, device, quick):
    """A small block of water in a tank with one particle shot upward at 6 m/s out of the open top
    (on_escape = "stop": the guard stops the run)."""
    d = 0.05

    def fill(b):
        b.add_fluid_block((0, 0, 0), (0.2, 0.2, 0.1))
        b.add_tank((0, 0, 0), (0.2, 0.2, 0.2))
        b.add_particles([[0.125, 0.125, 0.225]], "fluid", velocity=(0.0, 0.0, 6.0))

    cfg = SolverConfig(sound_speed=30.0, on_escape="stop")  # with "remove" the particle is removed and the run goes on
    sim = _run_scene(res, "particle_leaves_domain", d, fill, cfg, device, 0.5, 0.02)
    res.note = f"domain ({', '.join(f'{v:.3g}' for v in sim.model.domain_lo)}) to ({', '.join(f'{v:.3g}' for v in sim.model.domain_hi)}) m"


def _collinear(res, device, quick):
    """A body of 5 collinear particles (singular inertia), spinning, dropped onto a wall floor."""
    from .bodies import line_shape, quat_from_axis_angle
    from .scenes._common import add_flat_wall

    d = 0.1

    def fill(b):
        xs = (np.arange(-6, 6) + 0.5) * d
        add_flat_wall(b, xs, xs, d)
        b.add_body(line_shape(5, d, 700.0), (0.0, 0.0, 0.5), quat_from_axis_angle((0, 1, 0), 0.3), angular_velocity=(4.0, 2.0, 1.0),
                   name="line")

    cfg = SolverConfig(nu=0.0, sound_speed=31.0, reorder_interval=0)
    sim = _run_scene(res, "collinear_body", d, fill, cfg, device, 0.5 if quick else 0.8, 0.01, domain_margin=1.0)
    q = sim.state.body_q.numpy()[0]
    res.note = f"centre z after {res.sim_time:.3g} s: {q[2]:.3f} m (0.05 m lying flat on the floor)"


def _overlap(res, device, quick):
    """Two water particles 0.1 d0 apart in a block: the scene's overlap check refuses it."""
    from .builder import SceneBuilder
    from .simulation import resolve_device

    d = 0.05
    b = SceneBuilder(d)
    b.add_fluid_block((0, 0, 0), (0.2, 0.2, 0.2))
    b.add_tank((0, 0, 0), (0.2, 0.2, 0.3))
    b.add_particles([[0.125 + 0.1 * d, 0.125, 0.125]], "fluid")
    cfg = SolverConfig(sound_speed=10.0)
    try:
        b.finalize(cfg, cfg.sound_speed, resolve_device(device))
    except ValueError as e:
        res.outcome = _rejected(e)
        res.note = "SceneBuilder.finalize (its overlap check), before a model is built"
        return
    res.outcome = "accepted (the overlap check did not refuse it)"


CASES = [
    ("sound_speed_10x", "dam break (a/d0 = 4) with 10x the case's sound speed; dt adapts (0.2 d0 / c)", "stable or stopped", _dam_break_c(10.0)),
    ("sound_speed_100x", "dam break (a/d0 = 4) with 100x the case's sound speed; dt adapts", "stable or stopped", _dam_break_c(100.0)),
    ("fixed_dt_at_bound", f"dam break (a/d0 = 4), dt_mode = fixed at the bound dt = {SOUND_COURANT_BOUND:g} d0 / c", "stable or stopped", _fixed_dt(1.0)),
    ("fixed_dt_beyond_bound", "dam break, dt_mode = fixed at 2x the bound: refused before work", "rejected: ConfigError", _fixed_dt(2.0)),
    ("log_sg_0.1", "floating_log (d0 = 0.1 m, 0.6 m trunk) with specific gravity 0.1, released 30 % under", "stable or stopped", _floating(0.1)),
    ("log_sg_1.5", "floating_log with specific gravity 1.5, released 30 % under: sinks", "stable or stopped", _floating(1.5)),
    ("log_hits_slab_10ms", "a log at 10 m/s, roots first, into a fixed slab of wall particles (bridge deck)", "stable or stopped", _log_hits_slab),
    ("head_on_logs", "two paper logs root first at 5 m/s each (10 m/s closing), no gravity", "stable or stopped", _head_on),
    ("splash_particles", "isolated water particles and a 2-particle droplet flying in air, landing on a floor", "stable or stopped", _splash),
    ("particle_leaves_domain", "one water particle shot out of an open tank at 6 m/s", "stopped: particle left the domain", _leaves_domain),
    ("collinear_body", "a spinning body of 5 collinear particles (singular inertia) dropped onto a floor", "stable or stopped", _collinear),
    ("overlapping_particles", "two water particles 0.1 d0 apart: bad input", "rejected: ValueError", _overlap),
]
"""(name, what it is, expected outcome, runner(result, device, quick))."""


def _check_run_args(device, quick):
    from .simulation import resolve_device

    if not isinstance(quick, bool):
        raise ConfigError(f"quick = {quick!r} must be True or False")
    resolve_device(device)  # ConfigError naming the devices there are


def run_case(name, device=None, quick=False):
    """Run one stability case by name; returns its :class:`Result`."""
    _check_run_args(device, quick)
    for nm, desc, expected, fn in CASES:
        if nm == name:
            res = Result(nm, desc, expected)
            fn(res, device, quick)
            return res
    raise ConfigError(f"stability case {name!r} is unknown: choose one of {', '.join(c[0] for c in CASES)}")


def run_all(device=None, out=None, quick=False, names=None):
    """Run every stability case (or those in ``names``); write ``out/stability.csv`` and
    ``out/stability.md`` when ``out`` is given. Returns one dict per case (see the module docstring)."""
    from . import runtime

    runtime.init()
    _check_run_args(device, quick)  # once, before any case: a case's runner would record the error as its outcome
    known = [c[0] for c in CASES]
    if names is not None:
        if isinstance(names, (str, bytes)) or not hasattr(names, "__iter__"):
            raise ConfigError(f"names = {names!r}: give a list of stability case names (None: all)")
        names = list(names)
        if not names:
            raise ConfigError("names = []: give at least one stability case, or None for all")
        for nm in names:
            if nm not in known:
                raise ConfigError(f"names: {nm!r} is not a stability case; allowed: {', '.join(known)}")
    rows = []
    for nm, _, _, _ in CASES:
        if names is not None and nm not in names:
            continue
        rows.append(run_case(nm, device=device, quick=quick).row())
    if out is not None:
        os.makedirs(out, exist_ok=True)
        write_csv(rows, os.path.join(out, "stability.csv"))
        with open(os.path.join(out, "stability.md"), "w") as f:
            f.write(markdown(rows, device=device, quick=quick))
    return rows


def _cell(v, digits=3):
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def write_csv(rows, path):
    from .io import ensure_parent

    with open(ensure_parent(path), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS + ["description"])
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r[k], 6) if isinstance(r[k], (float, bool)) else r[k] for k in COLUMNS + ["description"]})


def table(rows):
    """The markdown table of the rows."""
    cols = [c for c in COLUMNS]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r[c]).replace("|", "/") for c in cols) + " |")
    return "\n".join(lines)


def markdown(rows, device=None, quick=False):
    import warp as wp

    head = (f"# Stability study\n\nwarp-lang {wp.config.version}, device {device or 'default'}, "
            f"{'quick' if quick else 'full'} mode. Units: max_speed m/s, sim_time and wall_s s; drifts relative.\n\n")
    desc = "\n".join(f"- `{r['name']}`: {r['description']}" for r in rows)
    return head + table(rows) + "\n\n" + desc + "\n"

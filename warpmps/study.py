"""Error against the known answer versus wall time, one run per resolution (GitHub issue 7, part 1).

    import warpmps
    rows = warpmps.study.error_vs_runtime("dam_break", [0.025, 0.0125], device="cpu", out="out/study")
    # -> out/study/dam_break_error_vs_runtime.csv and .png (error vs wall time, log-log, labelled with d0)

    warpmps study error-vs-runtime dam_break --d0 0.025,0.0125 --device cpu --out out/study

Each row holds ``case``, ``d0`` (m), ``particles``, ``steps``, ``wall_s`` (the simulation's own wall
time, :attr:`Simulation.wall_time`: stepping and sampling, not building; Warp modules are loaded by
a short warm-up run first, so neither compilation nor module loading is counted), ``error`` (the
case's headline metric, see below), the case's detail columns and ``status`` (``ok``, or
``stopped: <cause>`` when the guard stopped the run; its errors are then empty).

The metrics (the same definitions as the tests):

- ``hydrostatic``: probe pressure against rho g h. Each probe's pressure is averaged over the
  samples after the case's ``settle_time`` (``warpmps.validation.hydrostatic_error``, as
  ``tests/test_physics.py::test_hydrostatic``); ``error`` is the mean over probes of
  |p - rho g h| / (rho g h); ``rel_error_<depth>m`` holds each probe's signed relative error.
- ``dam_break`` (and ``dam_break_3d``): the front Z = x/a against Martin & Moyce (1952) at their
  points in 0.8 <= T <= 3.3, T = t sqrt(2 g / a) (``warpmps.validation.dam_break_front_error``, as
  ``test_dam_break_front``); ``error`` is the RMS relative error, ``max_abs_rel_error`` the largest.
- ``floating_log``: the submerged fraction against the specific gravity (Archimedes), the fraction
  averaged over the last 0.5 s (or the last fifth of a shorter run) as ``test_archimedes``;
  ``error`` is |fraction - specific gravity| (absolute, as the test's bound of 0.05).
- ``friction_slide``: the box's acceleration along the slope, fitted (quadratic in t) to its
  centre's x(t) over t >= 0.2 s (``test_friction_sliding``), against g (sin a - mu cos a);
  ``error`` is |a - exact| / exact.
"""

from __future__ import annotations

import csv
import math
import os

import numpy as np

from . import scenes
from .config import ConfigError

# ---------------------------------------------------------------------------------- metrics


def _hydrostatic(sim):
    from .validation import hydrostatic_error

    t = sim.series_array("time")
    settle = float(sim.case.scene.settle_time)
    if t[-1] <= settle + 1e-12:
        raise ConfigError(f"hydrostatic: duration = {t[-1]:g} s must be longer than settle_time = {settle:g} s "
                          f"(the probes are averaged after it)")
    depths, p, exact, rel = hydrostatic_error(sim, (settle, t[-1]))
    row = {"error": float(np.mean(np.abs(rel)))}
    for h, r, pm in zip(depths, rel, p):
        row[f"rel_error_{h:g}m"] = float(r)
        row[f"p_{h:g}m_Pa"] = float(pm)
    return row


def _dam_break(sim):
    from .validation import dam_break_front_error

    g = float(np.linalg.norm(sim.case.solver.gravity))
    T, zs, ze, rel, rms = dam_break_front_error(sim.series_array("time"), sim.series_array("front_position"),
                                                sim.attrs["column_width"], gravity=g)
    return {"error": float(rms), "max_abs_rel_error": float(np.max(np.abs(rel))), "points": len(T)}


def _floating_log(sim):
    t = sim.series_array("time")
    f = sim.series_array("submerged_fraction")
    window = min(0.5, 0.2 * (t[-1] - t[0]))
    settled = f[t >= t[-1] - window - 1e-12]
    sg = float(sim.case.scene.specific_gravity)
    frac = float(settled.mean())
    return {"error": abs(frac - sg), "submerged_fraction": frac, "specific_gravity": sg, "fraction_ptp": float(np.ptp(settled))}


def _friction_slide(sim):
    t = sim.series_array("time")
    x = sim.bodies_array("position")[:, 0, 0]
    sel = t >= 0.2 - 1e-12
    if np.count_nonzero(sel) < 3:
        raise ConfigError("friction_slide: the acceleration is fitted over t >= 0.2 s: give a duration of at least 0.3 s")
    a_fit = float(np.polyfit(t[sel], x[sel], 2)[0] * 2.0)
    th = math.radians(sim.case.scene.angle)
    g = float(np.linalg.norm(sim.case.solver.gravity))
    exact = g * (math.sin(th) - sim.case.solver.friction_mu * math.cos(th))
    if exact <= 0:
        raise ConfigError(f"friction_slide: angle = {sim.case.scene.angle:g} degrees does not slide (tan a <= mu): "
                          f"the acceleration metric needs tan(angle) > friction_mu")
    return {"error": abs(a_fit - exact) / exact, "acceleration": a_fit, "exact_acceleration": exact}


METRICS = {
    "hydrostatic": ("mean |p - rho g h| / (rho g h) over probes", _hydrostatic),
    "dam_break": ("RMS relative error of the front vs Martin & Moyce, 0.8 <= T <= 3.3", _dam_break),
    "dam_break_3d": ("RMS relative error of the front vs Martin & Moyce, 0.8 <= T <= 3.3", _dam_break),
    "dam_break_small": ("RMS relative error of the front vs Martin & Moyce, 0.8 <= T <= 3.3", _dam_break),
    "floating_log": ("|submerged fraction - specific gravity|", _floating_log),
    "friction_slide": ("|a - g (sin - mu cos)| / g (sin - mu cos)", _friction_slide),
}
"""case -> (what ``error`` is, metric function of a finished Simulation)."""

BASE_COLUMNS = ["case", "d0", "particles", "steps", "wall_s", "error"]


# ---------------------------------------------------------------------------------- the study


def _check(case, d0s, overrides):
    if case not in METRICS:
        raise ConfigError(f"case = {case!r} has no error metric: choose one of {', '.join(METRICS)}")
    if "d0" in overrides:
        raise ConfigError("give the resolutions as d0s, not as an override d0")
    try:
        d0s = [float(v) for v in d0s]
    except (TypeError, ValueError):
        raise ConfigError(f"d0s = {d0s!r} must be a list of particle diameters (m)") from None
    if not d0s:
        raise ConfigError("d0s: give at least one particle diameter (m)")
    for v in d0s:
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"d0 = {v!r} must be a finite number > 0 (m)")
    # validate every configuration before any work (raises ConfigError naming the parameter)
    cases = [scenes.make_case(case, dict(overrides, d0=v)) for v in d0s]
    for c in cases:
        _precheck(c)
    return d0s, cases


def _precheck(c):
    """What the metric needs of the run, checked before any work."""
    dur, g = c.run.duration, float(np.linalg.norm(c.solver.gravity))
    if g <= 0.0:  # every metric (still water, the dam break's front, the slide) is set by gravity
        raise ConfigError(f"gravity = {c.solver.gravity!r}: the {c.name} metric needs gravity; allowed a non-zero vector (m/s^2)")
    if c.name == "hydrostatic" and dur < c.scene.settle_time + c.run.output_interval - 1e-12:
        raise ConfigError(f"hydrostatic: duration = {dur:g} s must be longer than settle_time = {c.scene.settle_time:g} s "
                          f"by at least one output interval ({c.run.output_interval:g} s): the probes are averaged after it")
    if c.name in ("dam_break", "dam_break_3d", "dam_break_small"):
        from .validation import martin_moyce

        a = max(1, round(c.scene.column_width / c.scene.d0)) * c.scene.d0
        te, _ = martin_moyce()
        T_last = float(te[(te >= 0.8) & (te <= 3.3)].max())
        t_need = T_last * math.sqrt(a / (2.0 * g))
        if dur < t_need - 1e-12:
            raise ConfigError(f"dam_break: duration = {dur:g} s ends before the last compared point of Martin & Moyce, "
                              f"T = {T_last:.4g} (t = {t_need:.4g} s for a = {a:g} m): allowed [{t_need:.4g}, inf) s")
    if c.name == "friction_slide":
        if dur < 0.3:
            raise ConfigError(f"friction_slide: duration = {dur:g} s: the acceleration is fitted over t >= 0.2 s; allowed [0.3, inf) s")
        th = math.radians(c.scene.angle)
        if math.sin(th) - c.solver.friction_mu * math.cos(th) <= 0:
            raise ConfigError(f"friction_slide: angle = {c.scene.angle:g} degrees does not slide (tan a <= friction_mu = "
                              f"{c.solver.friction_mu:g}): the acceleration metric needs tan(angle) > friction_mu")


def _warm_up(case, device):
    """Load every Warp module the case uses (a few steps at the coarsest resolution), so that the
    timed runs count neither compilation nor module loading."""
    from .simulation import Simulation
    from .solver import GuardTrip

    sim = Simulation(case, device=device)
    try:
        sim.step(2)
        sim._sample()
    except GuardTrip:
        pass


def error_vs_runtime(case, d0s, device=None, out=None, warmup=True, progress=False, **overrides):
    """Run ``case`` at each particle diameter in ``d0s`` (m) and measure its error and wall time.

    Args:
        case: a case with a metric (see ``METRICS``: hydrostatic, dam_break, dam_break_3d,
            dam_break_small, floating_log, friction_slide).
        d0s: particle diameters (m), one run each, in the order given.
        device: 'cpu', 'cuda' or None (CUDA when present).
        out: a directory: writes ``out/CASE_error_vs_runtime.csv`` and ``.png``. None: write nothing.
        warmup: first run a few steps at the coarsest d0 so that module loading is not timed.
        progress: show a progress bar per run.
        **overrides: any case parameter by key (e.g. ``duration``, ``sound_speed``), for every run.

    Returns:
        one dict per resolution (see the module docstring for the columns).
    """
    from .simulation import Simulation
    from .solver import GuardTrip

    d0s, cases = _check(case, d0s, overrides)
    if out is not None:
        os.makedirs(out, exist_ok=True)
    what, metric = METRICS[case]
    if warmup:
        _warm_up(cases[int(np.argmax(d0s))], device)
    rows = []
    for d0, c in zip(d0s, cases):
        sim = Simulation(c, device=device)
        trip = sim.run(progress=progress, raise_on_trip=False)
        row = {"case": case, "d0": d0, "particles": sim.particle_count, "steps": sim.steps, "wall_s": sim.wall_time}
        if isinstance(trip, GuardTrip):
            row.update({"error": float("nan"), "status": f"stopped: {trip.cause} (step {trip.step}, t = {trip.time:.4g} s)"})
        else:
            row.update(metric(sim))
            row["status"] = "ok"
        rows.append(row)
    if out is not None:
        write_csv(rows, csv_path(out, case))
        plot(rows, png_path(out, case), title=f"{case}: error vs wall time", ylabel=what)
    return rows


def csv_path(out, case):
    return os.path.join(out, f"{case}_error_vs_runtime.csv")


def png_path(out, case):
    return os.path.join(out, f"{case}_error_vs_runtime.png")


def columns(rows):
    """The CSV columns: the base ones, then every detail column in first-seen order, status last."""
    cols = list(BASE_COLUMNS)
    for r in rows:
        for k in r:
            if k not in cols and k != "status":
                cols.append(k)
    return cols + ["status"]


def write_csv(rows, path):
    from .io import ensure_parent

    cols = columns(rows)
    tmp = ensure_parent(path) + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k, "")) for k in cols})
    os.replace(tmp, path)
    return path


def _fmt(v):
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.10g}"
    return v


def read_csv(path):
    """Rows of a study CSV, numbers as floats (ints for particles, steps)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        d = {}
        for k, v in r.items():
            if k in ("case", "status"):
                d[k] = v
            elif k in ("particles", "steps", "points"):
                d[k] = int(v) if v != "" else None
            else:
                d[k] = float(v) if v != "" else float("nan")
        out.append(d)
    return out


def plot(rows, path, title="error vs wall time", ylabel="error"):
    """Error vs wall time on log-log axes, one point per resolution, labelled with d0 (PNG, Agg)."""
    # the Agg canvas directly, without pyplot: no global backend switch, no figure kept open
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    pts = [(r["wall_s"], r["error"], r["d0"]) for r in rows
           if math.isfinite(r.get("error", float("nan"))) and r["error"] > 0 and r["wall_s"] > 0]
    fig = Figure(figsize=(6.0, 4.2), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.set_xscale("log")
    ax.set_yscale("log")
    if pts:
        pts.sort()
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-")
        for w, e, d in pts:
            ax.annotate(f"d0 = {d:.3g} m", (w, e), textcoords="offset points", xytext=(-4, 7), ha="right", fontsize=8)
        ax.margins(x=0.3, y=0.2)
    else:
        ax.text(0.5, 0.5, "no finished run", transform=ax.transAxes, ha="center")
    stopped = [r for r in rows if r.get("status", "ok") != "ok"]
    if stopped:
        ax.text(0.02, 0.02, "stopped: " + ", ".join(f"d0 = {r['d0']:.3g}" for r in stopped), transform=ax.transAxes, fontsize=8)
    def label(v, _pos, keep=(1, 2, 3, 5)):  # plain numbers at 1, 2, 3 and 5 times a power of ten
        if v <= 0:
            return ""
        m = v / 10 ** math.floor(math.log10(v) + 1e-9)
        return f"{v:g}" if any(abs(m - k) < 1e-6 for k in keep) else ""

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FuncFormatter(label))
        axis.set_minor_formatter(FuncFormatter(label))
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("error")
    ax.set_title(f"{title}\nerror = {ylabel}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    from .io import ensure_parent

    tmp = ensure_parent(path) + ".tmp.png"
    fig.savefig(tmp, format="png")
    os.replace(tmp, path)
    return path


def table(rows, digits=4):
    """A markdown table of study rows."""
    cols = columns(rows)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for k in cols:
            v = r.get(k, "")
            if isinstance(v, float):
                v = "" if not math.isfinite(v) else f"{v:.{digits}g}"
            cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- command line


def parse_d0s(text):
    """'0.02,0.01' -> [0.02, 0.01]."""
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ConfigError(f"--d0 = {text!r} must be comma-separated particle diameters in metres, e.g. 0.02,0.01") from None
    if not vals:
        raise ConfigError("--d0: give at least one particle diameter (m)")
    return vals


def add_parser(sub, parents=()):
    """Add ``study`` to the CLI's subparsers."""
    s = sub.add_parser("study", help="studies: error vs runtime over resolutions, stability of stiff and extreme cases", parents=list(parents))
    ss = s.add_subparsers(dest="study", required=True)
    e = ss.add_parser("error-vs-runtime", parents=list(parents), help="run a case at several d0; write DIR/CASE_error_vs_runtime.csv and .png")
    e.add_argument("case", help=f"one of {', '.join(METRICS)}")
    e.add_argument("--d0", required=True, metavar="A,B,C", help="particle diameters in metres, comma-separated")
    e.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present, else cpu)")
    e.add_argument("--out", default="out/study", help="output directory (default: ./out/study)")
    e.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the case's)")
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="set a scene or solver parameter (repeatable); KEY=none (or KEY=) gives an optional one its default")
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    st = ss.add_parser("stability", parents=list(parents), help="stiff and extreme cases; write DIR/stability.csv and DIR/stability.md")
    st.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present, else cpu)")
    st.add_argument("--out", default="out/study", help="output directory (default: ./out/study)")
    st.add_argument("--quick", action="store_true", help="shorter runs (as the tests)")
    return s


def _check_device(device):
    if device not in (None, "cpu", "cuda") and not str(device).startswith("cuda:"):
        raise ConfigError(f"--device = {device!r}: allowed 'cpu' or 'cuda'")
    if device is not None and device.startswith("cuda"):
        from . import runtime

        if not runtime.init().is_cuda_available():
            raise ConfigError(f"--device = {device!r}: no CUDA device is available here; allowed: cpu")


def main(args):
    """Run ``warpmps study ...`` from parsed arguments; returns the exit status."""
    import sys

    def fail(msg):
        print(f"warpmps: error: {msg}", file=sys.stderr)
        return 2

    def check_out():
        try:
            os.makedirs(args.out, exist_ok=True)
            probe = os.path.join(args.out, f".warpmps-write-test-{os.getpid()}")
            with open(probe, "w"):
                pass
            os.remove(probe)
        except OSError as e:
            raise ConfigError(f"--out = {args.out!r} cannot be written ({e.strerror or e}): give a writable directory") from None

    try:
        _check_device(args.device)
        if args.study == "stability":
            from . import stability

            check_out()
            rows = stability.run_all(device=args.device, out=args.out, quick=args.quick)
            print(stability.table(rows))
            print(f"warpmps: wrote {os.path.join(args.out, 'stability.csv')} and stability.md", file=sys.stderr)
            bad = [r["name"] for r in rows if not r["as_expected"]]
            return 1 if bad else 0
        from .cli import parse_sets

        overrides = parse_sets(args.set)
        if args.duration is not None:
            overrides["duration"] = str(args.duration)
        if "d0" in overrides:
            raise ConfigError("give the resolutions with --d0 A,B,C, not --set d0=...")
        d0s = parse_d0s(args.d0)
        if args.case not in METRICS:
            raise ConfigError(f"case = {args.case!r} has no error metric: choose one of {', '.join(METRICS)}")
        # --set values are text: parse them by the fields' types once (validates before any work)
        typed = _typed_overrides(args.case, overrides)
        _check(args.case, d0s, typed)  # every resolution's configuration, before any work
        check_out()
    except ConfigError as e:
        return fail(str(e))
    try:
        rows = error_vs_runtime(args.case, d0s, device=args.device, out=args.out, progress=not args.quiet, **typed)
    except ConfigError as e:
        return fail(str(e))
    print(table(rows))
    print(f"warpmps: wrote {csv_path(args.out, args.case)} and {png_path(args.out, args.case)}", file=sys.stderr)
    return 0


def _typed_overrides(case, overrides):
    """Text values of --set parsed by the case's field types (unknown keys raise ConfigError)."""
    from .config import parse_value

    keys = scenes.allowed_keys(case)
    typed = {}
    for k, v in overrides.items():
        for types in keys.values():
            if k in types:
                typed[k] = parse_value(k, v, types[k])
                break
        else:
            scenes.make_case(case, {k: v}, strings=True)  # raises the case's own message for an unknown key
    return typed

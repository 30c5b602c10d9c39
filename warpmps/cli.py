"""Command line: a thin layer over the Python API.

    warpmps cases
    warpmps run [CASE] [--device cpu|cuda] [--out DIR] [--duration S] [--d0 M] [--set KEY=VALUE ...] [--quiet]
                [--no-usd] [--fps N] [--usd-color speed|pressure|none] [--frames] [--vtk] [--restart FILE] [--checkpoint-interval S]
    warpmps export-usd RUN.h5 [--out FILE] [--fps N] [--usd-color speed|pressure|none]
    warpmps sweep CASE --seeds N [--set KEY=V1,V2,...] --duration S --out DIR [--scheduler local|ADDRESS] [--workers N]
    warpmps blender RUN.usdc [--render PATH] [--frame F | --frames A:B[:S]] [--view side|oblique|top] [--hide PART ...]
    warpmps export-vtk RUN.h5 [--out FILE]
    warpmps plot RUN.h5 [--frame T] [--color speed|pressure|none] [--animate] [--out FILE]
    warpmps study error-vs-runtime CASE --d0 A,B,C [--device cpu|cuda] [--out DIR] [--duration S] [--set KEY=VALUE ...]
    warpmps study stability [--out DIR] [--device cpu|cuda] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

from . import scenes
from .config import ConfigError

# Exit codes (docs/reliability.md)
EXIT_OK = 0
EXIT_INTERNAL = 1  # a bug: the traceback is shown
EXIT_INPUT = 2  # bad input, refused before any work (or an unreadable file)
EXIT_GUARD = 3  # the guard stopped the run (non-finite values, out of the domain, too fast); outputs up to the last good state
EXIT_IO = 4  # a write failed during the run (disk full, ...); the last complete checkpoint is intact
EXIT_BUSY = 5  # the output folder is in use by another run
EXIT_SIGINT = 130  # interrupted by Ctrl-C: checkpoint written, the restart command printed
EXIT_SIGTERM = 143  # stopped by SIGTERM: the same


def _parser():
    p = argparse.ArgumentParser(prog="warpmps", description="3D MPS simulation of water and drift wood on NVIDIA Warp")
    p.add_argument("--verbose", action="store_true", help="show Warp's own output (banner, module loads, CUDA warnings); also WARPMPS_VERBOSE=1")
    p.add_argument("--debug", action="store_true", help="show the Python traceback of an interrupt")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--verbose", action="store_true", default=argparse.SUPPRESS, help="show Warp's own output (also WARPMPS_VERBOSE=1)")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show the Python traceback of an interrupt")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("cases", help="list the built-in cases, or every parameter of one", parents=[common])
    c.add_argument("case", nargs="?", default=None, help="a case or a scene file (.py): list its parameters with type, default, unit, range")
    r = sub.add_parser("run", help="run a case and write DIR/CASE.h5", parents=[common])
    r.add_argument("case", nargs="?", default=None,
                   help=f"a built-in case or a scene file (path/to/scene.py) (default: {scenes.DEFAULT_CASE}, or the case of --restart)")
    r.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present, else cpu)")
    r.add_argument("--out", default=None, help="output directory (default: ./out, or beside the run file of --restart)")
    r.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the case's)")
    r.add_argument("--d0", type=float, default=None, help="particle diameter in metres (default: the case's)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="set a scene or solver parameter (repeatable); KEY=none (or KEY=) gives an optional one its default")
    r.add_argument("--quiet", action="store_true", help="print nothing but the closing line (or an error)")
    r.add_argument("--no-usd", action="store_true", help="do not write DIR/CASE.usdc")
    r.add_argument("--fps", type=float, default=None, help="USD frame rate (default: the largest rate <= 50 that the output interval divides)")
    r.add_argument("--usd-kinds", default="fluid", metavar="K1,K2", help="particle kinds shown as USD water points (default: fluid)")
    r.add_argument("--usd-fields", default="pressure", metavar="F1,F2",
                   help="per-particle fields as USD primvars: pressure, number_density, or none (default: pressure)")
    r.add_argument("--usd-color", default="speed", choices=("speed", "pressure", "none"),
                   help="the USD water's colour: speed (m/s, default), pressure (Pa) or none (one blue); see docs/viewers.md")
    r.add_argument("--usd-color-range", default=None, metavar="LO,HI",
                   help="the colour field's range in its unit (default: from the initial water column's height)")
    r.add_argument("--frames", action="store_true", help="also write particle frames to DIR/CASE.frames.h5")
    r.add_argument("--vtk", action="store_true", help="also write DIR/CASE.vtkhdf for ParaView at the end (implies --frames)")
    r.add_argument("--restart", default=None, metavar="FILE", help="continue the run from the checkpoint in FILE (a CASE.h5)")
    r.add_argument("--changed-scene", choices=("stored", "file"), default=None,
                   help="--restart of a scene file changed since the run: continue with the source stored in the run file, or the edited file")
    r.add_argument("--checkpoint-interval", type=float, default=None, metavar="S",
                   help="rewrite DIR/CASE.h5 with a checkpoint every S simulated seconds (default: a tenth of the duration)")
    e = sub.add_parser("export-usd", help="turn the particle frames of a run into USD", parents=[common])
    e.add_argument("run", help="a run file CASE.h5 written with --frames")
    e.add_argument("--out", default=None, help="the USD file (default: beside the run file, CASE.usdc)")
    e.add_argument("--fps", type=float, default=None, help="frame rate (default: from the frame times)")
    e.add_argument("--usd-kinds", default="fluid", metavar="K1,K2", help="particle kinds shown as water points (default: fluid)")
    e.add_argument("--usd-color", default="speed", choices=("speed", "pressure", "none"), help="the water's colour field (default: speed)")
    e.add_argument("--usd-color-range", default=None, metavar="LO,HI", help="the colour field's range (default: from the first frame's water)")
    v = sub.add_parser("export-vtk", help="turn the particle frames of a run into a VTKHDF file (ParaView, VTK)", parents=[common])
    v.add_argument("run", help="a run file CASE.h5 written with --frames")
    v.add_argument("--out", default=None, help="the VTKHDF file (default: beside the run file, CASE.vtkhdf)")
    q = sub.add_parser("plot", help="pictures of a run's particles (side and top views) without a viewer", parents=[common])
    q.add_argument("run", help="a run file CASE.h5 written with --frames")
    q.add_argument("--frame", type=float, default=None, metavar="T", help="the frame nearest T seconds (default: the last)")
    q.add_argument("--color", default="speed", help="water colour: speed (m/s), pressure (Pa) or none (default: speed)")
    q.add_argument("--animate", action="store_true", help="every frame into an animation (GIF, or MP4 with ffmpeg) instead of one PNG")
    q.add_argument("--out", default=None, help="the picture (default: beside the run file, CASE_tT.png or CASE.gif)")
    from .study import add_parser as add_study_parser

    add_study_parser(sub, parents=[common])  # warpmps study error-vs-runtime CASE --d0 A,B,C ... | warpmps study stability ...
    from .blender import add_parser as add_blender_parser

    add_blender_parser(sub, parents=[common])  # warpmps blender RUN.usdc [--render PATH] ...
    from .ensemble.cli import add_parser as add_sweep_parser

    add_sweep_parser(sub, parents=[common])  # warpmps sweep CASE --seeds N --set KEY=V1,V2 --duration T --out DIR
    return p


def parse_sets(items):
    """``--set KEY=VALUE`` items -> {key: text} (values parsed later by each field's type). A key
    given twice is refused, naming both values."""
    overrides = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r} must be KEY=VALUE")
        k, v = item.split("=", 1)
        k, v = k.strip(), v.strip()
        if k in overrides:
            raise ConfigError(f"--set {k} is given twice ({k}={overrides[k]} and {k}={v}): give it once")
        overrides[k] = v
    return overrides


def export_usd(args):
    """``warpmps export-usd RUN.h5``: every failure ends in one ``warpmps: error:`` line."""
    try:
        return _export_usd(args)
    except _UserError as e:
        return _fail(str(e), e.code)


class _UserError(Exception):
    def __init__(self, msg, code=EXIT_INPUT):
        super().__init__(msg)
        self.code = code


def _frames_beside(run):
    """(stem, frames file) of the run file ``run``, refusing a frames file given as the run file and
    a run without frames."""
    stem, _ = os.path.splitext(run)
    if stem.endswith(".frames"):
        raise _UserError(f"{run} is a frames file, not a run file: give the run file {stem[:-len('.frames')]}.h5")
    frames_path = stem + ".frames.h5"
    if not os.path.exists(frames_path):
        raise _UserError(f"no particle frames beside {run} (expected {frames_path}; run with --frames)")
    return stem, frames_path


def _check_frames_of_run(run, frames_path, run_id=False):
    """Refuse a frames file left beside ``run`` by another run: its run id must be the run file's
    (``run_id``: the run file's, read from it when not given; a run file without one, written
    before run ids, takes any frames)."""
    import h5py

    from .io.frames import CutShortError, frames_run_id

    if run_id is False:
        try:
            with h5py.File(run, "r") as f:
                run_id = f.attrs.get("run_id")
        except OSError as e:
            raise _UserError(f"cannot read the run file {run}: {e} (a damaged or partly written file?)") from None
    if run_id is None:
        return
    run_id = run_id.decode() if isinstance(run_id, bytes) else str(run_id)
    try:
        frames_id = frames_run_id(frames_path)
    except CutShortError as e:  # its message names the file
        raise _UserError(str(e)) from None
    except (OSError, KeyError, ValueError) as e:
        raise _UserError(f"cannot read the frames file {frames_path}: {e} (a damaged or partly written file?)") from None
    if frames_id is None:
        raise _UserError(f"{frames_path} has no run id: it was not written with {run}; run again with --frames")
    if frames_id != run_id:
        raise _UserError(f"{frames_path} holds the frames of another run (run id {frames_id}, the run file's is {run_id}): "
                         "it is left from an earlier run; run again with --frames")


def _from_frames(args, write):
    """A command that turns the frames beside the run file ``args.run`` into a file:
    ``write(stem, frames_path)`` returns the path written. Every failure ends in one
    ``warpmps: error:`` line (bad input exit 2, a failed write exit 4)."""
    try:
        if not os.path.exists(args.run):
            raise _UserError(f"run file {args.run!r} does not exist")
        stem, frames_path = _frames_beside(args.run)
        _check_frames_of_run(args.run, frames_path)
        try:
            out = write(stem, frames_path)
        except (ValueError, RuntimeError) as e:  # bad input; a missing writer (Pillow, ffmpeg)
            raise _UserError(str(e)) from None
        except (OSError, KeyError) as e:
            raise _UserError(f"cannot turn {frames_path} into a file: {e}", EXIT_IO) from None
        print(f"wrote {out}")
        return 0
    except _UserError as e:
        return _fail(str(e), e.code)


def export_vtk(args):
    """``warpmps export-vtk RUN.h5``: the run's frames as CASE.vtkhdf (warpmps/io/vtkhdf.py)."""
    from .io.vtkhdf import export_vtkhdf

    return _from_frames(args, lambda stem, frames_path: export_vtkhdf(frames_path, args.out or stem + ".vtkhdf"))


def plot_command(args):
    """``warpmps plot RUN.h5``: a PNG of one frame (or an animation) from the run's frames
    (warpmps/plot.py)."""
    from . import plot

    def write(stem, frames_path):
        if not args.animate:
            return plot.plot_frame(frames_path, time=args.frame, out=args.out, color=args.color).path
        if args.frame is not None:
            raise ValueError("--frame and --animate: give one (an animation holds every frame)")
        return plot.animate(frames_path, out=args.out, color=args.color)

    return _from_frames(args, write)


def _export_usd(args):
    import h5py

    from .io.frames import read_frames
    from .io.usd import UsdWriter, frame_number
    from .model import KIND_NAMES

    if not os.path.exists(args.run):
        raise _UserError(f"run file {args.run!r} does not exist")
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        raise _UserError(f"--fps = {args.fps!r} must be > 0")
    kinds = tuple(k.strip() for k in args.usd_kinds.split(",") if k.strip())
    if not kinds:
        raise _UserError(f"--usd-kinds = {args.usd_kinds!r} names no particle kind: give one or more of {', '.join(KIND_NAMES)}")
    for k in kinds:
        if k not in KIND_NAMES:
            raise _UserError(f"--usd-kinds: {k!r} is not a particle kind; allowed: {', '.join(KIND_NAMES)}")
    codes = [KIND_NAMES[k] for k in kinds]
    try:
        color_range = _color_range(args.usd_color_range, "--usd-color-range")
    except ConfigError as e:
        raise _UserError(str(e)) from None
    if args.out is not None and os.path.splitext(args.out)[1].lower() not in USD_SUFFIXES:
        raise _UserError(f"--out = {args.out!r}: a USD file is named .usdc (binary), .usda (text) or .usd")
    stem, frames_path = _frames_beside(args.run)
    try:
        with h5py.File(args.run, "r") as f:
            if "checkpoint" not in f or "config" not in f.attrs:
                raise _UserError(f"{args.run} is not a warpmps run file with a checkpoint (export-usd reads the boundary and body shapes "
                                 "from it)")
            run_id = f.attrs.get("run_id")
            g = f["checkpoint"]
            n = int(g["particle_count"][0])
            kind = g["particle_kind"][:n]
            wall = kind == KIND_NAMES["wall"]
            x = g["particle_x"][:n]
            d = g["particle_diameter"][:n]
            body = g["particle_body"][:n]
            rest = g["particle_rest"][:n]
            pid = g["particle_id"][:n]
            names = json.loads(f["bodies"].attrs["names"]) if "bodies" in f else []
            part_names = json.loads(f["parts"].attrs["names"]) if "parts" in f else []
            part_of_id = f["parts/part_of_id"][...] if "parts" in f else None
            slope = float(f.attrs.get("slope_angle", 0.0))
    except (OSError, KeyError, ValueError) as e:
        raise _UserError(f"cannot read the run file {args.run}: {e} (a damaged or partly written file?)") from None
    _check_frames_of_run(args.run, frames_path, run_id)
    try:
        times = [t for t, *_ in read_frames(frames_path)]
    except _UserError:
        raise
    except (OSError, KeyError, ValueError) as e:
        raise _UserError(f"cannot read the frames file {frames_path}: {e} (a damaged or partly written file?)") from None
    if not times:
        raise _UserError(f"{frames_path} holds no frame")
    fps = args.fps or (1.0 / (times[1] - times[0]) if len(times) > 1 else 1.0)
    frames = [frame_number(t, fps) for t in times]  # every frame time on a frame of its own, checked before writing
    same = [k for k in range(1, len(frames)) if frames[k] <= frames[k - 1]]
    if same:
        k = same[0]
        gap = min(b - a for a, b in zip(times, times[1:]) if b > a) if len(set(times)) > 1 else 0.0
        need = f"; allowed --fps >= {1.0 / gap:.4g} (the frames are {gap:.4g} s apart)" if gap > 0 else ""
        raise _UserError(f"--fps = {fps:g} puts the frames at t = {times[k - 1]:.6g} s and t = {times[k]:.6g} s on the same frame "
                         f"({frames[k]}){need}")
    out = args.out or stem + ".usdc"
    from .io import ensure_parent
    from .recorder import FolderBusy, OutputLock

    try:
        ensure_parent(out)
        lock = OutputLock(os.path.dirname(os.path.abspath(out)), "export-usd").acquire()  # not while a run writes there
    except FolderBusy as e:
        raise _UserError(str(e).replace("--out = ", "the folder of ", 1), EXIT_BUSY) from None
    except OSError as e:
        raise _UserError(f"cannot write {out}: {e.strerror or e}", EXIT_IO) from None
    try:
        from .io.usd import bodies_present, part_names_of

        reach = [float(np.max(np.linalg.norm(rest[body == k], axis=1) + d[body == k])) if np.any(body == k) else 0.0 for k in range(len(names))]
        radii = np.where(np.asarray(reach) > 0, reach, max(reach, default=0.0))  # a body without particles at the checkpoint: the largest

        w = UsdWriter(out, fps, kinds=kinds, run_id=None if run_id is None else str(run_id), color=args.usd_color,
                      color_range=color_range)
        w.begin_arrays(x[wall], d[wall], [(nm, rest[body == k], d[body == k]) for k, nm in enumerate(names)], slope_angle=slope,
                       boundary_part=part_names_of(pid[wall], part_of_id, part_names))
        for t, rows, bp, bo in read_frames(frames_path):
            sel = np.isin(rows["kind"], codes)
            shown = None
            if bp is not None and len(names):  # a body is in the run at a frame when it has particles
                if "body" in rows:
                    b = rows["body"][rows["body"] >= 0]
                    shown = np.bincount(b, minlength=len(names))[: len(names)] > 0
                else:  # a frames file written before the body column: rigid particles within the body's reach
                    rigid = np.isin(rows["kind"], [KIND_NAMES["rigid"], KIND_NAMES["small_rigid"]])
                    shown = bodies_present(rows["position"][rigid], bp, radii)
            w.write_arrays(w.frame_of(t), rows["position"][sel], rows["id"][sel], rows["diameter"][sel], rows["velocity"][sel],
                           {"pressure": rows["pressure"][sel]}, bp, bo, shown)
    except OSError as e:
        raise _UserError(f"cannot write {out}: {e.strerror or e}", EXIT_IO) from None
    finally:
        lock.release()
    print(f"warpmps: wrote {len(times)} frames to {out}", file=sys.stderr)
    return 0


_COMMANDS = {"export-usd": "export_usd", "export-vtk": "export_vtk", "plot": "plot_command", "run": "run_command",
             "sweep": ".ensemble.cli:main", "blender": ".blender:main", "study": ".study:main"}
"""Subcommand -> its function here, or ``.module:function`` (imported when that command runs)."""


def _command(name):
    import importlib

    target = _COMMANDS.get(name, "run_command")
    if ":" not in target:
        return globals()[target]
    module, func = target.split(":")
    return getattr(importlib.import_module(module, __package__), func)


USD_SUFFIXES = (".usdc", ".usda", ".usd")
"""The file names export-usd writes (what pxr's Sdf.Layer makes a stage of, bar the .usdz package)."""


def _color_range(text, option="--usd-color-range"):
    """``LO,HI`` -> (lo, hi), or None for None."""
    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in str(text).split(","))
    except ValueError:
        raise ConfigError(f"{option} = {text!r}: give LO,HI (two numbers in the colour field's unit)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ConfigError(f"{option} = {text!r}: allowed finite LO < HI")
    return (lo, hi)


def list_cases(case=None):
    """``warpmps cases``: the cases; ``warpmps cases CASE``: every parameter of CASE."""
    if case is None:
        width = max(len(n) for n in scenes.CASES)
        for name, spec in scenes.CASES.items():
            mark = "  (default)" if name == scenes.DEFAULT_CASE else ""
            print(f"{name:{width}s}  {spec.description}{mark}")
        print("\nwarpmps cases CASE lists a case's parameters (type, default, unit, allowed range, meaning).")
        return 0
    from .params import format_parameters

    try:
        print(format_parameters(case), end="")
    except ConfigError as e:
        return _fail(str(e))
    return 0


def _fail(msg, code=2):
    print(f"warpmps: error: {msg}", file=sys.stderr)
    return code


def main(argv=None):
    args = _parser().parse_args(argv)
    if args.verbose:
        from . import runtime

        runtime.set_verbose(True)
    debug = getattr(args, "debug", False)
    try:
        if args.command == "cases":
            return list_cases(args.case)
        return _command(args.command)(args)
    except KeyboardInterrupt:  # before or after a run's stepping: nothing half-written (files are replaced atomically)
        if debug:
            raise
        return _fail("interrupted", EXIT_SIGINT)


def _estimate_printer(quiet):
    """After the first batches of steps (at least 2 s of wall time), print once how many steps the
    run will take and how long; with --quiet only when that is more than an hour."""
    state = {"done": False}

    def on_batch(sim, t_end):
        if state["done"] or sim.steps == 0:
            return
        import time as _t

        start = state.setdefault("t0", (_t.perf_counter(), sim.steps, sim.time))
        wall = _t.perf_counter() - start[0]
        steps = sim.steps - start[1]
        if wall < 2.0 or steps < 1:
            return
        state["done"] = True
        per_step = wall / steps
        dt = max(sim.dt_limit, 1e-30)
        left_steps = max(t_end - sim.time, 0.0) / dt
        left = left_steps * per_step
        if quiet and left < 3600:
            return
        print(f"\nwarpmps: estimate: about {left_steps:,.0f} more steps of {dt:.3g} s at {1e3 * per_step:.3g} ms each: "
              f"{_duration_text(left)} of wall time" + (" (stop with Ctrl-C: the run is checkpointed and can be continued)" if left > 3600 else ""),
              file=sys.stderr, flush=True)

    return on_batch


def _duration_text(s):
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 3 * 86400:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"


def run_command(args):
    """``warpmps run``: validate everything, take the output folder, build, run, write."""
    from .memory import human_bytes

    # --- validate everything before any work
    try:
        overrides = parse_sets(args.set)
        for opt, key in (("--d0", "d0"), ("--duration", "duration")):
            value = getattr(args, key)
            if value is not None and key in overrides:
                raise ConfigError(f"{opt} {value:g} and --set {key}={overrides[key]} both give {key}: give it once")
        if args.d0 is not None:
            overrides["d0"] = str(args.d0)
        saved = {}
        if args.changed_scene is not None and args.restart is None:  # it chooses between a restart's scene sources
            raise ConfigError(f"--changed-scene {args.changed_scene} needs --restart: it says which scene a restarted run continues with")
        if args.usd_fields.strip() not in ("none", "") and not any(k.strip() for k in args.usd_fields.split(",")):
            raise ConfigError(f"--usd-fields = {args.usd_fields!r} names no field: give pressure, number_density, or none")
        if args.usd_color == "none" and args.usd_color_range is not None:
            raise ConfigError("--usd-color-range with --usd-color none: the stage colours nothing, so the range would be dropped")
        if args.restart is not None:
            if not os.path.exists(args.restart):
                raise ConfigError(f"--restart = {args.restart!r} does not exist")
            if overrides:
                raise ConfigError("--set and --d0 cannot change a restarted run: it continues with the configuration in its file")
            import h5py

            if args.out is None:
                args.out = os.path.dirname(os.path.abspath(args.restart))  # continue beside the run file
            try:
                with h5py.File(args.restart, "r") as f:
                    if "config" not in f.attrs:
                        raise ConfigError(f"--restart = {args.restart!r} is not a warpmps run file"
                                          + (" (it is a frames file: give the run file CASE.h5)" if "frames" in f else ""))
                    if "checkpoint" not in f:
                        raise ConfigError(f"--restart = {args.restart!r} holds no checkpoint")
                    saved = {k: f.attrs[k] for k in ("case", "usd_fps", "usd_frame_every", "usd_kinds", "usd_fields", "usd_color", "outputs_usd",
                                                     "outputs_frames") if k in f.attrs}
                    from .io.checkpoint import case_from_file

                    case = case_from_file(f, changed_scene=args.changed_scene)
            except OSError as e:
                raise ConfigError(f"--restart = {args.restart!r} cannot be read ({e}): not a run file, or a damaged one") from None
            except (KeyError, ValueError) as e:
                if isinstance(e, ConfigError):
                    raise
                raise ConfigError(f"--restart = {args.restart!r} cannot be read ({e}): a damaged run file?") from None
            if args.case is not None and args.case != case.name and not (args.case.endswith(".py") and case.definition is not None):
                raise ConfigError(f"--restart {args.restart} holds a {case.name!r} run, not {args.case!r}")
            if args.case is not None and args.case.endswith(".py") and case.definition is not None:
                stored = getattr(case.definition, "source_path", None)
                if stored is None or os.path.abspath(args.case) != os.path.abspath(stored):
                    from .scene import load_scene_file

                    given = load_scene_file(args.case).name  # the run continues its stored scene: the file must define it
                    if given != case.name:
                        raise ConfigError(f"--restart {args.restart} holds a run of scene {case.name!r} (from {stored}), "
                                          f"not of {args.case}, which defines {given!r}")
            total = case.run.duration if args.duration is None else float(args.duration)
            if not (math.isfinite(total) and total > 0):
                raise ConfigError(f"--duration = {args.duration!r} must be > 0 (s)")
            if "usd_fps" in saved:
                if args.fps is not None and abs(args.fps - float(saved["usd_fps"])) > 1e-9 * args.fps:
                    raise ConfigError(f"--fps = {args.fps:g}: the restarted run's USD stage has {float(saved['usd_fps']):g} frames per second")
                args.fps = float(saved["usd_fps"])
                args.usd_kinds = str(saved.get("usd_kinds", args.usd_kinds))
                args.usd_fields = str(saved.get("usd_fields", args.usd_fields))
                args.usd_color = str(saved.get("usd_color", "none"))  # a stage written before colours: none
            if int(saved.get("outputs_frames", 0)):
                args.frames = True  # the run wrote frames: keep writing them
            elif args.vtk:
                raise ConfigError(f"--vtk: {args.restart} was run without --frames, so the VTKHDF file would miss every frame before "
                                  "the restart; run with --frames (or --vtk) from the start")
            if args.usd_color_range is not None:
                raise ConfigError("--usd-color-range: a restarted run keeps its USD stage's colour field and range")
            if "outputs_usd" in saved and not int(saved["outputs_usd"]):
                args.no_usd = True
        else:
            if args.out is None:
                args.out = "out"
            if args.duration is not None:
                overrides["duration"] = str(args.duration)
            case = scenes.make_case(args.case or scenes.DEFAULT_CASE, overrides, strings=True)
            total = case.run.duration
        if args.device not in (None, "cpu", "cuda") and not str(args.device).startswith("cuda:"):
            raise ConfigError(f"--device = {args.device!r}: allowed 'cpu' or 'cuda'")
        if args.device is not None and args.device.startswith("cuda"):
            from . import runtime

            if not runtime.init().is_cuda_available():
                raise ConfigError(f"--device = {args.device!r}: no CUDA device is available here; allowed: cpu")
        if args.vtk:
            args.frames = True  # the VTKHDF file is made from the frames
        usd_kinds = tuple(k.strip() for k in args.usd_kinds.split(",") if k.strip())
        usd_fields = () if args.usd_fields.strip() in ("none", "") else tuple(k.strip() for k in args.usd_fields.split(",") if k.strip())
        from .recorder import FolderBusy, Recorder, check_out_dir, frame_step

        try:
            recorder = Recorder(args.out, usd=not args.no_usd, fps=args.fps, usd_kinds=usd_kinds, usd_fields=usd_fields, frames=args.frames,
                                checkpoint_interval=args.checkpoint_interval, usd_color=args.usd_color,
                                usd_color_range=_color_range(args.usd_color_range))
        except ConfigError as e:  # name the command-line option
            msg = str(e)
            for key, opt in (("usd_kinds", "--usd-kinds"), ("usd_fields", "--usd-fields"), ("usd_color", "--usd-color"),
                             ("checkpoint_interval", "--checkpoint-interval"),
                             ("fps", "--fps")):
                if msg.startswith(key):
                    msg = opt + msg[len(key):]
                    break
            raise ConfigError(msg) from None
        check_out_dir(args.out)
        try:
            frame_step(case.run.output_interval, args.fps)
        except ConfigError as e:
            raise ConfigError(f"--{e}") from None
    except ConfigError as e:
        return _fail(str(e))

    # --- the output folder is this run's from here on (a second run into it refuses)
    try:
        recorder.acquire(case.name)
    except FolderBusy as e:
        return _fail(str(e), EXIT_BUSY)
    except OSError as e:
        return _fail(f"{e.strerror or e}; nothing was run", EXIT_IO)
    from . import runtime

    notices = runtime.notices()
    try:
        return _run_locked(args, case, total, recorder, human_bytes)
    finally:
        recorder.release()
        runtime.set_notices(notices)  # main() called from Python leaves the process as it found it


def _run_locked(args, case, total, recorder, human_bytes):
    from . import runtime
    from .simulation import Interrupted, Simulation
    from .solver import GuardTrip

    if recorder.lock.stale and not args.quiet:
        st = recorder.lock.stale
        print(f"warpmps: note: replaced a stale lock of run {st.get('case', '?')!r} (PID {st.get('pid')}, started {st.get('started', '?')}; "
              "that process is gone)", file=sys.stderr)
    runtime.set_notices(not args.quiet)
    try:
        if args.restart is not None:
            sim = Simulation.restart(args.restart, device=args.device, changed_scene=args.changed_scene)
        else:
            sim = Simulation(case, device=args.device)
    except (ValueError, ConfigError, OSError, OverflowError) as e:
        return _fail(str(e))
    path = os.path.join(args.out, f"{case.name}.h5")
    if args.restart is not None and sim.solver.reached(sim.time, total):
        return _fail(f"--restart: the run is already at t = {sim.time:g} s, at or past --duration = {total:g} s; give a longer --duration")
    if not args.quiet:
        print(f"warpmps: {case.name} on {sim.device}: {sim.particle_count:,} particles (about {human_bytes(sim.memory_estimate)} of device memory), "
              f"d0 = {sim.model.d0:g} m, c = {sim.model.sound_speed:.4g} m/s, to t = {total:g} s", file=sys.stderr)
    sim.stop_signals = ("SIGINT", "SIGTERM")  # both stop the run cleanly after whole steps
    sim.on_batch = _estimate_printer(args.quiet)
    try:
        trip = sim.run(total - sim.time, progress=not args.quiet, raise_on_trip=False, outputs=recorder)
    except Interrupted as e:
        if getattr(args, "debug", False):
            import traceback

            traceback.print_exc()
        again = (f"warpmps run --restart {path}" + (f" --duration {total:g}" if args.duration is not None else "")
                 + (f" --device {args.device}" if args.device else ""))
        print(f"warpmps: {e.reason}: stopped at t = {e.time:.6g} s (step {e.step}); {path} holds this state. Continue with:\n  {again}",
              file=sys.stderr)
        return EXIT_SIGTERM if e.reason == "SIGTERM" else EXIT_SIGINT
    except (OSError, ValueError) as e:
        held = f"; {path} holds the last complete checkpoint" if os.path.exists(path) and "intact" not in str(e) else ""
        return _fail(f"the run stopped at t = {sim.time:g} s: {e}{held}", code=EXIT_IO)
    if recorder.replaced and not args.quiet:
        print(f"warpmps: replaced the files of an earlier {case.name!r} run in {args.out}", file=sys.stderr)
    if args.vtk:  # also after a guard trip: the frames up to the last good state
        from .io.vtkhdf import export_vtkhdf

        vtk_path = os.path.join(args.out, f"{case.name}.vtkhdf")
        try:
            export_vtkhdf(os.path.join(args.out, f"{case.name}.frames.h5"), vtk_path)
        except (OSError, ValueError) as e:
            return _fail(f"cannot write {vtk_path}: {e}", code=EXIT_IO)
        recorder.paths.append(vtk_path)
    if isinstance(trip, GuardTrip):
        print(f"warpmps: {trip}\nwarpmps: wrote the samples up to the last good state to {path}", file=sys.stderr)
        return EXIT_GUARD
    print(f"warpmps: {sim.steps} steps in {sim.wall_time:.1f} s; wrote {', '.join(recorder.paths)}", file=sys.stderr)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())

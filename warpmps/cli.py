"""Command line: a thin layer over the Python API.

    warpmps cases
    warpmps run [CASE] [--device cpu|cuda] [--out DIR] [--duration S] [--d0 M] [--set KEY=VALUE ...] [--quiet]
                [--no-usd] [--fps N] [--frames] [--restart FILE] [--checkpoint-interval S]
    warpmps export-usd RUN.h5 [--out FILE] [--fps N]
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


def _parser():
    p = argparse.ArgumentParser(prog="warpmps", description="3D MPS simulation of water and drift wood on NVIDIA Warp")
    p.add_argument("--verbose", action="store_true", help="show Warp's own output (banner, module loads, CUDA warnings); also WARPMPS_VERBOSE=1")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--verbose", action="store_true", default=argparse.SUPPRESS, help="show Warp's own output (also WARPMPS_VERBOSE=1)")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("cases", help="list the built-in cases, or every parameter of one", parents=[common])
    c.add_argument("case", nargs="?", default=None, help="a case or a scene file (.py): list its parameters with type, default, unit, range")
    r = sub.add_parser("run", help="run a case and write DIR/CASE.h5", parents=[common])
    r.add_argument("case", nargs="?", default=None,
                   help=f"a built-in case or a scene file (path/to/scene.py) (default: {scenes.DEFAULT_CASE}, or the case of --restart)")
    r.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present, else cpu)")
    r.add_argument("--out", default="out", help="output directory (default: ./out)")
    r.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the case's)")
    r.add_argument("--d0", type=float, default=None, help="particle diameter in metres (default: the case's)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="set a scene or solver parameter (repeatable)")
    r.add_argument("--quiet", action="store_true", help="print nothing but the closing line (or an error)")
    r.add_argument("--no-usd", action="store_true", help="do not write DIR/CASE.usdc")
    r.add_argument("--fps", type=float, default=None, help="USD frame rate (default: the largest rate <= 50 that the output interval divides)")
    r.add_argument("--usd-kinds", default="fluid", metavar="K1,K2", help="particle kinds shown as USD water points (default: fluid)")
    r.add_argument("--usd-fields", default="pressure", metavar="F1,F2",
                   help="per-particle fields as USD primvars: pressure, number_density, or none (default: pressure)")
    r.add_argument("--frames", action="store_true", help="also write particle frames to DIR/CASE.frames.h5")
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
    from .study import add_parser as add_study_parser

    add_study_parser(sub, parents=[common])  # warpmps study error-vs-runtime CASE --d0 A,B,C ... | warpmps study stability ...
    return p


def parse_sets(items):
    """``--set KEY=VALUE`` items -> {key: text} (values parsed later by each field's type)."""
    overrides = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r} must be KEY=VALUE")
        k, v = item.split("=", 1)
        overrides[k.strip()] = v.strip()
    return overrides


def export_usd(args):
    import h5py

    from .io.frames import read_frames
    from .io.usd import UsdWriter
    from .model import KIND_NAMES

    if not os.path.exists(args.run):
        return _fail(f"run file {args.run!r} does not exist")
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        return _fail(f"--fps = {args.fps!r} must be > 0")
    kinds = tuple(k.strip() for k in args.usd_kinds.split(",") if k.strip())
    for k in kinds:
        if k not in KIND_NAMES:
            return _fail(f"--usd-kinds: {k!r} is not a particle kind; allowed: {', '.join(KIND_NAMES)}")
    codes = [KIND_NAMES[k] for k in kinds]
    stem, _ = os.path.splitext(args.run)
    frames_path = stem + ".frames.h5"
    if not os.path.exists(frames_path):
        return _fail(f"no particle frames beside {args.run} (expected {frames_path}; run with --frames)")
    with h5py.File(args.run, "r") as f:
        if "checkpoint" not in f:
            return _fail(f"{args.run} holds no checkpoint, which export-usd reads the boundary and body shapes from")
        g = f["checkpoint"]
        n = int(g["particle_count"][0])
        kind = g["particle_kind"][:n]
        wall = kind == KIND_NAMES["wall"]
        x = g["particle_x"][:n]
        d = g["particle_diameter"][:n]
        body = g["particle_body"][:n]
        rest = g["particle_rest"][:n]
        names = json.loads(f["bodies"].attrs["names"]) if "bodies" in f else []
    times = [t for t, *_ in read_frames(frames_path)]
    if not times:
        return _fail(f"{frames_path} holds no frame")
    fps = args.fps or (1.0 / (times[1] - times[0]) if len(times) > 1 else 1.0)
    out = args.out or stem + ".usdc"
    w = UsdWriter(out, fps, kinds=kinds)
    w.begin_arrays(x[wall], d[wall], [(nm, rest[body == k], d[body == k]) for k, nm in enumerate(names)])
    for t, rows, bp, bo in read_frames(frames_path):
        sel = np.isin(rows["kind"], codes)
        w.write_arrays(w.frame_of(t), rows["position"][sel], rows["id"][sel], rows["diameter"][sel], rows["velocity"][sel],
                       {"pressure": rows["pressure"][sel]}, bp, bo)
    print(f"warpmps: wrote {len(times)} frames to {out}", file=sys.stderr)
    return 0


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
    if args.command == "export-usd":
        return export_usd(args)
    if args.command == "study":
        from .study import main as study_main

        return study_main(args)
    if args.command == "cases":
        return list_cases(args.case)

    # --- validate everything before any work
    try:
        overrides = parse_sets(args.set)
        if args.d0 is not None:
            overrides["d0"] = str(args.d0)
        saved = {}
        if args.restart is not None:
            if not os.path.exists(args.restart):
                raise ConfigError(f"--restart = {args.restart!r} does not exist")
            if overrides:
                raise ConfigError("--set and --d0 cannot change a restarted run: it continues with the configuration in its file")
            import h5py

            try:
                with h5py.File(args.restart, "r") as f:
                    if "checkpoint" not in f:
                        raise ConfigError(f"--restart = {args.restart!r} holds no checkpoint")
                    saved = {k: f.attrs[k] for k in ("case", "usd_fps", "usd_frame_every", "usd_kinds", "usd_fields") if k in f.attrs}
                    from .io.checkpoint import case_from_file

                    case = case_from_file(f, changed_scene=args.changed_scene)
            except OSError as e:
                raise ConfigError(f"--restart = {args.restart!r} cannot be read ({e})") from None
            if args.case is not None and args.case != case.name and not (args.case.endswith(".py") and case.definition is not None):
                raise ConfigError(f"--restart {args.restart} holds a {case.name!r} run, not {args.case!r}")
            total = case.run.duration if args.duration is None else float(args.duration)
            if not (math.isfinite(total) and total > 0):
                raise ConfigError(f"--duration = {args.duration!r} must be > 0 (s)")
            if "usd_fps" in saved:
                if args.fps is not None and abs(args.fps - float(saved["usd_fps"])) > 1e-9 * args.fps:
                    raise ConfigError(f"--fps = {args.fps:g}: the restarted run's USD stage has {float(saved['usd_fps']):g} frames per second")
                args.fps = float(saved["usd_fps"])
                args.usd_kinds = str(saved.get("usd_kinds", args.usd_kinds))
                args.usd_fields = str(saved.get("usd_fields", args.usd_fields))
        else:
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
        usd_kinds = tuple(k.strip() for k in args.usd_kinds.split(",") if k.strip())
        usd_fields = () if args.usd_fields.strip() in ("none", "") else tuple(k.strip() for k in args.usd_fields.split(",") if k.strip())
        from .recorder import Recorder, check_out_dir, frame_step

        try:
            recorder = Recorder(args.out, usd=not args.no_usd, fps=args.fps, usd_kinds=usd_kinds, usd_fields=usd_fields, frames=args.frames,
                                checkpoint_interval=args.checkpoint_interval)
        except ConfigError as e:  # name the command-line option
            msg = str(e)
            for key, opt in (("usd_kinds", "--usd-kinds"), ("usd_fields", "--usd-fields"), ("checkpoint_interval", "--checkpoint-interval"),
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

    from . import runtime
    from .simulation import Simulation
    from .solver import GuardTrip

    runtime.set_notices(not args.quiet)
    try:
        if args.restart is not None:
            sim = Simulation.restart(args.restart, device=args.device, changed_scene=args.changed_scene)
        else:
            sim = Simulation(case, device=args.device)
    except (ValueError, ConfigError, OSError) as e:
        return _fail(str(e))
    path = os.path.join(args.out, f"{case.name}.h5")
    if args.restart is not None and sim.solver.reached(sim.time, total):
        return _fail(f"--restart: the run is already at t = {sim.time:g} s, at or past --duration = {total:g} s; give a longer --duration")
    if not args.quiet:
        print(f"warpmps: {case.name} on {sim.device}: {sim.particle_count} particles, d0 = {sim.model.d0:g} m, "
              f"c = {sim.model.sound_speed:.4g} m/s, to t = {total:g} s", file=sys.stderr)
    try:
        trip = sim.run(total - sim.time, progress=not args.quiet, raise_on_trip=False, outputs=recorder)
    except (OSError, ValueError) as e:
        return _fail(f"the run stopped at t = {sim.time:g} s: {e}; {path} holds the last checkpoint", code=4)
    if isinstance(trip, GuardTrip):
        print(f"warpmps: {trip}\nwarpmps: wrote the samples up to the last good state to {path}", file=sys.stderr)
        return 3
    print(f"warpmps: {sim.steps} steps in {sim.wall_time:.1f} s; wrote {', '.join(recorder.paths)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

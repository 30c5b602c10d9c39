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
import tempfile
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import scenes
from .config import ConfigError


def _parser():
    p = argparse.ArgumentParser(prog="warpmps", description="3D MPS simulation of water and drift wood on NVIDIA Warp")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("cases", help="list the built-in cases")
    r = sub.add_parser("run", help="run a case and write DIR/CASE.h5")
    r.add_argument("case", nargs="?", default=None, help=f"a built-in case (default: {scenes.DEFAULT_CASE}, or the case of --restart)")
    r.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present, else cpu)")
    r.add_argument("--out", default="out", help="output directory (default: ./out)")
    r.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the case's)")
    r.add_argument("--d0", type=float, default=None, help="particle diameter in metres (default: the case's)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="set a scene or solver parameter (repeatable)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-usd", action="store_true", help="do not write DIR/CASE.usdc")
    r.add_argument("--fps", type=float, default=None, help="USD frame rate (default: the largest rate <= 50 that the output interval divides)")
    r.add_argument("--usd-kinds", default="fluid", metavar="K1,K2", help="particle kinds shown as USD water points (default: fluid)")
    r.add_argument("--usd-fields", default="pressure", metavar="F1,F2",
                   help="per-particle fields as USD primvars: pressure, number_density, or none (default: pressure)")
    r.add_argument("--frames", action="store_true", help="also write particle frames to DIR/CASE.frames.h5")
    r.add_argument("--restart", default=None, metavar="FILE", help="continue the run from the checkpoint in FILE (a CASE.h5)")
    r.add_argument("--checkpoint-interval", type=float, default=None, metavar="S",
                   help="rewrite DIR/CASE.h5 with a checkpoint every S simulated seconds (default: a tenth of the duration)")
    e = sub.add_parser("export-usd", help="turn the particle frames of a run into USD")
    e.add_argument("run", help="a run file CASE.h5 written with --frames")
    e.add_argument("--out", default=None, help="the USD file (default: beside the run file, CASE.usdc)")
    e.add_argument("--fps", type=float, default=None, help="frame rate (default: from the frame times)")
    e.add_argument("--usd-kinds", default="fluid", metavar="K1,K2", help="particle kinds shown as water points (default: fluid)")
    from .study import add_parser as add_study_parser

    add_study_parser(sub)  # warpmps study error-vs-runtime CASE --d0 A,B,C ... | warpmps study stability ...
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


def frame_step(output_interval, fps=None):
    """(frames per second, samples per frame): every k-th sample is a frame, k >= 1 an integer."""
    if fps is None:
        k = max(1, int(round(1.0 / (50.0 * output_interval) + 0.4999999)))
        return 1.0 / (k * output_interval), k
    if not fps > 0:
        raise ConfigError(f"--fps = {fps!r} must be > 0")
    k = 1.0 / (fps * output_interval)
    if k < 1 - 1e-9 or abs(k - round(k)) > 1e-6 * k:
        raise ConfigError(f"--fps = {fps:g}: a frame must be a whole number of output intervals ({output_interval:g} s); allowed: "
                          f"{1.0 / output_interval:g} / k for k = 1, 2, 3, ...")
    return fps, int(round(k))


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


def _fail(msg, code=2):
    print(f"warpmps: error: {msg}", file=sys.stderr)
    return code


def _check_out_dir(path):
    """The output directory must exist or be creatable, and be writable."""
    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".warpmps-write-test-"):
            pass
    except OSError as e:
        raise ConfigError(f"--out = {path!r} cannot be written ({e.strerror or e}): give a writable directory") from None


def main(argv=None):
    args = _parser().parse_args(argv)
    if args.command == "export-usd":
        return export_usd(args)
    if args.command == "study":
        from .study import main as study_main

        return study_main(args)
    if args.command == "cases":
        for name, spec in scenes.CASES.items():
            print(f"{name:14s} {spec.description}")
        return 0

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

                    case = case_from_file(f)
            except OSError as e:
                raise ConfigError(f"--restart = {args.restart!r} cannot be read ({e})") from None
            if args.case is not None and args.case != case.name:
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
            import warp as wp

            wp.init()
            if not wp.is_cuda_available():
                raise ConfigError(f"--device = {args.device!r}: no CUDA device is available here; allowed: cpu")
        _check_out_dir(args.out)
        fps, per_frame = frame_step(case.run.output_interval, args.fps)
        from .io.usd import FIELDS
        from .model import KIND_NAMES

        usd_kinds = tuple(k.strip() for k in args.usd_kinds.split(",") if k.strip())
        usd_fields = () if args.usd_fields.strip() in ("none", "") else tuple(k.strip() for k in args.usd_fields.split(",") if k.strip())
        for k in usd_kinds:
            if k not in KIND_NAMES:
                raise ConfigError(f"--usd-kinds: {k!r} is not a particle kind; allowed: {', '.join(KIND_NAMES)}")
        for k in usd_fields:
            if k not in FIELDS:
                raise ConfigError(f"--usd-fields: {k!r} is not exportable; allowed: {', '.join(FIELDS)} or none")
        if args.checkpoint_interval is not None and not (args.checkpoint_interval > 0 and math.isfinite(args.checkpoint_interval)):
            raise ConfigError(f"--checkpoint-interval = {args.checkpoint_interval!r} must be > 0 (s)")
    except ConfigError as e:
        return _fail(str(e))

    from .simulation import Simulation
    from .solver import GuardTrip

    try:
        sim = Simulation.restart(args.restart, device=args.device) if args.restart is not None else Simulation(case, device=args.device)
    except (ValueError, ConfigError, OSError) as e:
        return _fail(str(e))
    path = os.path.join(args.out, f"{case.name}.h5")
    if args.restart is not None and sim.solver.reached(sim.time, total):
        return _fail(f"--restart: the run is already at t = {sim.time:g} s, at or past --duration = {total:g} s; give a longer --duration")
    sim.attrs.update({"usd_fps": fps, "usd_frame_every": per_frame, "usd_kinds": ",".join(usd_kinds), "usd_fields": ",".join(usd_fields)})
    usd = frames = None
    try:
        if not args.no_usd:
            from .io.usd import UsdWriter

            usd = UsdWriter(os.path.join(args.out, f"{case.name}.usdc"), fps, kinds=usd_kinds, fields=usd_fields)
            if args.restart is not None:
                usd.resume(sim)
            else:
                usd.begin(sim)
                usd.write(sim)
        if args.frames:
            from .io.frames import FrameWriter

            frames = FrameWriter(os.path.join(args.out, f"{case.name}.frames.h5"))
            if args.restart is not None:
                frames.resume(sim.time)
            else:
                frames.write(sim)
        every = args.checkpoint_interval or total / 10.0
        last_checkpoint = [sim.time]
        last_frame = [sim.output_index]
        # Frames are copied from the device at the output time, then written by one background
        # thread, in order, while the next steps run: the step waits only for the copy.
        writer = ThreadPoolExecutor(max_workers=1)
        pending = []

        def settle(block=False):
            while pending and (block or pending[0].done()):
                pending.pop(0).result()  # re-raises a failed write

        def on_output(s):
            settle()
            at_output_time = abs(s.time - s.output_index * case.run.output_interval) <= 1e-9 * max(1.0, s.time)
            if at_output_time and s.output_index % per_frame == 0 and s.output_index != last_frame[0]:
                last_frame[0] = s.output_index
                if usd is not None:
                    pending.append(writer.submit(usd.write_arrays, *usd.snapshot(s)))
                if frames is not None:
                    pending.append(writer.submit(frames.write_snapshot, frames.snapshot(s)))
            if s.time >= last_checkpoint[0] + every - 1e-12:
                settle(block=True)  # the run file never points past frames that are not on disk
                s.write(path, status="running")
                last_checkpoint[0] = s.time

        if not args.quiet:
            print(f"warpmps: {case.name} on {sim.device}: {sim.particle_count} particles, d0 = {sim.model.d0:g} m, "
                  f"c = {sim.model.sound_speed:.4g} m/s, to t = {total:g} s", file=sys.stderr)
        try:
            trip = sim.run(total - sim.time, progress=not args.quiet, raise_on_trip=False, on_output=on_output)
            settle(block=True)
        finally:
            writer.shutdown(wait=True)
    except (OSError, ValueError) as e:
        return _fail(f"the run stopped at t = {sim.time:g} s: {e}; {path} holds the last checkpoint", code=4)
    finally:
        if frames is not None:
            frames.close()
    try:
        sim.write(path)
    except (OSError, ValueError) as e:
        return _fail(f"could not write {path}: {e}", code=4)
    if isinstance(trip, GuardTrip):
        print(f"warpmps: {trip}\nwarpmps: wrote the samples up to the last good state to {path}", file=sys.stderr)
        return 3
    if not args.quiet:
        print(f"warpmps: {sim.steps} steps in {sim.wall_time:.1f} s; wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``warpmps blender``: open a run's USD stage in Blender, render PNGs with Cycles, save a ``.blend``.

    warpmps blender RUN.usdc [--render PATH] [--frame F | --frames A:B[:S]] [--view side|oblique|top]
                    [--hide NAME ...] [--samples N] [--resolution WxH] [--save FILE.blend] [--blender EXE]

The work is done by ``warpmps/data/blender_open_stage.py``, a script that runs inside Blender's
Python (Blender 4.2 or later, ``blender -b``, or a Python with the ``bpy`` module); this module
validates the arguments, reads the stage's frame rate, frame range and boundary parts with ``pxr``,
finds Blender and runs the script in a subprocess. Importing it needs neither Blender nor ``bpy``.

Blender is found as: ``blender=`` (``--blender EXE``), else the environment variable
``WARPMPS_BLENDER``, else ``blender`` on PATH. A file whose name starts with ``python`` is taken as
a Python with ``bpy`` (run as ``PYTHON SCRIPT ARGS``), anything else as a Blender executable (run as
``BLENDER -b --python-exit-code 1 --python SCRIPT -- ARGS``).
"""

from __future__ import annotations

import collections
import math
import numbers
import os
import re
import shutil
import subprocess
import sys
import threading

SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "blender_open_stage.py")
ENV_VAR = "WARPMPS_BLENDER"
VIEWS = ("side", "oblique", "top")
DEFAULT_HIDE = ("wall_y_min",)
MAX_SAMPLES = 4096
MAX_RESOLUTION = 8192
INSTALL_HINT = "needs Blender 4.2 or later: put `blender` on PATH, set WARPMPS_BLENDER, or pass blender=..."
WROTE = "blender_open_stage: wrote "  # the script's line for every file written
SCRIPT_ERROR = "blender_open_stage: error: "

EXIT_OK = 0
EXIT_FAILED = 1  # Blender not found, or it failed
EXIT_INPUT = 2  # a bad argument, refused before Blender runs


class StageNotFoundError(FileNotFoundError, ValueError):
    """The USD stage does not exist (a FileNotFoundError and a ValueError)."""

    def __init__(self, path):
        super().__init__(2, "no such USD stage", path)

    def __str__(self):
        return f"usd_path: no such USD stage: {self.filename}"


# ---------------------------------------------------------------------------------------- Blender
def _command(exe, script):
    if os.path.basename(exe).lower().startswith("python"):
        return [exe, script]
    return [exe, "-b", "--python-exit-code", "1", "--python", script, "--"]


def _resolve(exe):
    """An existing executable path for exe (a path, or a name on PATH), or None."""
    exe = os.path.expanduser(os.fspath(exe))
    if os.path.isfile(exe):
        return os.path.abspath(exe)
    if os.sep not in exe:
        found = shutil.which(exe)
        if found:
            return found
    return None


def _locate(explicit=None):
    """(exe or None, what was tried). An empty explicit path (e.g. ``--blender "$UNSET"``) is
    refused, not read as "not given": it would silently pick another Blender."""
    if explicit is not None:
        if not isinstance(explicit, (str, os.PathLike)) or os.fspath(explicit).strip() == "":
            raise ValueError(f"blender = {explicit!r}: must be the path of a Blender executable (or a Python with bpy); "
                             f"leave it out to use ${ENV_VAR}, else `blender` on PATH")
        return _resolve(explicit), f"blender={os.fspath(explicit)!r} does not exist"
    env = os.environ.get(ENV_VAR, "")
    if env:
        return _resolve(env), f"{ENV_VAR}={env!r} does not exist"
    return shutil.which("blender"), "no `blender` on PATH"


def find_blender(explicit=None, script=None):
    """The command prefix that runs a script inside Blender (the script's arguments follow it), or
    None when none is found. explicit: a Blender executable or a Python with ``bpy`` (a file whose
    name starts with ``python``); None: ``$WARPMPS_BLENDER``, else ``blender`` on PATH. script:
    the script to run (default: warpmps's ``blender_open_stage.py``). Raises ValueError for an
    empty explicit path."""
    exe, _ = _locate(explicit)
    return None if exe is None else _command(exe, SCRIPT if script is None else os.fspath(script))


# ---------------------------------------------------------------------------------------- the stage
def stage_info(usd_path):
    """What a USD stage written by warpmps holds: {"fps", "start", "end", "boundary_parts",
    "bodies", "has_water"}. fps: framesPerSecond (else timeCodesPerSecond, else 24); start, end:
    the stage's time codes (integer frames; else the time samples of /World/Water's points, else 0);
    boundary_parts: the names of the geometry prims under /World/Boundary (["Boundary"] when it is
    one Points prim, as in older stages); bodies: the prim names under /World/Bodies."""
    from pxr import Usd, UsdGeom

    path = os.fspath(usd_path)
    if not os.path.isfile(path):
        raise StageNotFoundError(path)
    try:
        stage = Usd.Stage.Open(path)
    except Exception as e:  # pxr's Tf.ErrorException
        raise ValueError(f"usd_path: {path} is not a USD stage Blender can read ({str(e).strip().splitlines()[-1] if str(e).strip() else e})") from e
    if stage is None:
        raise ValueError(f"usd_path: {path} is not a USD stage")
    layer = stage.GetRootLayer()
    if layer.HasFramesPerSecond():
        fps = float(layer.framesPerSecond)
    elif layer.HasTimeCodesPerSecond():
        fps = float(layer.timeCodesPerSecond)
    else:
        fps = 24.0
    water = stage.GetPrimAtPath("/World/Water")
    if stage.HasAuthoredTimeCodeRange():
        start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
    else:
        times = []
        if water and water.IsA(UsdGeom.PointBased):
            times = UsdGeom.PointBased(water).GetPointsAttr().GetTimeSamples()
        start, end = (times[0], times[-1]) if times else (0.0, 0.0)
    parts = []
    boundary = stage.GetPrimAtPath("/World/Boundary")
    if boundary:
        if boundary.IsA(UsdGeom.Gprim):
            parts.append(boundary.GetName())
        for child in boundary.GetChildren():
            if child.IsA(UsdGeom.Gprim) or any(p.IsA(UsdGeom.Gprim) for p in Usd.PrimRange(child)):
                parts.append(child.GetName())
    bodies_prim = stage.GetPrimAtPath("/World/Bodies")
    bodies = [c.GetName() for c in bodies_prim.GetChildren()] if bodies_prim else []
    return {"fps": fps, "start": int(math.floor(start + 1e-9)), "end": int(math.ceil(end - 1e-9)),
            "boundary_parts": parts, "bodies": bodies, "has_water": bool(water)}


# ---------------------------------------------------------------------------------------- arguments
def _is_int(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _check_view(view):
    if view not in VIEWS:
        raise ValueError(f"view = {view!r}: allowed {', '.join(VIEWS)}")
    return view


def _check_samples(samples):
    if not _is_int(samples) or not 1 <= samples <= MAX_SAMPLES:
        raise ValueError(f"samples = {samples!r}: must be an integer 1..{MAX_SAMPLES}")
    return int(samples)


def _check_resolution(resolution):
    value = resolution
    if isinstance(value, str):
        m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
        if not m:
            raise ValueError(f"resolution = {resolution!r}: must be WxH (e.g. 960x540) or (width, height)")
        value = (int(m.group(1)), int(m.group(2)))
    try:
        w, h = value
    except (TypeError, ValueError):
        raise ValueError(f"resolution = {resolution!r}: must be (width, height) or 'WxH'") from None
    if not (_is_int(w) and _is_int(h) and 1 <= w <= MAX_RESOLUTION and 1 <= h <= MAX_RESOLUTION):
        raise ValueError(f"resolution = {resolution!r}: width and height must be integers 1..{MAX_RESOLUTION}")
    return int(w), int(h)


def _parse_frames(frames):
    """'A:B[:STEP]' or (A, B[, STEP]) -> (A, B, STEP)."""
    if isinstance(frames, str):
        try:
            vals = [int(p) for p in frames.split(":")]
        except ValueError:
            vals = []
    else:
        try:
            vals = list(frames)
        except TypeError:
            vals = []
        if not all(_is_int(v) for v in vals):
            vals = []
    if len(vals) not in (2, 3):
        raise ValueError(f"frames = {frames!r}: must be 'A:B' or 'A:B:STEP' (integers)")
    a, b = int(vals[0]), int(vals[1])
    step = int(vals[2]) if len(vals) == 3 else 1
    if a > b:
        raise ValueError(f"frames = {frames!r}: needs A <= B")
    if step < 1:
        raise ValueError(f"frames = {frames!r}: STEP must be >= 1")
    return a, b, step


def has_frame_placeholder(path):
    return "#" in path or re.search(r"\{frame(:[^}]*)?\}", path) is not None


NON_INTEGER_TYPES = "ceEfFgG%"
"""Format types an int accepts but that do not write it as an integer (``{frame:.2f}`` writes 1.00,
``{frame:c}`` a control character); a precision without one is refused by format() itself."""


def check_frame_fields(name, path):
    """Refuses a ``{frame:SPEC}`` in path whose SPEC does not write the frame number as an integer
    (e.g. ``{frame:zz}``, ``{frame:.2f}``), before Blender starts: the render would fail or misname
    its files only after loading the stage."""
    for spec in re.findall(r"\{frame:([^}]*)\}", os.fspath(path)):
        why = ""
        try:
            format(1, spec)
        except (ValueError, TypeError) as e:
            why = f" ({e})"
        if why or spec[-1:] in tuple(NON_INTEGER_TYPES):
            raise ValueError(f"{name} = {os.fspath(path)!r}: '{{frame:{spec}}}' is not an integer format{why}; "
                             "use e.g. '{frame}', '{frame:04d}' or a run of '#'")


def _check_hide(hide, parts):
    """-> the names to hide ([] for none). An unknown name is refused, listing the known parts; the
    default (wall_y_min) is dropped quietly from a stage that has no such part."""
    if hide is None:
        return []
    names = [hide] if isinstance(hide, str) else list(hide)
    if not all(isinstance(n, str) for n in names):
        raise ValueError(f"hide = {hide!r}: must be boundary part names (strings) or 'none'")
    if any(n.lower() == "none" for n in names):
        if len(names) > 1:
            raise ValueError(f"hide = {hide!r}: 'none' cannot be combined with part names")
        return []
    if tuple(names) == DEFAULT_HIDE:
        return [n for n in names if n in parts]
    known = ", ".join(parts) if parts else "(the stage has no boundary parts)"
    for n in names:
        if n not in parts:
            raise ValueError(f"hide = {n!r} is not a boundary part of the stage; known parts: {known}, or 'none'")
    return names


def _output_path(name, path, ext):
    path = os.path.abspath(os.path.expanduser(os.fspath(path)))
    if not path.lower().endswith(ext):
        raise ValueError(f"{name} = {path!r}: must end in {ext}")
    if os.path.isdir(path):
        raise ValueError(f"{name} = {path!r} is a folder")
    parent = os.path.dirname(path)
    if os.path.exists(parent) and not os.path.isdir(parent):
        raise ValueError(f"{name} = {path!r}: {parent} is not a folder")
    return path


# ---------------------------------------------------------------------------------------- running
def open_in_blender(usd_path, render=None, frame=None, frames=None, view="oblique", hide=DEFAULT_HIDE, samples=16,
                    resolution=(960, 540), save=None, blender=None, timeout=None, on_file=None):
    """Open the USD stage in Blender (in the background): water coloured by its ``displayColor``,
    boundary parts in ``hide`` hidden, a sun, a background and a camera framing the scene.

    render: a PNG path: render ``frame`` (default: the last) with Cycles on the CPU, or every frame
    of ``frames`` ('A:B[:STEP]'; the path needs a ``#`` run or ``{frame}``). view: side, oblique or
    top. hide: boundary part names (default: wall_y_min, the side wall between an oblique or side
    camera and the water), or 'none' / None. samples: Cycles samples 1..4096. resolution: (width,
    height) or 'WxH'. save: a .blend path; when neither render nor save is given, the scene is
    saved beside the stage as RUN.blend. blender: the Blender executable (or a Python with bpy);
    default ``$WARPMPS_BLENDER``, else ``blender`` on PATH. timeout: seconds (None: no limit).
    on_file: called with each file's path as soon as it is written.

    Returns the paths written. Raises ValueError (StageNotFoundError for a missing stage) naming
    the parameter for a bad argument, RuntimeError when no Blender is found or Blender fails."""
    view = _check_view(view)
    samples = _check_samples(samples)
    resolution = _check_resolution(resolution)
    if timeout is not None and not (isinstance(timeout, (int, float)) and not isinstance(timeout, bool) and timeout > 0):
        raise ValueError(f"timeout = {timeout!r}: must be > 0 seconds or None")
    if frame is not None and frames is not None:
        raise ValueError("frame and frames: give one of them")
    if (frame is not None or frames is not None) and render is None:
        raise ValueError("frame / frames need render= (the PNG path)")
    if frame is not None and not _is_int(frame):
        raise ValueError(f"frame = {frame!r}: must be an integer frame number")
    frame_range = None if frames is None else _parse_frames(frames)
    stage = os.path.abspath(os.fspath(usd_path))
    if not os.path.isfile(stage):
        raise StageNotFoundError(stage)
    info = stage_info(stage)
    start, end = info["start"], info["end"]
    if frame is not None and not start <= frame <= end:
        raise ValueError(f"frame = {frame}: must be within the stage's frames {start}..{end}")
    if frame_range is not None and not (start <= frame_range[0] and frame_range[1] <= end):
        raise ValueError(f"frames = {frames!r}: A:B must be within the stage's frames {start}..{end}")
    hidden = _check_hide(hide, info["boundary_parts"])
    if render is not None:
        render = _output_path("render", render, ".png")
        check_frame_fields("render", render)  # the whole path: the Blender side substitutes over all of it
        if frame_range is not None and not has_frame_placeholder(os.path.basename(render)):
            raise ValueError(f"render = {render!r}: frames needs a '#' or '{{frame}}' in the file name")
    if save is not None:
        save = _output_path("save", save, ".blend")
    if render is None and save is None:
        save = os.path.splitext(stage)[0] + ".blend"

    exe, tried = _locate(blender)  # an empty blender= is refused here, before Blender is looked for
    if exe is None:
        raise RuntimeError(f"no Blender found ({tried}); warpmps blender {INSTALL_HINT}")
    for path in (render, save):
        if path is not None:
            os.makedirs(os.path.dirname(path), exist_ok=True)

    args = [stage, "--fps", repr(float(info["fps"])), "--view", view, "--samples", str(samples),
            "--resolution", f"{resolution[0]}x{resolution[1]}"]
    for name in hidden or ["none"]:
        args += ["--hide", name]
    if render is not None:
        args += ["--render", render]
        if frame is not None:
            args += ["--frame", str(int(frame))]
        if frame_range is not None:
            args += ["--frames", "{}:{}:{}".format(*frame_range)]
    if save is not None:
        args += ["--save", save]
    return _run(_command(exe, SCRIPT) + args, timeout, on_file)


def _run(cmd, timeout, on_file):
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                                text=True, errors="replace", bufsize=1)
    except OSError as e:
        raise RuntimeError(f"could not start Blender ({cmd[0]}): {e.strerror or e}; warpmps blender {INSTALL_HINT}") from e
    err_tail = collections.deque(maxlen=40)
    out_tail = collections.deque(maxlen=40)
    reader = threading.Thread(target=lambda: err_tail.extend(proc.stderr), daemon=True)
    reader.start()
    timed_out = threading.Event()

    def kill():
        timed_out.set()
        proc.kill()

    timer = threading.Timer(timeout, kill) if timeout is not None else None
    if timer is not None:
        timer.start()
    written = []
    try:
        for line in proc.stdout:
            line = line.rstrip("\n")
            if line.startswith(WROTE):
                path = line[len(WROTE):].strip()
                written.append(path)
                if on_file is not None:
                    on_file(path)
            elif line.strip() and not line.startswith("Fra:"):
                out_tail.append(line)
        rc = proc.wait()
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    finally:
        if timer is not None:
            timer.cancel()
        reader.join(timeout=5)
    if timed_out.is_set():
        raise RuntimeError(f"Blender did not finish within {timeout:g} s (killed); files written before: {len(written)}")
    if rc != 0:
        err = [ln.rstrip("\n") for ln in err_tail if ln.strip()]
        mine = [ln for ln in err if ln.startswith(SCRIPT_ERROR)]
        if mine:
            detail = mine[-1][len(SCRIPT_ERROR):]
        else:
            tail = err[-12:] or [ln for ln in out_tail][-12:]
            detail = "\n".join(tail) if tail else "(no output)"
        if "No module named 'bpy'" in detail:
            detail += f" ({cmd[0]} is a Python without the bpy module; warpmps blender {INSTALL_HINT})"
        raise RuntimeError(f"Blender failed (exit status {rc}): {detail}")
    return written


# ---------------------------------------------------------------------------------------- CLI
def add_parser(subparsers, parents=()):
    """Add ``blender`` to the CLI's subparsers."""
    b = subparsers.add_parser("blender", parents=list(parents),
                              help="open a run's USD stage in Blender: render PNGs with Cycles, save a .blend",
                              description="Open RUN.usdc in Blender (in the background): water coloured by displayColor, "
                                          "a camera framing the scene, optionally rendered with Cycles on the CPU. "
                                          "Without --render or --save, the scene is saved beside the stage as RUN.blend.")
    b.add_argument("stage", metavar="RUN.usdc", help="the USD stage of a run")
    b.add_argument("--render", default=None, metavar="PATH",
                   help="render a PNG (with --frames: PATH needs '#' or '{frame}', one PNG per frame)")
    g = b.add_mutually_exclusive_group()
    g.add_argument("--frame", type=int, default=None, metavar="F", help="the frame to render (default: the last)")
    g.add_argument("--frames", default=None, metavar="A:B[:S]", help="render every S-th frame from A to B")
    b.add_argument("--view", default="oblique", choices=VIEWS, help="camera: side (along +y), oblique (default) or top")
    b.add_argument("--hide", action="append", default=None, metavar="NAME",
                   help="hide this boundary part (repeatable; 'none': hide nothing; default: wall_y_min)")
    b.add_argument("--samples", type=int, default=16, metavar="N", help=f"Cycles samples 1..{MAX_SAMPLES} (default: 16)")
    b.add_argument("--resolution", default="960x540", metavar="WxH", help="image size (default: 960x540)")
    b.add_argument("--save", default=None, metavar="FILE.blend", help="save the scene as a .blend file")
    b.add_argument("--blender", default=None, metavar="EXE",
                   help=f"the Blender executable, or a Python with bpy (default: ${ENV_VAR}, else blender on PATH)")
    return b


def main(args):
    """Run ``warpmps blender ...`` from parsed arguments; returns the exit status."""
    hide = DEFAULT_HIDE if args.hide is None else tuple(args.hide)
    try:
        open_in_blender(args.stage, render=args.render, frame=args.frame, frames=args.frames, view=args.view, hide=hide,
                        samples=args.samples, resolution=args.resolution, save=args.save, blender=args.blender,
                        on_file=lambda p: print(p, flush=True))
    except ValueError as e:
        return _fail(_cli_words(str(e)), EXIT_INPUT)
    except RuntimeError as e:
        return _fail(str(e), EXIT_FAILED)
    return EXIT_OK


_OPTIONS = {"view": "--view", "samples": "--samples", "resolution": "--resolution", "frame": "--frame", "frames": "--frames",
            "hide": "--hide", "render": "--render", "save": "--save", "blender": "--blender", "usd_path": ""}


def _cli_words(msg):
    """'samples = 0: ...' -> '--samples 0: ...' (the option the user typed)."""
    m = re.match(r"(\w+)( = |: )", msg)
    if m and m.group(1) in _OPTIONS:
        opt = _OPTIONS[m.group(1)]
        if not opt:
            return msg[m.end():]
        return opt + (" " if m.group(2) == " = " else ": ") + msg[m.end():]
    return msg


def _fail(msg, code):
    lines = msg.strip().splitlines() or ["failed"]
    text = lines[0] if len(lines) == 1 else lines[0] + " " + " | ".join(ln.strip() for ln in lines[1:] if ln.strip())
    print(f"warpmps: error: {text}", file=sys.stderr)
    return code

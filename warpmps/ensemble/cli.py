"""``warpmps sweep``: an ensemble of runs from the command line.

    warpmps sweep CASE --seeds N [--seed0 S] [--set NAME=V1,V2,... ...] [--duration T] [--out DIR]
                  [--device cpu|cuda] [--scheduler auto|local|serial|ADDRESS] [--workers N] [--hold-time S]
                  [--plot] [--quiet]

``--set NAME=V1,V2`` sweeps NAME over the values (one value: the same for every member); each value
is parsed by the parameter's type (``none`` for an optional one). A parameter whose values are
themselves comma-separated (``gravity``) takes ``;`` between values:
``--set "gravity=0,0,-9.81;0,0,-9.0"``. At the end the blocking probabilities (bridge cases) are
printed, one line per point of the swept parameters. Starting the same command again continues a
sweep that was stopped: only the members without a summary run.

``add_parser(subparsers, parents)`` adds the subcommand to the CLI's parser; ``main(args)`` runs it
from the parsed arguments and returns the exit status (0, 2 for bad input, 1 when some members
failed, 5 when another process uses the folder, 130 on Ctrl-C).
"""

from __future__ import annotations

import sys
import time
import types
import typing
import warnings

from ..config import ConfigError

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_BUSY, EXIT_SIGINT = 0, 1, 2, 5, 130


def add_parser(subparsers, parents=()):
    """Add ``sweep`` to the CLI's subparsers; returns its parser."""
    s = subparsers.add_parser("sweep", parents=list(parents), help="an ensemble: seeds x a parameter grid, serially or on Dask; "
                              "DIR/sweep.h5, DIR/sweep.csv and the blocking probabilities")
    s.add_argument("case", help="a built-in case or a scene file (path/to/scene.py)")
    s.add_argument("--seeds", type=int, default=1, metavar="N", help="seeds per grid point: seed0, ..., seed0 + N - 1 (default 1)")
    s.add_argument("--seed0", type=int, default=0, metavar="S", help="the first seed (default 0)")
    s.add_argument("--set", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="sweep a parameter over values (repeatable; one value: fixed for every member; ';' between values of a "
                        "comma-separated parameter such as gravity)")
    s.add_argument("--duration", type=float, default=None, metavar="T", help="model seconds per member (default: the case's)")
    s.add_argument("--out", default="out/sweep", metavar="DIR", help="the sweep's folder (default: ./out/sweep)")
    s.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present, else cpu)")
    s.add_argument("--scheduler", default="auto", metavar="auto|local|serial|ADDRESS",
                   help="where the members run: 'local' (Dask tasks on a cluster of worker processes here: one per GPU on CUDA, "
                        "else one per CPU core), 'serial' (one after another in this process), a Dask scheduler address "
                        "(tcp://host:8786), or 'auto' (the default: local when Dask is installed and the cluster would have "
                        "2 or more workers, else serial)")
    s.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes of --scheduler local or auto (default: one per GPU on CUDA, else the CPU cores)")
    s.add_argument("--batch", default="auto", metavar="N|auto",
                   help="members of one parameter point advanced together on one device (warpmps.batch): N, or auto (default: as many "
                        "as the GPU memory holds; 1 on the CPU, where a batch shares no work)")
    s.add_argument("--hold-time", type=float, default=1.0, metavar="S",
                   help="model seconds a log must stay held at the deck for the bridge to count as blocked (default 1)")
    s.add_argument("--plot", action="store_true", help="also draw DIR/sweep_probability_<param>.png and sweep_rise_<param>.png")
    s.add_argument("--quiet", action="store_true", help="no progress line")
    return s


def _fail(msg, code=EXIT_INPUT):
    print(f"warpmps: error: {msg}", file=sys.stderr)
    return code


def _is_tuple_type(ann):
    ann = ann if not isinstance(ann, str) else eval(ann, vars(typing))  # noqa: S307  (as warpmps.config.parse_value)
    if ann is tuple or typing.get_origin(ann) is tuple:
        return True
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        return any(_is_tuple_type(a) for a in typing.get_args(ann) if a is not type(None))
    return False


def parse_grid(items, case):
    """``--set NAME=V1,V2`` items -> {name: [values]}, each parsed by the parameter's type."""
    from ..config import parse_value
    from ..scenes import allowed_keys

    types = {k: t for group in allowed_keys(case).values() for k, t in group.items()}
    grid = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r} must be NAME=V1,V2,...")
        name, text = (s.strip() for s in item.split("=", 1))
        if name in grid:
            raise ConfigError(f"--set {name} is given twice: give its values once, NAME=V1,V2,...")
        from .sweep import check_grid_name

        check_grid_name(name, types, case, f"--set {name}")
        sep = ";" if _is_tuple_type(types[name]) or ";" in text else ","
        parts = [p.strip() for p in text.split(sep)]
        if not text.strip() or any(p == "" for p in parts):
            raise ConfigError(f"--set {name}={text}: give values separated by '{sep}', none empty")
        grid[name] = [parse_value(name, p, types[name]) for p in parts]
    return grid


def main(args) -> int:
    """Run ``warpmps sweep`` from parsed arguments; returns the exit status."""
    from ..recorder import FolderBusy
    from .sweep import ClusterError, Sweep, SweepError, format_probabilities, plan, probabilities

    t0 = time.perf_counter()
    try:
        from ..scenes import make_case

        grid = parse_grid(args.set, args.case)
        duration = args.duration
        if duration is None:
            duration = make_case(args.case, {k: v[0] for k, v in grid.items()}).run.duration
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            members = plan(args.case, seeds=args.seeds, grid=grid, seed0=args.seed0)
        for w in said:
            print(f"warpmps: warning: {w.message}", file=sys.stderr)
        sweep = Sweep(args.case, members, duration, args.out, device=args.device, scheduler=None if args.scheduler == "serial" else args.scheduler,
                      workers=args.workers, progress=not args.quiet, hold_time=args.hold_time,
                      batch=args.batch if args.batch == "auto" else _int_option("--batch", args.batch))
    except (ConfigError, ValueError) as e:
        return _fail(_options(str(e)))
    print(f"warpmps: sweep of {args.case}: {len(members)} members ({args.seeds} seed{'s' if args.seeds != 1 else ''} x "
          f"{len(members) // max(1, len(sweep.seeds()))} grid points), {duration:g} s each, "
          f"on {sweep.engine}{_batch_text(sweep.batch)}, into {args.out}", file=sys.stderr)
    code = EXIT_OK
    from .. import runtime

    notices = runtime.notices()
    runtime.set_notices(not args.quiet)  # "compiling the kernels" (this process's; Dask workers say it themselves)
    try:
        tab = sweep.run()
    except FolderBusy as e:
        return _fail(_options(str(e)), EXIT_BUSY)
    except ClusterError as e:
        return _fail(str(e), EXIT_FAILED)
    except ImportError as e:
        return _fail(str(e))
    except ConfigError as e:
        return _fail(_options(str(e)))
    except SweepError as e:
        print(f"warpmps: error: {e}", file=sys.stderr)
        from .sweep import table

        tab = table(args.out)
        code = EXIT_FAILED
    except KeyboardInterrupt:
        print(f"warpmps: interrupted: {len(sweep.summaries)} of {len(members)} members are done in {args.out}; run the same command "
              "again to continue with the others", file=sys.stderr)
        return EXIT_SIGINT
    finally:
        runtime.set_notices(notices)
    tripped = int(sum(1 for s in tab.get("status", []) if str(s) != "ok"))
    print(f"warpmps: {len(tab.get('index', []))} of {len(members)} members done ({len(sweep.ran)} ran now"
          + (f", {tripped} stopped by the guard" if tripped else "") + f") in {time.perf_counter() - t0:.1f} s; "
          f"wrote {args.out}/sweep.h5 and {args.out}/sweep.csv", file=sys.stderr)
    if "blocked" in tab:
        rows = probabilities(tab)
        print(f"blocked: a log held at the deck for >= {sweep.hold_time:g} s of model time; backwater rise in m")
        print(format_probabilities(rows), end="")
        if args.plot:
            try:
                from .plots import sweep_figures

                paths = sweep_figures(args.out)
            except ValueError as e:
                print(f"warpmps: no figures: {e}", file=sys.stderr)
            else:
                if paths:
                    print(f"warpmps: wrote {', '.join(paths)}", file=sys.stderr)
    elif args.plot:
        print("warpmps: no figures: they show blocking, for bridge cases", file=sys.stderr)
    return code


def _options(msg):
    """A message about an argument, named as its command-line option."""
    for key, opt in (("seeds", "--seeds"), ("seed0", "--seed0"), ("duration", "--duration"), ("hold_time", "--hold-time"),
                     ("workers", "--workers"), ("scheduler", "--scheduler"), ("device", "--device"), ("out_dir", "--out"),
                     ("batch", "--batch")):
        if msg.startswith(key + " ") or msg.startswith(key + ":"):
            return opt + msg[len(key):]
    return msg


def _batch_text(batch):
    """The banner's words for the batch size: none for one member at a time."""
    if batch == 1:
        return ""
    if batch == "auto":  # sized on each worker's device when its members start
        return ", in batches as large as each device's memory holds"
    return f", in batches of {batch} members"


def _int_option(flag, text):
    """An integer option's value, or a ConfigError naming the flag."""
    try:
        return int(text)
    except ValueError:
        raise ConfigError(f"{flag} = {text!r}: allowed an integer >= 1 or auto") from None

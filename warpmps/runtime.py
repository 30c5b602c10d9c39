"""Warp's runtime, started quietly, and the kernels compiled once with a word to the user.

Warp prints a banner, a line per kernel module it loads and, on a machine without an NVIDIA
driver, a CUDA warning from its native library. warpmps silences all three unless asked to be
verbose (``warpmps --verbose ...``, ``WARPMPS_VERBOSE=1`` or :func:`set_verbose`), and says
itself, in one line, when the kernels a step needs are being compiled into Warp's cache (the
first run on a machine, or after an upgrade) and how long that took (:func:`load_kernels`, called
by ``Solver.load_modules`` with the modules of the step's stages).

A Warp log level set by the user before warpmps starts Warp is left as it is.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time

_verbose = None  # None: from WARPMPS_VERBOSE
_notices = True
_loaded = set()  # (device, module name) pairs loaded
_CUDA_DRIVER_WARNING = "Could not find or load the NVIDIA CUDA driver"


def verbose() -> bool:
    """Whether Warp's own output is shown (``--verbose`` or ``WARPMPS_VERBOSE=1``)."""
    if _verbose is not None:
        return _verbose
    return os.environ.get("WARPMPS_VERBOSE", "").strip().lower() in ("1", "true", "yes", "on")


def set_verbose(flag: bool):
    """Show (True) or silence (False) Warp's banner, module lines and CUDA warning."""
    global _verbose
    _verbose = bool(flag)


def set_notices(flag: bool):
    """Whether warpmps says when it compiles kernels (the CLI's ``--quiet`` turns this off)."""
    global _notices
    _notices = bool(flag)


def notices() -> bool:
    """Whether warpmps says when it compiles kernels (see :func:`set_notices`)."""
    return _notices


def _notice(text):
    if _notices:
        print(f"warpmps: {text}", file=sys.stderr, flush=True)


def init():
    """Start Warp once (idempotent): quiet unless verbose."""
    import warp as wp

    if verbose():
        wp.init()
        return wp
    if wp.config.log_level == wp.LOG_INFO:  # Warp's default: the user has not chosen
        wp.config.log_level = wp.LOG_WARNING
    with _native_stderr_filtered():
        wp.init()
    return wp


class _native_stderr_filtered:
    """Capture what native code writes to file descriptor 2 (Warp's CUDA-driver warning is an
    fprintf there) and pass on every line except that warning."""

    def __enter__(self):
        try:
            sys.stderr.flush()
        except (AttributeError, ValueError):
            pass
        try:
            self._saved = os.dup(2)
        except OSError:  # no descriptor 2 (some embedded interpreters): nothing to filter
            self._saved = None
            return self
        self._tmp = tempfile.TemporaryFile()
        os.dup2(self._tmp.fileno(), 2)
        return self

    def __exit__(self, *exc):
        if self._saved is None:
            return False
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._tmp.seek(0)
        text = self._tmp.read().decode("utf-8", errors="replace")
        self._tmp.close()
        rest = [line for line in text.splitlines() if _CUDA_DRIVER_WARNING not in line]
        if rest:
            print("\n".join(rest), file=sys.stderr, flush=True)
        return False


def warp_modules(modules) -> list:
    """The Warp modules of the Python modules ``modules``: each one's own, and those of its kernels
    made with ``module="unique"`` (the pair passes of kernels/pair_loop.py, one Warp module each,
    which would otherwise compile one after another at the first step). A module without kernels
    is left out: Warp would still compile it, for nothing (0.1-0.3 s each on a 2-core CPU; seven
    of the bridge step's 30)."""
    wp = init()
    out = {}
    for m in modules:
        own = wp.get_module(m.__name__)
        out[id(own)] = own
        for v in vars(m).values():
            if isinstance(v, wp.Kernel) and v.module is not own:
                out[id(v.module)] = v.module
    return [m for m in out.values() if m.kernels]


def loaded_modules(device) -> list:
    """Names of the Python modules whose kernels :func:`load_kernels` has loaded for ``device``."""
    return sorted(name for dev, name in _loaded if dev == str(device))


def load_kernels(device, modules):
    """Load (and on a cold cache compile) the kernel modules ``modules`` (Python modules holding
    Warp kernels) for ``device``, in parallel. On a warm cache this takes milliseconds; when it
    takes longer than half a second, one line says the kernels are compiling and one how long it
    took. Returns the seconds spent."""
    wp = init()
    key = str(device)
    todo = [m for m in dict.fromkeys(modules) if (key, m.__name__) not in _loaded]
    if not todo:
        return 0.0
    mods = warp_modules(todo)
    t0 = time.perf_counter()
    said = threading.Event()

    def announce():
        said.set()
        where = getattr(wp.config, "kernel_cache_dir", None)
        _notice(f"compiling {len(mods)} Warp kernel modules for {key} (once per machine and Warp version; cached in {where}) ...")

    timer = threading.Timer(0.5, announce)
    timer.daemon = True
    timer.start()
    try:
        wp.force_load(device=device, modules=mods, max_workers=max(1, min(8, os.cpu_count() or 1)))
    finally:
        timer.cancel()
    elapsed = time.perf_counter() - t0
    if said.is_set():
        _notice(f"compiled the kernels in {elapsed:.1f} s")
    _loaded.update((key, m.__name__) for m in todo)
    return elapsed

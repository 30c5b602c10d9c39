"""What a CUDA graph capture forbids, checked on the CPU.

On CUDA the solver captures its step into graphs (``Solver._graph``), which fails, or replays wrong,
if the step allocates device memory, copies an array to the host or synchronises. CI has no GPU, so
:func:`guard_steps` wraps a solver's ``step`` and, while a step runs, records every Python-side
allocation through Warp's CPU allocators, every ``array.numpy()`` / ``array.list()`` and every
``wp.synchronize*`` call, with the line of warpmps code that made it. What Warp's native code does
inside a launch (a hash-grid build) is not seen: the CUDA test of the graph covers that.
"""

from __future__ import annotations

import contextlib
import traceback

import warp as wp
from warp._src import context as _context
from warp._src import types as _types


def _caller():
    """The innermost warpmps frame of the current stack, as 'file:line function'."""
    for frame in reversed(traceback.extract_stack()[:-2]):
        if "/warpmps/" in frame.filename.replace("\\", "/"):
            return f"{frame.filename.rsplit('/warpmps/', 1)[-1]}:{frame.lineno} {frame.name}"
    return "outside warpmps"


@contextlib.contextmanager
def guard_steps(solver):
    """Within the block, every ``solver.step()`` records what it would break in a graph capture.
    Yields the list of records ('what: where'); empty when the step is capture-safe."""
    found = []
    active = [False]

    def watch(owner, name, what):
        real = getattr(owner, name)

        def wrapped(*args, **kwargs):
            if active[0]:
                found.append(f"{what}: {_caller()}")
            return real(*args, **kwargs)

        return owner, name, real, wrapped

    patches = [
        watch(_context.CpuDefaultAllocator, "allocate", "allocation"),
        watch(_context.CpuPinnedAllocator, "allocate", "pinned allocation"),
        watch(_types.array, "numpy", "copy to the host (.numpy())"),
        watch(_types.array, "list", "copy to the host (.list())"),
        watch(wp, "synchronize", "wp.synchronize"),
        watch(wp, "synchronize_device", "wp.synchronize_device"),
        watch(wp, "synchronize_stream", "wp.synchronize_stream"),
    ]
    real_step = solver.step

    def step():
        active[0] = True
        try:
            real_step()
        finally:
            active[0] = False

    for owner, name, _, wrapped in patches:
        setattr(owner, name, wrapped)
    solver.step = step
    try:
        yield found
    finally:
        del solver.step
        for owner, name, real, _ in patches:
            setattr(owner, name, real)

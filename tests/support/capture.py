"""What a CUDA graph capture forbids, checked on the CPU.

On CUDA the solver captures its step into graphs (``Solver._graph``), which fails, or replays wrong,
if the step allocates device memory, copies an array to the host or synchronises. CI has no GPU, so
:func:`guard_steps` wraps a solver's ``step`` and, while a step runs, records every Python-side
allocation through Warp's CPU allocators, every array made from host data (on CUDA a copy from
the host), every ``array.numpy()`` / ``array.list()``, every new ``wp.HashGrid`` and every
``wp.synchronize*`` call, with the line of warpmps code that made it. What Warp's native code does
inside a launch (a hash-grid build) is not seen: the CUDA test of the graph covers that.
"""

from __future__ import annotations

import contextlib
import os
import traceback
from unittest import mock

import warp as wp
from warp._src import context as _context
from warp._src import types as _types

import warpmps

_PACKAGE = os.path.dirname(os.path.abspath(warpmps.__file__)) + os.sep


def _caller():
    """The innermost warpmps frame of the current stack, as 'file:line function'."""
    for frame in reversed(traceback.extract_stack()[:-2]):
        path = os.path.abspath(frame.filename)
        if path.startswith(_PACKAGE):
            return f"{path[len(_PACKAGE):]}:{frame.lineno} {frame.name}"
    return "outside warpmps"


# (owner, attribute, what it is in a capture)
WATCHED = (
    (_context.CpuDefaultAllocator, "allocate", "allocation"),
    (_context.CpuPinnedAllocator, "allocate", "pinned allocation"),
    (_types.array, "_init_from_data", "array from host data (a host-to-device copy on CUDA)"),
    (_types.array, "numpy", "copy to the host (.numpy())"),
    (_types.array, "list", "copy to the host (.list())"),
    (wp.HashGrid, "__init__", "hash grid created"),
    (wp, "synchronize", "wp.synchronize"),
    (wp, "synchronize_device", "wp.synchronize_device"),
    (wp, "synchronize_stream", "wp.synchronize_stream"),
)


@contextlib.contextmanager
def guard_steps(solver):
    """Within the block, every ``solver.step()`` records what it would break in a graph capture.
    Yields the list of records ('what: where'); empty when the step is capture-safe. Every patch
    (the solver's ``step`` included) is undone on leaving, also on an exception, and guards nest."""
    found = []
    active = [0]

    def wrap(real, what):
        def wrapped(*args, **kwargs):
            if active[0]:
                found.append(f"{what}: {_caller()}")
            return real(*args, **kwargs)

        return wrapped

    real_step = solver.step

    def step():
        active[0] += 1
        try:
            real_step()
        finally:
            active[0] -= 1

    with contextlib.ExitStack() as stack:
        for owner, name, what in WATCHED:
            stack.enter_context(mock.patch.object(owner, name, wrap(getattr(owner, name), what)))
        stack.enter_context(mock.patch.object(solver, "step", step))
        yield found

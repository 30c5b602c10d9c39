"""Size estimates made before anything large is allocated.

A scene's lattices are counted before NumPy builds them, and its particle arrays before Warp
allocates them; a scene that cannot fit is refused with the estimate and the largest d0 that
would fit (the particle count goes as d0^-3), instead of failing minutes later inside NumPy or
Warp. The figures per particle are measured (docs/performance.md: 455-489 B per particle on the
GPU with the default 64-slot neighbour list).
"""

from __future__ import annotations

import math
import os

from .config import ConfigError

HOST_BYTES_PER_LATTICE_POINT = 120
"""Host memory while a scene is built, per lattice point (float64 positions, their meshgrid
copies, masks and classification)."""

DEVICE_BASE_BYTES_PER_PARTICLE = 228
"""Device memory per particle slot without the neighbour list, at the default settings: the
particle record (36 B) and state (32 B), the step buffers (108 B: accelerations, the predicted
state before and after collisions, x*, u*, n*, p, x(t+dt), u(t+dt), the escape flag;
warpmps/buffers.py), the hash grid (about 16 B) and the reordering scratch (36 B)."""

USABLE_FRACTION = 0.85
"""Of the memory available, what a run may plan to use."""


def human_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB", "EB"):
        if abs(n) < 1000 or unit == "EB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} EB"


def host_available() -> int:
    """Host memory available now (bytes): MemAvailable from /proc/meminfo, else physical pages."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 62  # unknown: do not refuse


def device_bytes_per_particle(neighbor_list_size: int = 64) -> int:
    """Device bytes per particle slot: the base arrays and the neighbour list (int32 slots, a
    count and the build positions)."""
    return DEVICE_BASE_BYTES_PER_PARTICLE + 4 * int(neighbor_list_size) + 16


SUGGESTION_MARGIN = 1.25
"""The d0 suggested is the power-law estimate times this: the walls, dummies and fixed layers of a
scene do not grow as its water does (d0^-2 against d0^-3), so the plain estimate falls short
(measured: dam_break_small, dam_break and dam_break_3d at the plain estimate still needed 8-28 %
more than was free; with the margin they fit)."""


def largest_d0(d0: float, need: float, available: float, dims: int = 3) -> float:
    """A d0 at which ``need`` (which goes about as d0^-dims) fits ``available``, with a margin."""
    return SUGGESTION_MARGIN * d0 * (need / max(available, 1.0)) ** (1.0 / max(dims, 1))


def lattice_dims(counts) -> int:
    """Over how many axes a lattice grows when d0 shrinks: axes of few cells are layers of a fixed
    count (a quasi-2D slab, wall layers), so the count goes as d0^-dims over the others."""
    return max(1, sum(1 for c in counts if not math.isfinite(float(c)) or float(c) >= 16))


def check_lattice(counts, d0: float, what: str = "the scene", sizes: str | None = None, smallest: float | None = None):
    """Refuse a lattice of ``counts`` points per axis that would not fit host memory, before it is
    built. Counts are Python ints or floats (they may be astronomically large). ``sizes`` (text
    such as ``"trunk_length = 1.8 m"``) names the lengths that make the lattice, for an object
    whose own sizes may be what is too large; the d0 that would fit is then suggested only while
    it is below ``smallest`` (m), the object's smallest length."""
    n = 1.0
    for c in counts:
        c = float(c)
        n *= max(c, 0.0) if math.isfinite(c) else math.inf
    dims = lattice_dims(counts)
    need = n * HOST_BYTES_PER_LATTICE_POINT  # floats: a count of 1e300 points is refused, not an OverflowError
    avail = USABLE_FRACTION * host_available()
    if need > avail and sizes is not None:
        fit = largest_d0(d0, need, avail, dims)
        hint = f", or d0 larger (about {fit:.3g} m would fit)" if smallest is not None and fit < smallest else ""
        raise ConfigError(f"{what} would not fit at d0 = {d0:g} m: a lattice of {float(n):.3g} points, about {human_bytes(need)} of host "
                          f"memory while it is built, and {human_bytes(avail)} can be used here; make {sizes} smaller{hint}")
    if need > avail:
        raise ConfigError(f"d0 = {d0:g} m is too fine: {what} would be a lattice of {float(n):.3g} points, about {human_bytes(need)} of "
                          f"host memory while it is built, and {human_bytes(avail)} can be used here; a d0 that fits is about "
                          f"{largest_d0(d0, need, avail, dims):.3g} m")
    return int(n)


def device_available(device) -> int:
    """Free memory of a Warp device (bytes); for the CPU, the host's."""
    if getattr(device, "is_cuda", False):
        free = getattr(device, "free_memory", None)
        if free:
            return int(free)
    return host_available()


def check_device(capacity: int, d0: float, device, neighbor_list_size: int = 64, dims: int = 3):
    """Refuse particle arrays of ``capacity`` slots that would not fit the device; returns the
    estimate (bytes). ``dims``: over how many axes the scene grows as d0 shrinks (for the d0 that fits)."""
    need = float(capacity) * device_bytes_per_particle(neighbor_list_size)
    avail = USABLE_FRACTION * device_available(device)
    if need > avail:
        raise ConfigError(f"d0 = {d0:g} m is too fine for {device}: {capacity:,} particle slots need about {human_bytes(need)} and "
                          f"{human_bytes(avail)} can be used; a d0 that fits is about {largest_d0(d0, need, avail, dims):.3g} m")
    return need

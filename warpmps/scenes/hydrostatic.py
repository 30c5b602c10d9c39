"""``hydrostatic``: water at rest in a tank.

A box of water (length x width x depth) in a tank of wall and dummy particles, with gravity ramped
in over 0.2 s. The cubic start lattice rearranges under its own weight; a strong artificial viscous
pressure (alpha = 0.4, acting on approaching pairs only; the exact answer does not depend on it)
removes that energy, and the water is at rest after ``settle_time`` (1.5 s). Diagnostics: pressure
at probes on the tank's vertical centre line at given depths below the still-water surface
(time-averaged over each output interval), the free-surface height (volume method, at the centre),
the water's kinetic energy and largest speed. Exact answer: p = rho g h, compared over
settle_time <= t <= duration. Probes sit at least 5 d0 below the surface: the free-surface
particles carry p = 0, which puts the effective surface about d0/2 low, an O(d0) error that at
2.5 d0 depth is 9 % (docs/validation.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import check_range
from ._common import ModuleScene, free_fall_speed

DESCRIPTION = "water at rest in a tank; probe pressure vs rho g h, free-surface height"


@dataclass(frozen=True)
class Params:
    """Geometry (m). Lengths are rounded to whole particles of size d0.

    The water box fills the tank's floor (length x width); the tank walls reach 4 d0 above the
    still-water surface.

    Attributes:
        d0 [m]: particle diameter, at most min(length, width, depth) / 4. It is the lattice
            spacing.
        length [m]: length of the water box and tank in x.
        width [m]: width of the water box and tank in y.
        depth [m]: still-water depth.
        probe_depths [m]: depths of the pressure probes below the still-water surface. Each is in
            (0, depth); the probes sit on the tank's vertical centre line.
        settle_time [s]: time after which the water is taken to be at rest. The probe pressures
            are compared with rho g h over settle_time <= t <= duration.
    """

    d0: float = 0.02
    length: float = 0.3
    width: float = 0.3
    depth: float = 0.2
    probe_depths: tuple = (0.1, 0.15)
    settle_time: float = 1.5

    def __post_init__(self):
        small = min(self.length, self.width, self.depth)
        check_range("d0", self.d0, 0.0, small / 4.0, lo_open=True)
        for name in ("length", "width", "depth"):
            check_range(name, getattr(self, name), 0.0, None, lo_open=True)
        object.__setattr__(self, "probe_depths", tuple(float(v) for v in self.probe_depths))
        for h in self.probe_depths:
            check_range("probe_depths", h, 0.0, self.depth, lo_open=True, hi_open=True)
        check_range("settle_time", self.settle_time, 0.0, None)


SOLVER_DEFAULTS = {"gravity_ramp": 0.2, "pressure_gradient": "symmetric", "artificial_viscosity": 0.4}
"""Eq. 2's symmetric gradient, gravity ramped in over 0.2 s, artificial viscous pressure alpha = 0.4."""
RUN_DEFAULTS = {"duration": 2.0, "output_interval": 0.02}


def reference_speed(p: Params, solver) -> float:
    """Speed scale for the default sound speed: sqrt(2 g H)."""
    return free_fall_speed(solver, p.depth)


def build(b, p: Params, solver):
    from ..diagnostics import FluidMotion, ProbePressure, WaterLevel
    d = p.d0
    nx, ny, nz = (max(1, round(v / d)) for v in (p.length, p.width, p.depth))
    lx, ly, h = nx * d, ny * d, nz * d
    b.add_fluid_block((0, 0, 0), (lx, ly, h))
    b.add_tank((0, 0, 0), (lx, ly, h + 4 * d))
    probes = [(0.5 * lx, 0.5 * ly, h - depth) for depth in p.probe_depths]
    b.add_diagnostic(ProbePressure(probes, p.probe_depths),
                     WaterLevel("free_surface_height", [(0.5 * lx, 0.5 * ly, 0.0)], half_width=min(lx, ly) / 4.0, top=h + 4 * d), FluidMotion())
    b.attrs.update({"still_water_depth": h, "tank_length": lx, "tank_width": ly, "settle_time": p.settle_time})


class Hydrostatic(ModuleScene, module=__name__):
    name = "hydrostatic"


HYDROSTATIC = Hydrostatic()

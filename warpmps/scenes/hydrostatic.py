"""``hydrostatic``: water at rest in a tank.

A box of water (length x width x depth) in a tank of wall and dummy particles, with gravity ramped
in over 0.2 s. The cubic start lattice rearranges under its own weight; a strong artificial viscous
pressure (alpha = 0.4, acting on approaching pairs only; the exact answer does not depend on it)
removes that energy, and the water is at rest after ``settle_time`` (1.5 s). Diagnostics: pressure
at probes on the tank's vertical centre line at given depths below the still-water surface
(time-averaged over each output interval), the free-surface height (volume method, at the centre),
the water's kinetic energy and largest speed. A probe is a sensor of radius 3 d0 (a smooth
Wendland weight over the water particles within it), wide enough to span the odd-even
alternation of the layers' pressures. Exact answer: p = rho g h, compared over
settle_time <= t <= duration. The sensors hold steady but read 3-8 % below rho g h at d0 =
0.02-0.01 m, a bias that refining does not remove: eq. 2's gradient is not exact on the packing
the water settles into (extrapolating the surface particles' p = 0 to the water's edge made it
worse; docs/validation.md, "Sensors that span the layers"). At the defaults (d0 = 0.02 m) the
probes sit at least 5 d0 below the surface (at a coarse d0 such as 0.05 m, 2-3 d0).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import ConfigError, check_choice, check_fields, check_optional_range, check_range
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
        probe_kernel: how a probe averages the water particles' pressures: ``"wendland"`` (a
            sensor of radius ``probe_radius``: the smooth Wendland C2 weight over every particle
            within it) or ``"mps"`` (eq. 7's weight within r_e, singular at the probe, so the
            nearest particle dominates; the case's probes before 2026-12-17).
        probe_radius [m]: the sensor radius of the ``"wendland"`` weight, in [d0, depth]; None:
            3 d0, which spans the odd-even alternation of the layers' pressures (docs/validation.md).
            Only with ``probe_kernel = "wendland"``.
    """

    d0: float = 0.02
    length: float = 0.3
    width: float = 0.3
    depth: float = 0.2
    probe_depths: tuple = (0.1, 0.15)
    settle_time: float = 1.5
    probe_kernel: str = "wendland"
    probe_radius: float | None = None

    def __post_init__(self):
        check_fields(self)  # types too when built directly, not through make_case
        for name in ("length", "width", "depth"):  # before d0, whose bound they make
            check_range(name, getattr(self, name), 0.0, None, lo_open=True)
        small = min(self.length, self.width, self.depth)
        check_range("d0", self.d0, 0.0, small / 4.0, lo_open=True, set_by="at most min(length, width, depth) / 4")
        object.__setattr__(self, "probe_depths", tuple(float(v) for v in self.probe_depths))
        for h in self.probe_depths:
            check_range("probe_depths", h, 0.0, self.depth, lo_open=True, hi_open=True)
        check_range("settle_time", self.settle_time, 0.0, None)
        check_choice("probe_kernel", self.probe_kernel, ("wendland", "mps"))
        if self.probe_radius is not None and self.probe_kernel != "wendland":
            raise ConfigError(f"probe_radius = {self.probe_radius!r} is a sensor radius: allowed only with probe_kernel = 'wendland' "
                              f"(probe_kernel = {self.probe_kernel!r} uses eq. 7's r_e)")
        check_optional_range("probe_radius", self.probe_radius, self.d0, self.depth)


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
    radius = None
    if p.probe_kernel == "wendland":
        radius = 3.0 * d if p.probe_radius is None else p.probe_radius
    b.add_diagnostic(ProbePressure(probes, p.probe_depths, radius=radius),
                     WaterLevel("free_surface_height", [(0.5 * lx, 0.5 * ly, 0.0)], half_width=min(lx, ly) / 4.0, top=h + 4 * d), FluidMotion())
    b.attrs.update({"still_water_depth": h, "tank_length": lx, "tank_width": ly, "settle_time": p.settle_time})


class Hydrostatic(ModuleScene, module=__name__):
    name = "hydrostatic"


HYDROSTATIC = Hydrostatic()

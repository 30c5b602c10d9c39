"""``floating_log``: one log released in still water (Archimedes).

A tank of still water (``depth``) with the log of :class:`warpmps.bodies.LogParams` (the paper's
log by default: 1.8 m trunk, 0.6 m of roots, specific gravity 0.7) lying along x at the tank's
centre, released with ``release_fraction`` of its trunk diameter below the surface (the water it
displaces is removed). Its own weight and the water pressure on its particles (eq. 2 with the
log's density) move it; until ``damping_time`` (solver) the velocity damping relaxes water and log
towards equilibrium, then it floats freely. Diagnostics: ``/series/submerged_fraction`` (see
:class:`warpmps.diagnostics.SubmergedFraction`: the level by the volume method over the whole
tank, particles as cubes), the water's kinetic energy and largest speed, and ``/bodies/``. Exact answer:
a floating body displaces its weight, so the submerged fraction is the specific gravity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bodies import LogParams, log_params_of, log_shape
from ..config import check_range
from ._common import ModuleScene, free_fall_speed, whole_cells

DESCRIPTION = "one log (specific gravity 0.7) released in still water; submerged fraction vs Archimedes"


@dataclass(frozen=True)
class Params(LogParams):
    """Log (see LogParams, lengths in m), tank margin around it and water depth (m).

    The tank is the log's extent plus ``margin`` at each end (x) and ``side_margin`` at each side
    (y), rounded up to whole particles; its walls reach at least 4 d0 above the still water.

    Attributes:
        d0 [m]: particle diameter (lattice spacing) of the water, tank and log.
        margin [m]: water beyond each end of the log, along x; at least 2 d0.
        side_margin [m]: water beside the log on each side, across y; at least 2 d0.
        depth [m]: still-water depth; at least trunk_diameter + 2 d0.
        release_fraction: part of the trunk diameter below the surface at release. The water
            the log displaces there is removed.
    """

    margin: float = 0.6
    side_margin: float = 0.6
    depth: float = 1.0
    release_fraction: float = 0.3

    def __post_init__(self):
        super().__post_init__()
        check_range("margin", self.margin, 2 * self.d0 - 1e-9, None, set_by="at least 2 d0")
        check_range("side_margin", self.side_margin, 2 * self.d0 - 1e-9, None, set_by="at least 2 d0")
        check_range("depth", self.depth, self.trunk_diameter + 2 * self.d0 - 1e-9, None, set_by="at least trunk_diameter + 2 d0")
        check_range("release_fraction", self.release_fraction, 0.0, 1.0)


SOLVER_DEFAULTS = {"gravity_ramp": 0.2, "pressure_gradient": "symmetric", "artificial_viscosity": 0.4, "damping_time": 1.0,
                   "damping_tau": 0.05}
"""As ``hydrostatic`` (the water must come to rest), plus velocity damping until 1 s."""
RUN_DEFAULTS = {"duration": 2.5, "output_interval": 0.02}


def reference_speed(p: Params, solver) -> float:
    return free_fall_speed(solver, p.depth)


def build(b, p: Params, solver):
    from ..diagnostics import FluidMotion, SubmergedFraction
    d = p.d0
    shape = log_shape(log_params_of(p), solver.rho0)
    lo, hi = shape.points.min(0) - 0.5 * d, shape.points.max(0) + 0.5 * d
    span = hi - lo
    nx = whole_cells(span[0] + 2 * p.margin, d)
    ny = whole_cells(span[1] + 2 * p.side_margin, d)
    nz = max(1, round(p.depth / d))
    lx, ly, h = nx * d, ny * d, nz * d
    b.add_fluid_block((0, 0, 0), (lx, ly, h))
    b.add_tank((0, 0, 0), (lx, ly, h + max(4 * d, span[2])))
    # log along x, centred in the tank, its trunk bottom release_fraction * diameter below the surface
    trunk_bottom = shape.points[shape.kinds == "rigid"][:, 2].min() - 0.5 * d
    origin = np.array([0.5 * lx - 0.5 * (lo[0] + hi[0]), 0.5 * ly, h - p.release_fraction * p.trunk_diameter - trunk_bottom])
    k = b.add_body(shape, origin, name="log")
    log_x = shape.points + origin
    b.remove_fluid_near(log_x, 0.9 * d)
    b.add_diagnostic(SubmergedFraction(k, lx * ly, 0.0), FluidMotion())
    b.attrs.update({"still_water_depth": h, "tank_length": lx, "tank_width": ly, "specific_gravity": p.specific_gravity,
                    "log_volume": shape.volume})


class FloatingLog(ModuleScene, module=__name__):
    name = "floating_log"


FLOATING_LOG = FloatingLog()

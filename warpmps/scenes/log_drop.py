"""``log_drop``: several logs dropped onto one another and onto the floor of a tank, in air or water.

``logs`` logs of :class:`warpmps.bodies.LogParams` are stacked above the floor of an open tank,
each ``gap`` above the one below, each turned 90 degrees (plus ``yaw_step``) in the horizontal
plane from the one below and tilted by ``tilt`` about its own cross axis, so that they hit each
other and the floor crosswise, at an angle, roots first. ``medium`` "water" fills the tank to
``depth``. Diagnostics: ``/bodies/`` (centres, orientations, velocities) and, in water, the
water's kinetic energy. What it checks: bodies never pass through one another or the floor
(tests measure the smallest distance between particles of different bodies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..bodies import LogParams, log_params_of, log_shape, quat_from_axis_angle, quat_mul, quat_to_matrix
from ..config import check_choice, check_range
from ._common import ModuleScene, free_fall_speed, whole_cells

DESCRIPTION = "logs dropped crosswise onto one another and onto a floor, in air or water; no pass-through"


@dataclass(frozen=True)
class Params(LogParams):
    """Logs (LogParams, m), their number, spacing (m), angles (degrees), medium and water depth (m).

    The tank is square: the horizontal reach of a log, turned any way, plus ``margin`` on each
    side. The lowest log starts just above the floor (in water: above the water surface).

    Attributes:
        d0 [m]: particle diameter (lattice spacing) of the tank, water and logs.
        logs: number of logs stacked above the floor.
        gap [m]: vertical gap between consecutive logs; at least d0.
        yaw_step [deg]: extra turn of each log beyond 90 degrees from the one below.
        tilt [deg]: tilt of each log about its own cross axis.
        medium: what fills the tank, air or water. With "water" the tank is filled to depth.
        depth [m]: water depth with medium="water"; at least 2 d0. Unused in air.
        margin [m]: room between the logs' reach and the tank's side walls; at least 2 d0.
    """

    logs: int = 3
    gap: float = 0.5
    yaw_step: float = 10.0
    tilt: float = 10.0
    medium: str = "air"
    depth: float = 1.0
    margin: float = 0.4

    def __post_init__(self):
        super().__post_init__()
        check_range("logs", self.logs, 1, 1000)
        check_range("gap", self.gap, self.d0, None, set_by="at least d0")
        check_range("yaw_step", self.yaw_step, -90.0, 90.0)
        check_range("tilt", self.tilt, -45.0, 45.0)
        check_choice("medium", self.medium, ("air", "water"))
        check_range("depth", self.depth, 2 * self.d0, None, set_by="at least 2 d0")
        check_range("margin", self.margin, 2 * self.d0, None, set_by="at least 2 d0")


SOLVER_DEFAULTS = {}
RUN_DEFAULTS = {"duration": 2.0, "output_interval": 0.02}


def reference_speed(p: Params, solver) -> float:
    """Free-fall speed from the top log's height."""
    top = p.logs * (p.trunk_diameter + p.gap) + p.trunk_length * math.sin(math.radians(abs(p.tilt)))
    return free_fall_speed(solver, top)


def build(b, p: Params, solver):
    from ..diagnostics import FluidMotion
    d = p.d0
    shape = log_shape(log_params_of(p), solver.rho0)
    com = (shape.diameters[:, None] ** 3 * shape.points).sum(0) / np.sum(shape.diameters**3)
    half_len = np.max(np.linalg.norm(shape.points - com, axis=1)) + d
    n = whole_cells(2 * half_len + 2 * p.margin, d)
    side = n * d
    rise = math.sin(math.radians(abs(p.tilt))) * half_len
    top = p.logs * (p.trunk_diameter + p.gap) + 2 * rise + 2 * d
    if p.medium == "water":
        b.add_fluid_block((0, 0, 0), (side, side, round(p.depth / d) * d))
    height = max(top, p.depth + 4 * d) if p.medium == "water" else top
    b.add_tank((0, 0, 0), (side, side, round(height / d) * d))
    names = []
    all_points = []
    z = 0.5 * p.trunk_diameter + rise + d + (p.depth if p.medium == "water" else 0.0)
    for k in range(p.logs):
        yaw = math.radians(90.0 * k + p.yaw_step * k)
        q = quat_mul(quat_from_axis_angle((0, 0, 1), yaw), quat_from_axis_angle((0, 1, 0), math.radians(p.tilt)))
        rot = quat_to_matrix(q)
        centre = np.array([0.5 * side, 0.5 * side, z])
        origin = centre - rot @ com
        b.add_body(shape, origin, q, name=f"log_{k}")
        all_points.append(origin + shape.points @ rot.T)
        names.append(f"log_{k}")
        z += p.trunk_diameter + p.gap + 2 * rise
    if p.medium == "water":
        b.remove_fluid_near(np.concatenate(all_points), 0.9 * d)
    if p.medium == "water":
        b.add_diagnostic(FluidMotion())
    b.attrs.update({"tank_side": side, "medium": p.medium})


class LogDrop(ModuleScene, module=__name__):
    name = "log_drop"


LOG_DROP = LogDrop()

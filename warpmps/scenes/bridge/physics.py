"""Flow quantities of the bridge scene: bed angle, gravity in the channel frame, inflow velocity."""

from __future__ import annotations

import math

from .._common import tilted_gravity
from .geometry import _lattice_height

def slope_angle(p) -> float:
    return math.atan(p.slope)


def solver_defaults_for(p) -> dict:
    """Gravity tilted by the bed angle (the model is in the channel frame), unless the user sets it."""
    return {"gravity": tilted_gravity(slope_angle(p))}


def _g_normal(solver):
    return -float(solver.gravity[2])


def inflow_velocity(p, solver) -> float:
    """U = Fr sqrt(g_n h) with the lattice depth h (m/s)."""
    h = _lattice_height(p.depth * p.scale, p.d0)
    return p.froude * math.sqrt(max(_g_normal(solver), 1e-9) * h)


def reference_speed(p, solver) -> float:
    """The inflow velocity (c = 10 U: the water's Mach number stays near 0.1)."""
    return inflow_velocity(p, solver)



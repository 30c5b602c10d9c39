"""``friction_slide``: a box on a wall inclined at ``angle`` (Coulomb friction, eq. 9).

A flat wall (one wall layer backed by two dummy layers) with a rigid box of particles resting on
it, in air. The incline is modelled by tilting gravity by ``angle`` about y: g = |g| (sin a, 0,
-cos a), the same physics in the wall's frame, so that the wall is an exact lattice plane. The box
is turned by ``yaw`` about the wall normal so that its bottom particles do not all sit in the
wall lattice's pockets at once (a box aligned with the lattice locks into it like gear teeth).
Exact answer: with tan(angle) > mu the box slides with acceleration g (sin a - mu cos a) along
x; with tan(angle) < mu it stays (the contact's particle-scale roughness adds resistance; see
docs/validation.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..bodies import box_shape, quat_from_axis_angle
from ..config import ConfigError, check_fields, check_range
from ..memory import check_lattice
from ._common import ModuleScene, add_flat_wall, gravity_magnitude, tilted_gravity

DESCRIPTION = "a box on a wall inclined at an angle; sliding acceleration vs g (sin - mu cos)"


@dataclass(frozen=True)
class Params:
    """Angle (degrees), box size (m), yaw (degrees), wall length and width (m), specific gravity.

    Attributes:
        d0 [m]: particle diameter (lattice spacing) of the wall and the box.
        angle [deg]: incline of the wall. The solver's gravity is tilted by it about y; a gravity
            given by hand must be tilted the same way (the build refuses one that is not).
        box [m]: the box's size along x, y and z (each at least d0). It is filled with particles
            of diameter d0, rounded to whole particles.
        yaw [deg]: turn of the box about the wall normal. It keeps the box's bottom particles from
            all locking into the wall lattice's pockets at once.
        length [m]: wall length along the slope (x); at least 2x the box's largest side. The box
            starts a quarter of it from the wall's upslope end; it is also the guard's domain
            margin unless domain_margin is set.
        width [m]: wall width across the slope (y); at least 1.5x the box's largest side.
        specific_gravity: density of the box's particles over the water density rho0.
    """

    d0: float = 0.1
    angle: float = 30.0
    box: tuple = (0.6, 0.6, 0.3)
    yaw: float = 30.0
    length: float = 4.0
    width: float = 1.6
    specific_gravity: float = 0.7

    def __post_init__(self):
        check_fields(self)  # types too when built directly, not through make_case
        check_range("d0", self.d0, 0.0, None, lo_open=True)
        check_range("angle", self.angle, 0.0, 80.0)
        object.__setattr__(self, "box", tuple(float(v) for v in self.box))
        if len(self.box) != 3:
            raise ConfigError(f"box = {self.box!r} must be three lengths (m): its sides along x, y and z")
        for v in self.box:
            check_range("box", v, self.d0, None, set_by="each side at least d0")
        check_range("yaw", self.yaw, -180.0, 180.0)
        check_range("length", self.length, 2 * max(self.box), None, set_by="twice the box's largest side")
        check_range("width", self.width, 1.5 * max(self.box), None, set_by="1.5x the box's largest side")
        check_range("specific_gravity", self.specific_gravity, 0.0, None, lo_open=True)


SOLVER_DEFAULTS = {"nu": 0.0}
"""In air: no water, no viscosity."""
RUN_DEFAULTS = {"duration": 1.0, "output_interval": 0.02}


def gravity_for(angle_deg, g=9.81):
    return tilted_gravity(math.radians(angle_deg), g)


def solver_defaults_for(p: Params) -> dict:
    """Gravity tilted by the angle (unless the user sets gravity)."""
    return {"gravity": gravity_for(p.angle)}


def reference_speed(p: Params, solver) -> float:
    """The speed reached after sliding the wall's length without friction."""
    g = gravity_magnitude(solver)
    return max(math.sqrt(2.0 * g * math.sin(math.radians(p.angle)) * p.length), 1.0)


def build(b, p: Params, solver):
    g = gravity_magnitude(solver)
    if abs(solver.gravity[1]) > 1e-9 * g or abs(solver.gravity[0] - gravity_for(p.angle, g)[0]) > 1e-6 * g:
        raise ConfigError(f"friction_slide sets gravity from angle = {p.angle} degrees; the solver's gravity is {solver.gravity} "
                         f"(make the case with make_case('friction_slide', ...) so that gravity follows the angle)")
    d = p.d0
    check_lattice([p.length / d, p.width / d], d, "the wall", f"length = {p.length:g} m and width = {p.width:g} m", min(p.length, p.width))
    nx, ny = round(p.length / d), round(p.width / d)
    xs = (np.arange(nx) + 0.5) * d - 0.25 * p.length
    ys = (np.arange(ny) + 0.5) * d - 0.5 * p.width
    add_flat_wall(b, xs, ys, d)
    shape = box_shape(p.box, d, p.specific_gravity * solver.rho0)
    z0 = -shape.points[:, 2].min() + 0.5 * d  # bottom particles touch the wall particles (r = d)
    b.add_body(shape, (0.0, 0.0, z0), quat_from_axis_angle((0, 0, 1), math.radians(p.yaw)), name="box")
    b.domain_margin = solver.domain_margin if solver.domain_margin is not None else p.length  # 0 is a margin too
    b.attrs.update({"angle_deg": p.angle, "mu": solver.friction_mu})


class FrictionSlide(ModuleScene, module=__name__):
    name = "friction_slide"


FRICTION_SLIDE = FrictionSlide()

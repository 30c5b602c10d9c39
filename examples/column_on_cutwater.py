"""A water column (filled from a closed mesh) collapsing onto a cutwater pier in a tank.

A user scene for warpmps (no built-in case covers it): the dam-break surge hits a pier with
pointed noses, and the force on the pier is recorded.

    warpmps run examples/column_on_cutwater.py --device cpu --duration 0.3

The water fills a vertical cylinder mesh (built with warpmps.meshes, as if loaded from a file:
``G.MeshSolid(warpmps.meshes.load_mesh("column.stl"))`` works the same) of radius ``radius`` and
height ``height`` in the corner region of a tank ``tank_length`` x ``tank_width``; the pier
(``warpmps.geometry.pier``, shape "cutwater") stands in the surge's path. Series:
``force_pier`` (N), its moment about the pier's foot, water and log parts, the water's kinetic
energy and largest speed.
"""

from dataclasses import dataclass

import warpmps
from warpmps import geometry as G
from warpmps import meshes
from warpmps.config import check_range
from warpmps.diagnostics import FluidMotion, SolidForce


@dataclass(frozen=True)
class Params:
    """Lengths in m.

    Attributes:
        d0 [m]: particle diameter, at most radius / 3.
        tank_length [m]: length of the tank in x.
        tank_width [m]: width of the tank in y.
        radius [m]: radius of the water column (a cylinder mesh).
        height [m]: height of the water column.
        pier_x [m]: x of the pier's centre.
        pier_width [m]: width of the cutwater pier across the surge.
        pier_length [m]: length of the pier along the surge, noses included.
    """

    d0: float = 0.02
    tank_length: float = 0.8
    tank_width: float = 0.3
    radius: float = 0.12
    height: float = 0.24
    pier_x: float = 0.55
    pier_width: float = 0.06
    pier_length: float = 0.16

    def __post_init__(self):
        check_range("d0", self.d0, 0.0, self.radius / 3.0, lo_open=True)
        check_range("tank_length", self.tank_length, 2 * self.radius + 0.2, None)
        check_range("tank_width", self.tank_width, 2 * self.radius, None)
        check_range("height", self.height, 3 * self.d0, None)
        check_range("pier_x", self.pier_x, 2 * self.radius, self.tank_length - self.pier_length / 2)
        check_range("pier_width", self.pier_width, 2 * self.d0, self.tank_width / 2)
        check_range("pier_length", self.pier_length, self.pier_width, None)


class ColumnOnCutwater(warpmps.Scene):
    name = "column_on_cutwater"
    description = "a water column from a mesh collapses onto a cutwater pier; force on the pier"
    Params = Params
    run_defaults = {"duration": 0.6, "output_interval": 0.01}

    def reference_speed(self, p, solver):
        return (2 * 9.81 * p.height) ** 0.5

    def build(self, b, p, solver):
        d = p.d0
        lx, ly = round(p.tank_length / d) * d, round(p.tank_width / d) * d
        b.add_solid(G.pier((p.pier_x, 0.5 * ly), p.pier_width, p.pier_length, 0.0, 0.6 * p.height, shape="cutwater", name="pier"))
        column = meshes.cylinder_mesh((p.radius, 0.5 * ly, 0.5 * p.height), p.radius, p.height, axis="z", segments=96, name="column")
        b.add_fluid(G.MeshSolid(column))
        b.build_solids()
        b.add_tank((0, 0, 0), (lx, ly, p.height + 4 * d))
        b.add_diagnostic(*SolidForce("pier", moment_about=(p.pier_x, 0.5 * ly, 0.0)).series(), FluidMotion())
        b.attrs.update({"tank_length": lx, "tank_width": ly})


SCENE = ColumnOnCutwater()

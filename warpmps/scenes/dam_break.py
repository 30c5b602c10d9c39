"""``dam_break`` / ``dam_break_3d``: collapse of a water column (Martin & Moyce 1952; Koshizuka & Oka 1996).

A column of width a and height 2a stands against the wall x = 0 of a tank 4a long (and
``tank_height_ratio`` a high, open top). The quasi-2D ``dam_break`` is a slab ``slab_layers`` particles thick between two side
walls; ``dam_break_3d`` has a real width. Diagnostic: the surge-front position (m, measured from the
wall behind the column) among water particles within a of the floor. Reference:
``warpmps/data/dam_break_front.csv`` (:func:`warpmps.validation.martin_moyce`) in T = t sqrt(2 g / a), Z = x / a.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import check_fields, check_optional_range, check_range
from ._common import ModuleScene, free_fall_speed

DESCRIPTION = "quasi-2D dam break (column a x 2a, tank 4a); surge front vs Martin & Moyce"
DESCRIPTION_SMALL = "the default: dam_break at a/d0 = 10 (d0 = 1 cm, 800 water particles, ~25 s on one CPU core)"
DESCRIPTION_3D = "full 3D dam break (tank width = width); surge front vs Martin & Moyce"


@dataclass(frozen=True)
class Params:
    """Geometry (m). ``width``: tank width in y; None means a slab of ``slab_layers`` particles.

    Lengths are rounded to whole particles of size d0. ``dam_break_3d`` (:class:`Params3D`) has
    the same fields with d0 = 0.01 m and width = 0.1 m as defaults.

    Attributes:
        d0 [m]: particle diameter (lattice spacing), at most column_width / 4.
        column_width [m]: width a of the water column. The column is 2a high, the tank 4a long.
        slab_layers: particle layers across the quasi-2D slab, used when width is None.
        width [m]: tank width in y; None (a slab of slab_layers particles), or >= 4 d0.
        tank_height_ratio: tank height over the column width a. The tank's top is open.
    """

    d0: float = 0.005
    column_width: float = 0.1
    slab_layers: int = 4
    width: float | None = None
    tank_height_ratio: float = 2.25

    def __post_init__(self):
        check_fields(self)  # types too when built directly, not through make_case
        check_range("column_width", self.column_width, 0.0, None, lo_open=True)
        check_range("d0", self.d0, 0.0, self.column_width / 4.0, lo_open=True, set_by="at most column_width / 4")
        check_range("slab_layers", self.slab_layers, 1, 1000)
        check_optional_range("width", self.width, 4 * self.d0, None, set_by="at least 4 d0")
        check_range("tank_height_ratio", self.tank_height_ratio, 2.0, 10.0)


@dataclass(frozen=True)
class Params3D(Params):
    d0: float = 0.01
    width: float | None = 0.1


SOLVER_DEFAULTS = {}
RUN_DEFAULTS = {"duration": 0.24, "output_interval": 0.0025}
"""0.24 s is T = t sqrt(2 g / a) = 3.36 for a = 0.1 m, just past the end of the validation window."""


def reference_speed(p: Params, solver) -> float:
    """sqrt(2 g H) with H = 2a, the free-fall speed from the column top."""
    return free_fall_speed(solver, 2.0 * p.column_width)


def build(b, p: Params, solver):
    from ..diagnostics import FluidMotion, FrontPosition
    d = p.d0
    na = max(1, round(p.column_width / d))
    a = na * d
    ny = p.slab_layers if p.width is None else max(1, round(p.width / d))
    wy = ny * d
    b.add_fluid_block((0, 0, 0), (a, wy, 2 * a))
    b.add_tank((0, 0, 0), (4 * a, wy, round(p.tank_height_ratio * na) * d))
    b.add_diagnostic(FrontPosition(origin=(0.0, 0.0, 0.0), direction=(1.0, 0.0, 0.0), band=a), FluidMotion())
    b.attrs.update({"column_width": a, "tank_length": 4 * a, "tank_width": wy})


class DamBreak(ModuleScene, module=__name__):
    name = "dam_break"


class DamBreak3D(DamBreak):
    name = "dam_break_3d"
    description = DESCRIPTION_3D
    Params = Params3D


class DamBreakSmall(DamBreak):
    """The default case: ``dam_break`` at a / d0 = 10 (d0 = 1 cm), 800 water particles (8,780
    with the walls) and 2,400 steps, which runs in about 25 s on one CPU core and shows the surge
    front running out along the floor as the column collapses (compared with Martin & Moyce in
    the run file)."""

    name = "dam_break_small"
    description = DESCRIPTION_SMALL
    param_defaults = {"d0": 0.01}


DAM_BREAK = DamBreak()
DAM_BREAK_3D = DamBreak3D()
DAM_BREAK_SMALL = DamBreakSmall()

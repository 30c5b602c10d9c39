"""What the built-in scenes share: the Scene class made of a scene module's names, speeds from
gravity, gravity tilted by a slope, and a flat wall floor."""

from __future__ import annotations

import math
import sys

import numpy as np

from ..scene import Scene


class ModuleScene(Scene):
    """A built-in scene written as its module's names. ``class DamBreak(ModuleScene,
    module=__name__)`` takes from that module ``DESCRIPTION`` (the description), ``Params``,
    ``SOLVER_DEFAULTS``, ``RUN_DEFAULTS`` and the functions ``reference_speed(params, solver)``,
    ``build(builder, params, solver)`` and, where the module defines one,
    ``solver_defaults_for(params)``; the class body sets ``name``. A variant of a scene subclasses
    it without ``module`` and sets what differs (e.g. ``dam_break_3d``)."""

    def __init_subclass__(cls, module=None, **kwargs):
        super().__init_subclass__(**kwargs)
        if module is None:
            return
        names = vars(sys.modules[module])
        cls.description = names["DESCRIPTION"]
        cls.Params = names["Params"]
        cls.solver_defaults = names["SOLVER_DEFAULTS"]
        cls.run_defaults = names["RUN_DEFAULTS"]
        for fn in ("reference_speed", "build", "solver_defaults_for"):
            if fn in names:
                setattr(cls, fn, staticmethod(names[fn]))


def gravity_magnitude(solver) -> float:
    """|g| (m/s^2) of the solver's gravity."""
    return math.sqrt(sum(v * v for v in solver.gravity))


def whole_cells(length, d) -> int:
    """The whole particles of size d (m) that cover ``length`` (m), rounded up: ceil(length / d), with
    a float ratio a few ulps above a whole number (0.6 / 0.1 = 6.000000000000001) taken as that
    number, so that a length of whole particles is not given one more (a length at most 1e-9 of
    itself over n d is n particles). At least 1 for a length > 0; length >= 0 and d > 0 (m)."""
    if not (d > 0.0) or not (length >= 0.0):
        raise ValueError(f"whole_cells: length = {length!r} m must be >= 0 and d = {d!r} m > 0")
    x = length / d
    n = int(math.ceil(x - 1e-9 * max(1.0, x)))
    return max(n, 1) if length > 0.0 else 0


def free_fall_speed(solver, height) -> float:
    """sqrt(2 |g| height) (m/s), the speed after falling ``height`` (m); 1 m/s without gravity."""
    g = gravity_magnitude(solver)
    return math.sqrt(2.0 * g * height) if g > 0 else 1.0


def tilted_gravity(angle, g=9.81) -> tuple:
    """Gravity g (sin a, 0, -cos a) (m/s^2): the vertical tilted by ``angle`` (rad) about y, which
    puts a slope of that angle along x in the model's frame."""
    return (g * math.sin(angle), 0.0, -g * math.cos(angle))


def add_flat_wall(b, xs, ys, d):
    """A flat wall under z = 0 on the grid xs x ys (m): one layer of wall particles at z = -d/2,
    backed by two layers of dummy particles below it."""
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    for layer, kind in ((0, "wall"), (1, "dummy"), (2, "dummy")):
        b.add_particles(np.stack([X.ravel(), Y.ravel(), np.full(X.size, -0.5 * d - layer * d)], 1), kind)

"""Solids and regions for scenes: an inside test on lattice points, one path for primitives and meshes.

Every shape here has ``bounds() -> (lo, hi)`` (m) and ``inside(points, device) -> bool [N]``
(points [N, 3] in m). :meth:`warpmps.SceneBuilder.add_solid` fills the lattice cells whose centres
are inside a solid and keeps the layers a wall needs (wall particles on the surface, dummy
particles beneath); :meth:`warpmps.SceneBuilder.add_fluid` fills a region with water. Points on a
surface are on one side or the other: lattice centres sit at ``origin + (i + 1/2) d0``, so a face
on a whole multiple of d0 is never hit.

Shapes (all lengths in m):

- :class:`Box` (axis-aligned, ``lo <= x < hi``), :class:`Cylinder` (circular, along x, y or z),
  :class:`Prism` (a polygon of the plane normal to an axis, extruded along it: an extruded
  cross-section), :class:`PlanWall` (a prism along a polyline in plan: a wall of a thickness and
  height following a path), :class:`Sphere`;
- :class:`Channel`: the ground of a channel of any cross-section (a polyline of (y, z) points: a
  trapezoid, a compound section with floodplains), extruded along x; a bed slope enters through
  gravity (the scene works in the channel frame, see :func:`channel_gravity`);
- :func:`pier`: a bridge pier, ``"round"`` (round-nosed: a rectangle with half-circle ends, a
  circle when length = width), ``"rectangular"`` or ``"cutwater"`` (pointed triangular noses);
- :class:`MeshSolid`: a closed triangle mesh (:mod:`warpmps.meshes`: USD, STL, OBJ, PLY), tested
  on the device by its generalised winding number;
- :class:`Transformed`: any shape scaled, rotated (quaternion x, y, z, w) and moved;
  :class:`Union` of shapes.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .config import check_range, check_vector


def dilate(mask, times=1):
    """Chebyshev dilation of a boolean 3D array by ``times`` cells (26 neighbours a step): the
    cells within that many lattice steps of a True cell, counted as the largest axis offset."""
    out = np.asarray(mask, bool).copy()
    for _ in range(times):
        for axis in range(3):
            m = out.copy()
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(1, None), slice(None, -1)
            m[tuple(lo)] |= out[tuple(hi)]
            m[tuple(hi)] |= out[tuple(lo)]
            out = m
    return out


def _vec3(v, name):
    return check_vector(name, v)


def _finite(v, name):
    check_range(name, v)
    return float(v)


def _positive(v, name):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} = {v!r} is out of range: allowed (0, inf) m")
    return float(v)


_AXES = {"x": (0, 1, 2), "y": (1, 2, 0), "z": (2, 0, 1)}  # axis -> (axis, u, v): a right-handed frame


def _axis(axis, name="axis"):
    if axis not in _AXES:
        raise ValueError(f"{name} = {axis!r}: choose 'x', 'y' or 'z'")
    return _AXES[axis]


class Shape:
    name = "shape"
    unbounded_below = False  # inside() also holds below bounds()[0][2] (a channel's ground)

    def bounds(self):
        raise NotImplementedError

    def inside(self, points, device="cpu"):
        raise NotImplementedError


class Box(Shape):
    """The box lo <= x < hi (m)."""

    def __init__(self, lo, hi, name="box"):
        self.lo, self.hi = _vec3(lo, "lo"), _vec3(hi, "hi")
        if np.any(self.hi <= self.lo):
            raise ValueError(f"box {name!r}: hi = {self.hi.tolist()} must exceed lo = {self.lo.tolist()} on every axis")
        self.name = name

    def bounds(self):
        return self.lo.copy(), self.hi.copy()

    def inside(self, points, device="cpu"):
        p = np.asarray(points, np.float64)
        return np.all((p >= self.lo) & (p < self.hi), axis=1)


class Sphere(Shape):
    """|x - center| < radius."""

    def __init__(self, center, radius, name="sphere"):
        self.center, self.radius, self.name = _vec3(center, "center"), _positive(radius, "radius"), name

    def bounds(self):
        return self.center - self.radius, self.center + self.radius

    def inside(self, points, device="cpu"):
        return np.linalg.norm(np.asarray(points, np.float64) - self.center, axis=1) < self.radius


class Cylinder(Shape):
    """A circular cylinder of ``radius`` and ``length`` along ``axis`` ('x', 'y' or 'z'), centred
    on ``center`` (the same convention as :func:`warpmps.meshes.cylinder_mesh`)."""

    def __init__(self, center, radius, length, axis="z", name="cylinder"):
        self.center, self.radius, self.length = _vec3(center, "center"), _positive(radius, "radius"), _positive(length, "length")
        self.ax = _axis(axis)
        self.name = name

    def bounds(self):
        a, u, v = self.ax
        half = np.full(3, self.radius)
        half[a] = 0.5 * self.length
        return self.center - half, self.center + half

    def inside(self, points, device="cpu"):
        p = np.asarray(points, np.float64) - self.center
        a, u, v = self.ax
        return (np.abs(p[:, a]) < 0.5 * self.length) & (p[:, u] ** 2 + p[:, v] ** 2 < self.radius**2)


def _polygon_array(polygon, name):
    p = np.asarray(polygon, np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: a polygon is at least 3 finite (u, v) points (m), got {np.shape(polygon)}")
    area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    if abs(area) <= 0:
        raise ValueError(f"{name}: the polygon encloses no area")
    return p


def _in_polygon(u, v, poly):
    """Even-odd rule: inside the simple polygon poly [M, 2] (vectorised over u, v)."""
    inside = np.zeros(u.shape, bool)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for a, b, c, d in zip(x0, y0, x1, y1):
        crosses = (b > v) != (d > v)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = a + (v - b) * (c - a) / (d - b)
        inside ^= crosses & (u < xc)
    return inside


class Prism(Shape):
    """A simple polygon of (u, v) points in the plane normal to ``axis``, extruded along it from
    ``origin[axis]`` over ``length``; (u, v) are (y, z) for axis x, (z, x) for y, (x, y) for z,
    measured from ``origin`` (the convention of :func:`warpmps.meshes.extrusion_mesh`)."""

    def __init__(self, polygon, length, axis="x", origin=(0.0, 0.0, 0.0), name="prism"):
        self.poly = _polygon_array(polygon, f"prism {name!r}")
        self.length = _positive(length, "length")
        self.ax = _axis(axis)
        self.origin = _vec3(origin, "origin")
        self.name = name

    def bounds(self):
        a, u, v = self.ax
        lo, hi = self.origin.copy(), self.origin.copy()
        hi[a] += self.length
        lo[u], hi[u] = self.origin[u] + self.poly[:, 0].min(), self.origin[u] + self.poly[:, 0].max()
        lo[v], hi[v] = self.origin[v] + self.poly[:, 1].min(), self.origin[v] + self.poly[:, 1].max()
        return lo, hi

    def inside(self, points, device="cpu"):
        p = np.asarray(points, np.float64) - self.origin
        a, u, v = self.ax
        return (p[:, a] >= 0) & (p[:, a] < self.length) & _in_polygon(p[:, u], p[:, v], self.poly)


class PlanWall(Shape):
    """A wall following the polyline ``path`` [(x, y), ...] in plan, ``thickness`` wide (centred
    on the path), from z = ``base`` to ``base + height`` (m)."""

    def __init__(self, path, thickness, height, base=0.0, name="wall"):
        self.path = np.asarray(path, np.float64).reshape(-1, 2)
        if len(self.path) < 2 or not np.all(np.isfinite(self.path)):
            raise ValueError(f"wall {name!r}: path must be at least 2 finite (x, y) points (m)")
        self.half = 0.5 * _positive(thickness, "thickness")
        self.height = _positive(height, "height")
        self.base = float(base)
        self.name = name

    def bounds(self):
        lo = np.array([*(self.path.min(0) - self.half), self.base])
        hi = np.array([*(self.path.max(0) + self.half), self.base + self.height])
        return lo, hi

    def inside(self, points, device="cpu"):
        p = np.asarray(points, np.float64)
        q = p[:, :2]
        best = np.full(len(p), np.inf)
        for a, b in zip(self.path[:-1], self.path[1:]):
            ab = b - a
            t = np.clip(((q - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(q - (a + t[:, None] * ab), axis=1))
        return (best < self.half) & (p[:, 2] >= self.base) & (p[:, 2] < self.base + self.height)


class Channel(Shape):
    """The ground of a channel: everything below the cross-section ``section`` (a polyline of
    (y, z) points, y increasing: from the left bank top over the bed to the right bank top),
    extruded along x from ``x0`` over ``length``, and across ``overbank`` beyond each end of the
    section (the ground continues level there). The ground has no underside: it goes down as far
    as the wall layers need.

    The bed's slope is not built into the ground: a channel is modelled in its own frame (x along
    the bed) with gravity tilted, :func:`channel_gravity`.
    """

    def __init__(self, section, length, x0=0.0, overbank=0.0, depth_below=None, name="channel"):
        s = np.asarray(section, np.float64).reshape(-1, 2)
        if len(s) < 2 or not np.all(np.isfinite(s)):
            raise ValueError(f"channel {name!r}: section must be at least 2 finite (y, z) points (m)")
        if np.any(np.diff(s[:, 0]) <= 0):
            raise ValueError(f"channel {name!r}: section y values must increase strictly (a vertical bank: offset its foot by a "
                             f"fraction of d0); got {s[:, 0].tolist()}")
        self.section = s
        self.length = _positive(length, "length")
        self.x0 = _finite(x0, "x0")
        if _finite(overbank, "overbank") < 0:
            raise ValueError(f"overbank = {overbank!r} is out of range: allowed [0, inf) m")
        self.overbank = float(overbank)
        self.depth_below = depth_below
        self.name = name

    unbounded_below = True

    def ground(self, y):
        """Ground height z(y) (m) of the section, level beyond its ends."""
        return np.interp(y, self.section[:, 0], self.section[:, 1])

    def bounds(self):
        below = self.depth_below if self.depth_below is not None else 0.0
        lo = np.array([self.x0, self.section[0, 0] - self.overbank, self.section[:, 1].min() - below])
        hi = np.array([self.x0 + self.length, self.section[-1, 0] + self.overbank, self.section[:, 1].max()])
        return lo, hi

    def inside(self, points, device="cpu"):
        """Below the ground within the footprint; unbounded below (the builder keeps only the
        layers a wall needs, so the ground's underside is never a wall)."""
        p = np.asarray(points, np.float64)
        lo, hi = self.bounds()
        inb = (p[:, 0] >= lo[0]) & (p[:, 0] < hi[0]) & (p[:, 1] >= lo[1]) & (p[:, 1] < hi[1])
        return inb & (p[:, 2] < self.ground(p[:, 1]))

    def top_width(self):
        return float(self.section[-1, 0] - self.section[0, 0])


def trapezoid_section(bed_width, depth, side_slope, y0=0.0, z0=0.0):
    """A trapezoidal cross-section [(y, z)]: bed ``bed_width`` wide at z0, banks ``depth`` high
    rising 1 vertical in ``side_slope`` horizontal (m)."""
    _positive(bed_width, "bed_width")
    _positive(depth, "depth")
    _finite(y0, "y0")
    _finite(z0, "z0")
    if _finite(side_slope, "side_slope") < 0:
        raise ValueError(f"side_slope = {side_slope!r} is out of range: allowed [0, inf) (horizontal per vertical)")
    run = max(side_slope * depth, 1e-6)
    return [(y0, z0 + depth), (y0 + run, z0), (y0 + run + bed_width, z0), (y0 + 2 * run + bed_width, z0 + depth)]


def channel_gravity(slope, g=9.81):
    """Gravity (m/s^2) in the frame of a bed falling by ``slope`` (rise over run) along +x."""
    th = math.atan(_finite(slope, "slope"))
    if _finite(g, "g") < 0:
        raise ValueError(f"g = {g!r} is out of range: allowed [0, inf) m/s^2")
    return (g * math.sin(th), 0.0, -g * math.cos(th))


def pier(center, width, length, base, top, shape="round", name="pier"):
    """A bridge pier standing from z = base to z = top (m), ``width`` across the flow (y) and
    ``length`` along it (x), centred on ``center`` = (x, y): ``"round"`` (round-nosed: half-circle
    ends of diameter width; a circle when length = width), ``"rectangular"``, or ``"cutwater"``
    (triangular noses, each width/2 long, up- and downstream)."""
    cx, cy = float(center[0]), float(center[1])
    w, L = _positive(width, "width"), _positive(length, "length")
    if top <= base:
        raise ValueError(f"pier {name!r}: top = {top!r} m must be above base = {base!r} m")
    if L < w and shape != "rectangular":
        raise ValueError(f"pier {name!r}: length = {L!r} m must be at least width = {w!r} m for shape {shape!r}")
    if shape == "rectangular":
        poly = [(-0.5 * L, -0.5 * w), (0.5 * L, -0.5 * w), (0.5 * L, 0.5 * w), (-0.5 * L, 0.5 * w)]
    elif shape == "round":
        r, half = 0.5 * w, 0.5 * L - 0.5 * w
        if half <= 0:
            return Cylinder((cx, cy, 0.5 * (base + top)), r, top - base, axis="z", name=name)
        n = 48
        right = [(half + r * math.cos(a), r * math.sin(a)) for a in np.linspace(-math.pi / 2, math.pi / 2, n)]
        left = [(-half + r * math.cos(a), r * math.sin(a)) for a in np.linspace(math.pi / 2, 3 * math.pi / 2, n)]
        poly = right + left
    elif shape == "cutwater":
        nose = 0.5 * w
        half = 0.5 * L - nose
        if half < 0:
            raise ValueError(f"pier {name!r}: a cutwater pier needs length >= 2 x width/2 = {w!r} m")
        poly = [(-half - nose, 0.0), (-half, -0.5 * w), (half, -0.5 * w), (half + nose, 0.0), (half, 0.5 * w), (-half, 0.5 * w)]
    else:
        raise ValueError(f"pier shape = {shape!r}: choose 'round', 'rectangular' or 'cutwater'")
    return Prism(poly, top - base, axis="z", origin=(cx, cy, base), name=name)


class MeshSolid(Shape):
    """A closed triangle mesh (:class:`warpmps.meshes.TriangleMesh`, or a path loaded with
    :func:`warpmps.meshes.load_mesh`), optionally scaled, rotated (x, y, z, w) and moved."""

    def __init__(self, mesh, scale=1.0, rotation=(0.0, 0.0, 0.0, 1.0), translation=(0.0, 0.0, 0.0), name=None, prim_path=None):
        from . import meshes

        if not isinstance(mesh, meshes.TriangleMesh):
            if not isinstance(mesh, (str, os.PathLike)):
                raise ValueError(f"MeshSolid: mesh = {mesh!r} must be a warpmps.meshes.TriangleMesh or a mesh file's path")
            mesh = meshes.load_mesh(mesh, prim_path=prim_path)
        mesh = mesh.transformed(scale=scale, rotation=rotation, translation=translation)
        mesh.check_closed()
        self.mesh = mesh
        self.name = name or mesh.name

    def bounds(self):
        return self.mesh.bounds()

    def inside(self, points, device="cpu"):
        from . import meshes

        return meshes.inside(self.mesh, points, device=device)

    def volume(self):
        return self.mesh.volume()


class Transformed(Shape):
    """``shape`` scaled (about the origin), then rotated by the unit quaternion (x, y, z, w), then
    moved by ``translation`` (m)."""

    def __init__(self, shape, scale=1.0, rotation=(0.0, 0.0, 0.0, 1.0), translation=(0.0, 0.0, 0.0), name=None):
        from .bodies import quat_to_matrix

        self.shape = shape
        if isinstance(scale, (str, bytes, bool)):
            raise ValueError(f"scale = {scale!r} must be a number > 0 or three of them")
        s = np.broadcast_to(np.asarray(scale, np.float64), (3,)).copy()
        if np.any(s <= 0) or not np.all(np.isfinite(s)):
            raise ValueError(f"scale = {scale!r} must be > 0")
        q = np.asarray(rotation, np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0:
            raise ValueError(f"rotation = {rotation!r} must be a non-zero quaternion (x, y, z, w)")
        self.scale, self.rot, self.t = s, quat_to_matrix(q / np.linalg.norm(q)), _vec3(translation, "translation")
        self.name = name or shape.name
        # a ground stays a ground (inside below its bounds) when the rotation keeps z upward
        self.unbounded_below = bool(getattr(shape, "unbounded_below", False) and np.allclose(self.rot[:, 2], (0.0, 0.0, 1.0), atol=1e-9))

    def bounds(self):
        lo, hi = self.shape.bounds()
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        w = (corners * self.scale) @ self.rot.T + self.t
        return w.min(0), w.max(0)

    def inside(self, points, device="cpu"):
        local = ((np.asarray(points, np.float64) - self.t) @ self.rot) / self.scale
        return self.shape.inside(local, device)


class Union(Shape):
    """Points inside any of ``shapes``."""

    def __init__(self, *shapes, name="union"):
        if not shapes:
            raise ValueError("Union needs at least one shape")
        self.shapes, self.name = shapes, name
        self.unbounded_below = any(getattr(s, "unbounded_below", False) for s in shapes)  # a channel in it keeps its ground

    def bounds(self):
        b = [s.bounds() for s in self.shapes]
        return np.min([x[0] for x in b], axis=0), np.max([x[1] for x in b], axis=0)

    def inside(self, points, device="cpu"):
        out = np.zeros(len(points), bool)
        for s in self.shapes:
            out |= s.inside(points, device)
        return out


class HalfSpaceBelow(Shape):
    """z < level (m), within optional bounds: a region 'below a level' for fluid filling."""

    def __init__(self, level, lo=(-np.inf, -np.inf, -np.inf), hi=(np.inf, np.inf, np.inf), name="below"):
        self.level = _finite(level, "level")
        self.lo, self.hi = np.asarray(lo, np.float64).reshape(-1), np.asarray(hi, np.float64).reshape(-1)
        if self.lo.shape != (3,) or self.hi.shape != (3,) or np.any(np.isnan(self.lo)) or np.any(np.isnan(self.hi)) or np.any(self.hi <= self.lo):
            raise ValueError(f"HalfSpaceBelow {name!r}: lo = {lo!r}, hi = {hi!r}: give three bounds each (m, +-inf for none) with hi > lo")
        self.name = name

    def bounds(self):
        hi = self.hi.copy()
        hi[2] = min(hi[2], self.level)
        return self.lo.copy(), hi

    def inside(self, points, device="cpu"):
        p = np.asarray(points, np.float64)
        return np.all((p >= self.lo) & (p < self.hi), axis=1) & (p[:, 2] < self.level)

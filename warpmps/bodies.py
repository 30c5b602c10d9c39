"""Rigid-body shapes made of particles: the paper's drift-wood log, boxes, cylinders, lines.

A :class:`BodyShape` lists particle offsets (m) in the body frame, their kinds (``rigid`` or
``small_rigid``) and diameters (m), and one density (kg/m^3). :meth:`SceneBuilder.add_body`
places a shape in a scene with a position, an orientation (unit quaternion x, y, z, w) and a
velocity. Masses are m_i = rho d_i^3 (the particle volume of eq. 8).

The log (BRIEF section 8, the paper's Fig. 2), along +x with its roots at the +x end:

- trunk: ``trunk_length`` (1.8 m) of cross-sections spaced d0, each the points of a square
  lattice of spacing d0 whose centres lie within ``trunk_diameter`` / 2 (0.4 m across at
  d0 = 0.1 m: a 4 x 4 square without its corners, 12 particles);
- roots: ``roots`` (not stated in the paper; 4 by default, in the diagonal directions where the
  cross-section has no corner particles) of ``root_length`` (0.6 m, measured along the axis), each
  two rows of particles d0 apart, spaced d0 along the root, spreading outward ``root_spread``
  (1/3: one across for three along) from a start radius of one d0 off the axis;
- small particles (``small_ratio`` 0.29 d0) at the midpoints between consecutive particles of each
  root row, so that no particle of another log fits between root particles;
- specific gravity 0.7 (all its particles have density 0.7 rho0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .config import check_range


@dataclass(frozen=True)
class BodyShape:
    points: np.ndarray  # [N, 3] body-frame offsets (m)
    kinds: np.ndarray  # [N] "rigid" | "small_rigid"
    diameters: np.ndarray  # [N] (m)
    density: float  # kg/m^3

    def __post_init__(self):
        pts = np.asarray(self.points, np.float64).reshape(-1, 3)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "kinds", np.asarray(self.kinds).astype(str).reshape(-1))
        object.__setattr__(self, "diameters", np.broadcast_to(np.asarray(self.diameters, np.float64), (len(pts),)).copy())
        if len(pts) == 0:
            raise ValueError("a body needs at least one particle")
        bad = set(self.kinds) - {"rigid", "small_rigid"}
        if bad or len(self.kinds) != len(pts):
            raise ValueError(f"body particle kinds must be 'rigid' or 'small_rigid', one per point (got {sorted(bad)})")
        if not np.all(np.isfinite(pts)):
            raise ValueError("body particle offsets must be finite")
        if np.any(self.diameters <= 0) or not np.all(np.isfinite(self.diameters)):
            raise ValueError("body particle diameters must be finite and > 0 (m)")
        check_range("density", self.density, 0.0, None, lo_open=True)

    @property
    def volume(self):
        """Sum of the particle volumes d_i^3 (m^3)."""
        return float(np.sum(self.diameters**3))


def quat_to_matrix(q):
    """Rotation matrix of the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_axis_angle(axis, angle):
    """Unit quaternion (x, y, z, w) of a rotation by angle (rad) about axis."""
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    s = math.sin(0.5 * angle)
    return np.array([a[0] * s, a[1] * s, a[2] * s, math.cos(0.5 * angle)])


def body_mass_properties(shape: BodyShape):
    """(mass (kg), centre of mass (m, body frame), pseudo-inverse inertia tensor about it (body frame),
    inertia tensor (body frame)).

    I = sum_i m_i (|s_i|^2 1 - s_i s_i^T) over the particles as point masses (eq. 14-15). Its
    pseudo-inverse drops directions whose moment is below 1e-6 of the largest (a body on a line has
    no inertia about that line), so I^+ L never divides by zero.
    """
    m = shape.density * shape.diameters**3
    mass = float(m.sum())
    com = (m[:, None] * shape.points).sum(0) / mass
    s = shape.points - com
    inertia = (m * np.einsum("ij,ij->i", s, s)).sum() * np.eye(3) - np.einsum("i,ij,ik->jk", m, s, s)
    w, vec = np.linalg.eigh(inertia)
    wmax = max(float(w.max()), 0.0)
    inv = np.where(w > 1e-6 * wmax, 1.0 / np.where(w > 0, w, 1.0), 0.0) if wmax > 0 else np.zeros(3)
    inv_inertia = (vec * inv) @ vec.T
    return mass, com, inv_inertia, inertia


def box_shape(size, d, density):
    """A box of particles of diameter d filling size = (lx, ly, lz) (m), centred on the origin."""
    n = [max(1, int(round(float(v) / d))) for v in size]
    axes = [(np.arange(k) - 0.5 * (k - 1)) * d for k in n]
    g = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([a.ravel() for a in g], axis=1)
    return BodyShape(pts, np.full(len(pts), "rigid"), d, density)


def cylinder_shape(radius, length, d, density):
    """A cylinder along x (m): slices spaced d, each the square-lattice points within ``radius``."""
    nx = max(1, int(round(length / d)))
    k = int(math.ceil(radius / d)) + 1
    c = (np.arange(-k, k + 1) + 0.5) * d
    yy, zz = np.meshgrid(c, c, indexing="ij")
    keep = np.hypot(yy, zz) <= radius + 1e-9
    if not np.any(keep):
        raise ValueError(f"radius = {radius} m holds no particle of diameter {d} m")
    sec = np.stack([yy[keep], zz[keep]], axis=1)
    xs = (np.arange(nx) - 0.5 * (nx - 1)) * d
    pts = np.concatenate([np.column_stack([np.full(len(sec), x), sec]) for x in xs])
    return BodyShape(pts, np.full(len(pts), "rigid"), d, density)


def line_shape(count, d, density, direction=(1.0, 0.0, 0.0)):
    """count particles on a line (collinear: a singular inertia tensor), spaced d, centred."""
    e = np.asarray(direction, np.float64)
    e = e / np.linalg.norm(e)
    s = (np.arange(count) - 0.5 * (count - 1)) * d
    return BodyShape(s[:, None] * e[None, :], np.full(count, "rigid"), d, density)


@dataclass(frozen=True)
class LogParams:
    """The drift-wood log (BRIEF section 8); lengths in m, with the paper's values as defaults."""

    d0: float = 0.1
    trunk_length: float = 1.8
    trunk_diameter: float = 0.4
    root_length: float = 0.6
    roots: int = 4
    root_spread: float = 1.0 / 3.0
    small_ratio: float = 0.29
    specific_gravity: float = 0.7

    def __post_init__(self):
        check_range("d0", self.d0, 0.0, None, lo_open=True)
        check_range("trunk_length", self.trunk_length, self.d0, None)
        check_range("trunk_diameter", self.trunk_diameter, self.d0, None)
        check_range("root_length", self.root_length, 0.0, None)
        check_range("roots", self.roots, 0, 12)
        check_range("root_spread", self.root_spread, 0.0, 1.0)
        check_range("small_ratio", self.small_ratio, 0.0, 1.0, lo_open=True)
        check_range("specific_gravity", self.specific_gravity, 0.0, None, lo_open=True)


def log_params_of(params) -> LogParams:
    """The LogParams fields of a scene's parameters (scenes whose Params extend LogParams)."""
    return LogParams(**{f.name: getattr(params, f.name) for f in fields(LogParams)})


def quat_mul(a, b):
    """Hamilton product a b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def log_shape(p: LogParams = LogParams(), rho0=1000.0):
    """The log of :class:`LogParams`: trunk from x = 0 to trunk_length, roots beyond (+x)."""
    d = p.d0
    n = max(1, int(round(p.trunk_diameter / d)))
    c = (np.arange(n) - 0.5 * (n - 1)) * d
    yy, zz = np.meshgrid(c, c, indexing="ij")
    keep = np.hypot(yy, zz) <= 0.5 * p.trunk_diameter + 1e-9
    sec = np.stack([yy[keep], zz[keep]], axis=1)
    nx = max(1, int(round(p.trunk_length / d)))
    pts = [np.column_stack([np.full(len(sec), (i + 0.5) * d), sec]) for i in range(nx)]
    kinds = [np.full(len(sec) * nx, "rigid")]
    diam = [np.full(len(sec) * nx, d)]
    x0 = nx * d
    step = d / math.sqrt(1.0 + p.root_spread**2)  # axial step for a spacing d along the root
    nr = int(round(p.root_length / step)) if p.root_length > 0 else 0
    for k in range(p.roots if nr > 0 else 0):
        phi = math.pi / 4.0 + 2.0 * math.pi * k / p.roots
        radial = np.array([0.0, math.cos(phi), math.sin(phi)])
        tangent = np.array([0.0, -math.sin(phi), math.cos(phi)])
        rows = []
        for side in (-0.5, 0.5):
            ax = (np.arange(nr) + 0.5) * step
            row = (np.column_stack([x0 + ax, np.zeros(nr), np.zeros(nr)])
                   + (d + p.root_spread * ax)[:, None] * radial[None, :] + side * d * tangent[None, :])
            rows.append(row)
            pts.append(row)
            kinds.append(np.full(nr, "rigid"))
            diam.append(np.full(nr, d))
        for row in rows:
            if nr > 1:
                mid = 0.5 * (row[1:] + row[:-1])
                pts.append(mid)
                kinds.append(np.full(len(mid), "small_rigid"))
                diam.append(np.full(len(mid), p.small_ratio * d))
    return BodyShape(np.concatenate(pts), np.concatenate(kinds), np.concatenate(diam), p.specific_gravity * rho0)

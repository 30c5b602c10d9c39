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

from .config import check_fields, check_range, check_vector
from .memory import check_lattice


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
    a = check_vector("axis", axis, unit="direction", nonzero=True)
    check_range("angle", angle)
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
    check_range("d", d, 0.0, None, lo_open=True)
    if len(size) != 3:
        raise ValueError(f"size = {size!r} must be three lengths (m)")
    for v in size:
        check_range("size", v, 0.0, None, lo_open=True)
    check_lattice([float(v) / d for v in size], d, "the box", f"its sides {' x '.join(f'{float(v):g}' for v in size)} m",
                  min(float(v) for v in size))
    n = [max(1, int(round(float(v) / d))) for v in size]
    axes = [(np.arange(k) - 0.5 * (k - 1)) * d for k in n]
    g = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([a.ravel() for a in g], axis=1)
    return BodyShape(pts, np.full(len(pts), "rigid"), d, density)


def cylinder_shape(radius, length, d, density):
    """A cylinder along x (m): slices spaced d, each the square-lattice points within ``radius``."""
    check_range("d", d, 0.0, None, lo_open=True)
    check_range("radius", radius, 0.0, None, lo_open=True)
    check_range("length", length, 0.0, None, lo_open=True)
    check_lattice([length / d, 2 * radius / d, 2 * radius / d], d, "the cylinder", f"length = {length:g} m and radius = {radius:g} m",
                  min(length, 2 * radius))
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
    if isinstance(count, (bool, np.bool_)) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count = {count!r} must be an integer >= 1 (particles on the line)")
    check_range("d", d, 0.0, None, lo_open=True)
    e = check_vector("direction", direction, unit="direction", nonzero=True)
    e = e / np.linalg.norm(e)
    s = (np.arange(count) - 0.5 * (count - 1)) * d
    return BodyShape(s[:, None] * e[None, :], np.full(count, "rigid"), d, density)


@dataclass(frozen=True)
class LogParams:
    """The drift-wood log (BRIEF section 8); lengths in m, with the paper's values as defaults.

    The log lies along +x, its trunk from x = 0 to ``trunk_length`` and its roots beyond (see the
    module docstring and :func:`log_shape`).

    Attributes:
        d0 [m]: particle diameter of the log, the spacing of its lattice.
        trunk_length [m]: length of the trunk along its axis. It is rounded to whole cross-sections
            spaced d0.
        trunk_diameter [m]: diameter of the trunk. Each cross-section holds the square-lattice
            points (spacing d0) whose centres lie within trunk_diameter / 2.
        root_length [m]: length of each root, measured along the log's axis; 0: no roots.
        roots: number of roots, spread evenly around the axis. The paper does not state it; with
            4 they lie in the diagonal directions, where the cross-section has no corner particles.
        root_spread: outward spread of a root per length along the axis. The default 1/3 is one
            across for three along, from a start radius of one d0 off the axis.
        small_ratio: diameter of the small root particles over d0. They sit at the midpoints
            between consecutive particles of each root row, so that no particle of another log
            fits between root particles.
        specific_gravity: density of the log's particles over the water density rho0.
    """

    d0: float = 0.1
    trunk_length: float = 1.8
    trunk_diameter: float = 0.4
    root_length: float = 0.6
    roots: int = 4
    root_spread: float = 1.0 / 3.0
    small_ratio: float = 0.29
    specific_gravity: float = 0.7

    def __post_init__(self):
        check_fields(self)  # types too when built directly, not through make_case
        check_range("d0", self.d0, 0.0, None, lo_open=True)
        k = self._log_scale()
        at = "at least d0" if k == 1.0 else f"at least d0 / scale = {self.d0!r} / {k!r}: the log at scale must be at least d0"
        check_range("trunk_length", self.trunk_length, self.d0 / k, None, set_by=at)
        check_range("trunk_diameter", self.trunk_diameter, self.d0 / k, None, set_by=at)
        check_range("root_length", self.root_length, 0.0, None)
        check_range("roots", self.roots, 0, 12)
        check_range("root_spread", self.root_spread, 0.0, 1.0)
        check_range("small_ratio", self.small_ratio, 0.0, 1.0, lo_open=True)
        check_range("specific_gravity", self.specific_gravity, 0.0, None, lo_open=True)

    def _log_scale(self) -> float:
        """The factor the log is built at (1: at the lengths given; a scaled scene: its scale)."""
        return 1.0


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
    check_lattice([p.trunk_length / d, p.trunk_diameter / d, p.trunk_diameter / d], d, "the log's trunk",  # before any array
                  f"trunk_length = {p.trunk_length:g} m and trunk_diameter = {p.trunk_diameter:g} m", min(p.trunk_length, p.trunk_diameter))
    check_lattice([3 * p.roots * p.root_length * math.sqrt(1.0 + p.root_spread**2) / d], d, "the log's roots",
                  f"root_length = {p.root_length:g} m", min(p.trunk_length, p.trunk_diameter))  # d0 is at most the trunk's sizes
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


def mesh_shape(mesh, d0, density, small_ratio=0.29, small_particles=True, device="cpu", origin=None) -> BodyShape:
    """A rigid body (a log, a piece of debris) from a closed triangle mesh, in the mesh's own frame.

    Rigid particles (kind ``rigid``, diameter ``d0``) sit at the cell centres of a cubic lattice of
    spacing ``d0`` that lie inside ``mesh`` (:func:`warpmps.meshes.inside`, run on ``device``). The
    lattice is ``origin + (i + 1/2) d0`` when ``origin`` (m, [3]) is given; with ``origin=None`` its
    cell centres are symmetric about the mesh's bounding-box centre c along each axis: at c + k d0
    where the box side L rounds to an odd number of d0 (round(L / d0)), at c + (k + 1/2) d0 where it
    rounds to an even one (0 included). A box whose sides are whole multiples of d0 thus gets
    exactly the particles of :func:`box_shape`, and no cell centre comes within d0 / 4 of a
    bounding-box face (where the inside test is undefined).

    Small particles (kind ``small_rigid``, diameter ``small_ratio * d0``; when ``small_particles``):
    one at the midpoint of every lattice-adjacent (6-neighbour) pair of rigid particles (i, i + e_a)
    that are *exposed on the same face*: for some direction n perpendicular to e_a, both neighbour
    cells i + n and i + e_a + n are empty. Both are then surface particles (a surface particle has at
    least one of its 6 neighbour cells empty), and the midpoint lies in the body's surface layer,
    in the gap between two surface particles that another body's small particles (0.29 d0) could
    otherwise slip through; pairs inside the body, or meeting only at a concave edge, get none. On
    a cube of 3 x 3 x 3 cells this gives the 12 in-plane pairs of each of the 6 faces, less the 24
    pairs on the 12 edges counted twice: 48.

    Relation to the paper's rule (BRIEF section 6; :func:`log_shape`): the paper puts small particles
    at the midpoints between consecutive particles of each root row, i.e. between neighbours d0
    apart on a part of the body so thin that each of its particles is exposed. On a lattice body
    one or two particles across (a root built on the lattice) the rule here gives the same midpoints
    along every row, plus the midpoints across the two rows where both are exposed on a common side
    (the paper's roots do not state those); on a bulky body it extends the same idea to every face,
    the parts another body's thin parts can reach.

    ``density`` (kg/m^3) is the body's (every particle has it; masses rho d_i^3). Refuses (ValueError
    naming the mesh, its volume and d0) a mesh that holds no lattice cell, or whose filled volume
    (rigid count * d0^3) is below half the mesh volume: too thin for the lattice at that d0. (A
    mesh thinner than d0 whose lattice layer happens to fall inside it is filled over its volume;
    that is not refused.)
    """
    from . import meshes as _meshes  # noqa: PLC0415  (meshes imports warp; keep this module light)

    d = float(d0)
    check_range("d0", d, 0.0, None, lo_open=True)
    check_range("small_ratio", small_ratio, 0.0, 1.0, lo_open=True)
    if not isinstance(mesh, _meshes.TriangleMesh):
        raise ValueError(f"mesh = {mesh!r} must be a warpmps.meshes.TriangleMesh (load a file with warpmps.meshes.load_mesh)")
    lo, hi = mesh.bounds()
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    if origin is None:
        n = np.round((hi - lo) / d).astype(np.int64)
        o = 0.5 * (lo + hi) + np.where(n % 2 == 1, -0.5, 0.0) * d  # centres o + (i + 1/2) d
    else:
        o = np.asarray(origin, np.float64).reshape(-1)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError(f"mesh {mesh.name!r}: origin = {origin!r} must be three finite numbers (m)")
    # candidate cells: every centre in [lo - d/2, hi + d/2]
    i_min = np.floor((lo - o) / d - 0.5).astype(np.int64)
    i_max = np.ceil((hi - o) / d - 0.5).astype(np.int64)
    span = hi - lo
    check_lattice([float(v) for v in (i_max - i_min + 1)], d, what=f"the body mesh {mesh.name!r}",
                  sizes="the mesh ({} m; drawn in mm and read as m?)".format(" x ".join(f"{v:.4g}" for v in span)),
                  smallest=float(np.min(span)))
    axes = [o[a] + (np.arange(i_min[a], i_max[a] + 1) + 0.5) * d for a in range(3)]
    shape3 = tuple(len(x) for x in axes)
    g = np.meshgrid(*axes, indexing="ij")
    cand = np.stack([x.ravel() for x in g], axis=1)
    occ = _meshes.inside(mesh, cand, device).reshape(shape3)
    count = int(occ.sum())
    vol = float(mesh.volume())
    if count == 0:
        raise ValueError(f"mesh {mesh.name!r} (volume {vol:.4g} m^3) holds no lattice cell at d0 = {d:g} m: "
                         f"too thin for the lattice at d0 = {d:g} m (use a smaller d0 or a thicker mesh)")
    if count * d**3 < 0.5 * vol:
        raise ValueError(f"mesh {mesh.name!r} (volume {vol:.4g} m^3) is too thin for the lattice at d0 = {d:g} m: "
                         f"its {count} cells fill {count * d**3:.4g} m^3, under half the mesh volume")
    rigid = cand[occ.ravel()]
    pts, kinds, diam = [rigid], [np.full(count, "rigid")], [np.full(count, d)]
    if small_particles:
        P = np.pad(occ, 1)  # empty cells around: the rolls below never wrap a filled cell's neighbour

        def nb(arr, axis, step):  # nb(arr, a, s)[i] = arr[i + s e_a]
            return np.roll(arr, -step, axis=axis)

        surface = P & np.any([~nb(P, a, s) for a in range(3) for s in (-1, 1)], axis=0)
        mids = []
        for a in range(3):
            pair = surface & nb(surface, a, 1)  # (i, i + e_a), both surface particles
            exposed = np.zeros_like(P)
            for b in range(3):
                if b == a:
                    continue
                for s in (-1, 1):
                    empty = ~nb(P, b, s)  # cell i + s e_b empty
                    exposed |= empty & nb(empty, a, 1)  # ... and cell i + e_a + s e_b
            idx = np.argwhere(pair & exposed) - 1 + i_min  # lattice indices of i
            e = np.zeros(3)
            e[a] = 0.5
            mids.append(o + (idx + 0.5 + e) * d)
        mids = np.concatenate(mids)
        if len(mids):
            pts.append(mids)
            kinds.append(np.full(len(mids), "small_rigid"))
            diam.append(np.full(len(mids), float(small_ratio) * d))
    return BodyShape(np.concatenate(pts), np.concatenate(kinds), np.concatenate(diam), density)

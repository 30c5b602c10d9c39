"""Closed triangle meshes for scene geometry (walls, piers, obstacles, bodies), in metres.

* :class:`TriangleMesh` -- vertices (float64 [V, 3], m) and triangles (int64 [T, 3]) with a name used
  in every error message; ``volume()`` (m^3, signed, divergence theorem), ``area()`` (m^2),
  ``bounds()``, ``transformed()`` (scale, then rotate, then translate) and ``check_closed()``, which
  refuses a mesh that is not a closed, consistently oriented 2-manifold and flips an inward-facing
  one so that it faces outward.
* Constructors (numpy only): :func:`box_mesh`, :func:`cylinder_mesh`, :func:`sphere_mesh` (icosphere)
  and :func:`extrusion_mesh` (a simple 2D polygon, convex or not, extruded along x, y or z).
* I/O: :func:`load_mesh` reads ``UsdGeom.Mesh`` prims from ``.usd/.usda/.usdc/.usdz`` through pxr
  (world transform and the stage's metersPerUnit applied, so the result is in metres) and
  ``.stl/.obj/.ply/.off/.glb`` through trimesh (optional: ``pip install "warpmps[meshes]"``; these
  files carry no unit, their coordinates are taken as metres). :func:`write_usd_mesh` and
  :func:`write_stl` (binary, numpy only) write a mesh.
* :func:`inside` -- which points lie inside a closed mesh, by the generalised winding number
  evaluated on a Warp device (``kernels/mesh_inside.py``).

Every mesh here is expected to be closed with outward-facing triangles: the right-hand rule on
(v0, v1, v2) gives the outward normal, and ``volume()`` is then positive.
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import math
import os
import pathlib
import warnings

import numpy as np
import warp as wp

from .config import check_vector
from .kernels import mesh_inside as _mesh_inside_kernels

USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")
TRIMESH_EXTENSIONS = (".stl", ".obj", ".ply", ".off", ".glb")
MESH_EXTENSIONS = USD_EXTENSIONS + TRIMESH_EXTENSIONS
_TRIMESH_HINT = 'pip install "warpmps[meshes]"'
MAX_SUBDIVISIONS = 8  # sphere_mesh: 20 * 4^8 = 1.3 M triangles (4 s); each more level is 4x the triangles
MAX_SEGMENTS = 100_000  # cylinder_mesh: 400,000 triangles

__all__ = [
    "MESH_EXTENSIONS",
    "TriangleMesh",
    "box_mesh",
    "cylinder_mesh",
    "extrusion_mesh",
    "inside",
    "load_mesh",
    "sphere_mesh",
    "write_stl",
    "write_usd_mesh",
]


# --------------------------------------------------------------------------------------------
# The mesh
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=False, eq=False)
class TriangleMesh:
    """A triangle mesh in metres.

    Attributes:
        vertices: float64 [V, 3], vertex positions (m).
        triangles: int64 [T, 3], vertex indices of each triangle; for a closed mesh the right-hand
            rule on (v0, v1, v2) gives the outward normal.
        name: names the mesh in every error message.

    Construction converts the arrays and refuses degenerate input (no triangles, non-finite
    vertices, indices out of range) with a ``ValueError``. Closedness is checked by
    :meth:`check_closed` (and by :func:`inside`), not on construction, so an open mesh can still
    be built and inspected. Comparison is by identity (``eq=False``: arrays have no single truth
    value).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    name: str = "mesh"

    def __post_init__(self):
        self.name = str(self.name)
        self._validate()

    def __repr__(self):
        return f"TriangleMesh(name={self.name!r}, vertices={len(self.vertices)}, triangles={len(self.triangles)})"

    def _validate(self):
        """Convert the arrays (float64, int64) and refuse degenerate input, naming the mesh."""
        try:
            v = np.array(self.vertices, dtype=np.float64)
            t = np.array(self.triangles)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"mesh {self.name!r}: vertices/triangles are not numeric arrays ({exc})") from None
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"mesh {self.name!r}: vertices must have shape [V, 3], got {v.shape}")
        if t.size == 0:
            raise ValueError(f"mesh {self.name!r} has no triangles")
        if t.ndim != 2 or t.shape[1] != 3:
            raise ValueError(f"mesh {self.name!r}: triangles must have shape [T, 3], got {t.shape}")
        if not np.issubdtype(t.dtype, np.integer):
            if not (np.issubdtype(t.dtype, np.floating) and np.all(np.isfinite(t)) and np.all(t == np.round(t))):
                raise ValueError(f"mesh {self.name!r}: triangle indices must be integers")
        t = t.astype(np.int64)
        bad = ~np.all(np.isfinite(v), axis=1)
        if bad.any():
            raise ValueError(
                f"mesh {self.name!r} has {int(bad.sum())} non-finite vertices (first: index {int(np.argmax(bad))}, {v[np.argmax(bad)].tolist()})"
            )
        out = (t < 0) | (t >= len(v))
        if out.any():
            k = int(np.argmax(out.any(axis=1)))
            raise ValueError(
                f"mesh {self.name!r}: {int(out.any(axis=1).sum())} triangles index vertices out of range 0..{len(v) - 1} (first: triangle {k}, {t[k].tolist()})"
            )
        self.vertices = v
        self.triangles = t

    # ---- measures -------------------------------------------------------------------------

    def _corners(self):
        v = self.vertices
        t = self.triangles
        return v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]

    def volume(self) -> float:
        """Enclosed volume (m^3) by the divergence theorem: the sum over triangles of the signed
        tetrahedron volumes (c, v0, v1, v2), c the bounding-box centre (taken as origin to reduce
        round-off). Positive for a closed mesh with outward-facing triangles, negative for an
        inward-facing one; meaningful only for a closed mesh."""
        return float(np.sum(self._tet_volumes()))

    def _tet_volumes(self):
        """Each triangle's signed tetrahedron volume (c, v0, v1, v2) (m^3, [T]; see :meth:`volume`)."""
        lo, hi = self.bounds()
        c = 0.5 * (lo + hi)
        a, b, d = (x - c for x in self._corners())
        return np.einsum("ij,ij->i", a, np.cross(b, d)) / 6.0

    def area(self) -> float:
        """Total surface area (m^2)."""
        a, b, c = self._corners()
        return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo[3], hi[3]) of the vertices (m)."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    # ---- transforms -----------------------------------------------------------------------

    def transformed(self, scale=1.0, rotation=(0.0, 0.0, 0.0, 1.0), translation=(0.0, 0.0, 0.0)) -> "TriangleMesh":
        """A new mesh with every vertex mapped to ``R (s * p) + t``: scaled first (``scale`` a float or
        3 floats per axis, non-zero), then rotated by the unit quaternion ``rotation`` = (x, y, z, w)
        (normalised here), then translated by ``translation`` (m). A scale with an odd number of
        negative factors mirrors the mesh; the triangles are then reversed so that they still face
        outward."""
        try:
            s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,)).copy()
        except (TypeError, ValueError):
            raise ValueError(f"mesh {self.name!r}: scale = {scale!r} must be one number or three (per axis)") from None
        if not np.all(np.isfinite(s)) or np.any(s == 0.0):
            raise ValueError(f"mesh {self.name!r}: scale must be finite and non-zero, got {s.tolist()}")
        R = _quat_to_matrix(rotation, self.name)
        tr = check_vector(f"mesh {self.name!r}: translation", translation)
        v = (self.vertices * s) @ R.T + tr
        t = self.triangles.copy()
        if np.prod(np.sign(s)) < 0:
            t = t[:, [0, 2, 1]]
        return TriangleMesh(v, t, self.name)

    # ---- topology -------------------------------------------------------------------------

    def check_closed(self) -> "TriangleMesh":
        """Refuse (``ValueError`` naming the mesh) a mesh that is not a closed, consistently
        oriented 2-manifold: every undirected edge must be used by exactly two triangles,
        traversing it in opposite directions. The message counts the boundary edges (one
        triangle), non-manifold edges (more than two) and mis-oriented edges (two triangles in the
        same direction, e.g. one flipped triangle) and gives one bad edge's vertex coordinates.
        Triangles with a repeated vertex index and meshes enclosing no volume are refused too.

        If the mesh passes but its signed volume is negative (every triangle facing inward), its
        triangles are reversed **in place** so that ``volume() > 0`` afterwards. Then each shell
        (the triangles connected through shared edges) is checked on its own: an inward-facing
        shell inside another shell's material is a cavity and is kept; an inward-facing shell in
        no other shell can only be one whose triangles face the wrong way (a part exported with
        flipped normals, or a USD prim of the other orientation), and its triangles are reversed
        in place, with a warning naming the shell. Self-intersections are not detected.

        Returns the mesh itself.
        """
        self._validate()
        t = self.triangles
        rep = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 2] == t[:, 0])
        if rep.any():
            k = int(np.argmax(rep))
            raise ValueError(
                f"mesh {self.name!r} has {int(rep.sum())} degenerate triangles with a repeated vertex index (first: triangle {k}, {t[k].tolist()})"
            )
        src = t.reshape(-1)
        dst = t[:, [1, 2, 0]].reshape(-1)
        lo = np.minimum(src, dst)
        hi = np.maximum(src, dst)
        nv = np.int64(len(self.vertices))
        key = lo * nv + hi
        _, first, inv, count = np.unique(key, return_index=True, return_inverse=True, return_counts=True)
        direction = np.bincount(inv.reshape(-1), weights=np.where(src < dst, 1.0, -1.0), minlength=len(count))
        boundary = count == 1
        nonmanifold = count > 2
        misoriented = (count == 2) & (direction != 0.0)
        bad = boundary | nonmanifold | misoriented
        if bad.any():
            e = first[int(np.argmax(bad))]
            p, q = self.vertices[lo[e]], self.vertices[hi[e]]
            raise ValueError(
                f"mesh {self.name!r} is not a closed, consistently oriented 2-manifold: "
                f"{int(boundary.sum())} boundary edges (used by one triangle), "
                f"{int(nonmanifold.sum())} non-manifold edges (used by more than two triangles), "
                f"{int(misoriented.sum())} mis-oriented edges (two triangles traversing them the same way); "
                f"e.g. the edge from {p.tolist()} to {q.tolist()} (vertices {int(lo[e])}, {int(hi[e])})"
            )
        vol = self.volume()
        lo_b, hi_b = self.bounds()
        diag = float(np.linalg.norm(hi_b - lo_b))
        shell = self._shells(inv.reshape(-1))
        per_shell = np.bincount(shell, weights=self._tet_volumes())
        # the shells' own volumes, not their signed sum: two equal shells, one facing inward, sum to 0
        if not np.abs(per_shell).sum() > 1e-12 * diag**3:
            raise ValueError(f"mesh {self.name!r} is closed but encloses no volume (signed volume {vol:g} m^3)")
        if vol < 0.0:
            self.triangles = np.ascontiguousarray(t[:, [0, 2, 1]])
        self._orient_shells(inv.reshape(-1))
        after = self.volume()
        if not after > 1e-12 * diag**3:  # cavities as large as their solids
            raise ValueError(f"mesh {self.name!r} is closed but encloses no volume once its shells are oriented "
                             f"(signed volume {after:g} m^3)")
        return self

    def _shells(self, edge_of):
        """Shell label (0, 1, ...) of each triangle: triangles sharing an edge are in one shell.
        edge_of: the edge id of each of the 3 T triangle edges (every edge used exactly twice)."""
        n = len(self.triangles)
        pairs = np.argsort(edge_of, kind="stable").reshape(-1, 2) // 3  # the two triangles of each edge
        label = np.arange(n)
        while True:  # label propagation: each triangle takes the smallest label of its shell
            m = np.minimum(label[pairs[:, 0]], label[pairs[:, 1]])
            new = label.copy()
            np.minimum.at(new, pairs[:, 0], m)
            np.minimum.at(new, pairs[:, 1], m)
            new = new[new]  # pointer jumping: a label's own label
            if np.array_equal(new, label):
                break
            label = new
        return np.unique(label, return_inverse=True)[1]

    def _orient_shells(self, edge_of):
        """Reverse every inward-facing shell that lies in no other shell (see :meth:`check_closed`)."""
        shell = self._shells(edge_of)
        count = int(shell.max()) + 1
        if count == 1:
            return
        vol = np.bincount(shell, weights=self._tet_volumes(), minlength=count)
        for k in np.nonzero(vol < 0.0)[0]:
            mine = shell == k
            point = self.vertices[self.triangles[mine][0, 0]]
            w = _winding_number(point, self.vertices, self.triangles[~mine])
            if w > 0.5:
                continue  # inside another shell's material: a cavity
            self.triangles[mine] = self.triangles[mine][:, [0, 2, 1]]
            corners = self.vertices[self.triangles[mine]].reshape(-1, 3)
            sl, sh = corners.min(0), corners.max(0)
            warnings.warn(f"mesh {self.name!r}: shell {int(k)} ({int(mine.sum())} triangles, from {np.round(sl, 6).tolist()} to "
                          f"{np.round(sh, 6).tolist()} m) faced inward and lies in no other shell, so it is no cavity: its triangles "
                          "were reversed (check the normals of that part where the mesh was made)", stacklevel=3)


def _winding_number(point, vertices, triangles):
    """Generalised winding number of ``point`` with respect to the triangles: the sum of their
    signed solid angles over 4 pi (Van Oosterom and Strackee 1983), 1 inside a closed outward
    shell, 0 outside, -1 inside an inward one (float64)."""
    if not len(triangles):
        return 0.0
    p = vertices[triangles] - np.asarray(point, np.float64)  # [T, 3, 3]
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la
    return float(np.sum(2.0 * np.arctan2(num, den)) / (4.0 * np.pi))


def _quat_to_matrix(q, name):
    """Rotation matrix of the quaternion q = (x, y, z, w), normalised."""
    try:
        q = np.asarray(q, dtype=np.float64).reshape(4)
    except (TypeError, ValueError):
        raise ValueError(f"mesh {name!r}: rotation = {q!r} must be a quaternion of four numbers (x, y, z, w)") from None
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n == 0.0:
        raise ValueError(f"mesh {name!r}: rotation must be a non-zero quaternion (x, y, z, w), got {q.tolist()}")
    x, y, z, w = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# --------------------------------------------------------------------------------------------
# Constructors
# --------------------------------------------------------------------------------------------

_AXES = {"x": 0, "y": 1, "z": 2}


def _axis_frame(axis, name):
    """World indices (iu, iv, iw) of the local axes u, v, w with w along ``axis``: a cyclic
    permutation of (x, y, z), so the frame stays right-handed (u x v = w)."""
    if axis not in _AXES:
        raise ValueError(f"mesh {name!r}: axis must be one of 'x', 'y', 'z', got {axis!r}")
    w = _AXES[axis]
    return (w + 1) % 3, (w + 2) % 3, w


def _to_world(uvw, frame, origin):
    out = np.empty_like(uvw)
    for k, i in enumerate(frame):
        out[:, i] = uvw[:, k]
    return out + np.asarray(origin, dtype=np.float64).reshape(3)


def box_mesh(lo, hi, name="box") -> TriangleMesh:
    """Axis-aligned box from corner ``lo`` to corner ``hi`` (m, hi > lo on every axis): 8 vertices,
    12 outward-facing triangles."""
    lo = check_vector(f"mesh {name!r}: lo", lo)
    hi = check_vector(f"mesh {name!r}: hi", hi)
    if not np.all(hi > lo):
        raise ValueError(f"mesh {name!r}: box needs finite corners with hi > lo on every axis, got lo={lo.tolist()}, hi={hi.tolist()}")
    # vertex k has x from bit 0, y from bit 1, z from bit 2
    v = np.array([[hi[0] if k & 1 else lo[0], hi[1] if k & 2 else lo[1], hi[2] if k & 4 else lo[2]] for k in range(8)])
    t = np.array(
        [
            [0, 2, 3], [0, 3, 1],  # z = lo (normal -z)
            [4, 5, 7], [4, 7, 6],  # z = hi (+z)
            [0, 1, 5], [0, 5, 4],  # y = lo (-y)
            [2, 6, 7], [2, 7, 3],  # y = hi (+y)
            [0, 4, 6], [0, 6, 2],  # x = lo (-x)
            [1, 3, 7], [1, 7, 5],  # x = hi (+x)
        ],
        dtype=np.int64,
    )  # fmt: skip
    return TriangleMesh(v, t, name)


def cylinder_mesh(center, radius, length, axis="z", segments=64, name="cylinder") -> TriangleMesh:
    """Closed cylinder of ``radius`` and ``length`` (m) along ``axis`` ("x", "y" or "z"), centred at
    ``center``: a regular ``segments``-gon prism (vertices on the circle, so its volume is
    ``0.5 segments r^2 sin(2 pi / segments) length``, slightly under pi r^2 length) with its side
    split into two triangles per segment and each cap a fan around the cap's centre."""
    if isinstance(segments, bool) or not isinstance(segments, (int, np.integer)):
        raise ValueError(f"mesh {name!r}: segments = {segments!r} must be an integer >= 3")
    n = int(segments)
    r = float(radius)
    L = float(length)
    if not 3 <= n <= MAX_SEGMENTS:
        raise ValueError(f"mesh {name!r}: segments = {segments} is out of range: allowed 3..{MAX_SEGMENTS} (4 triangles each)")
    center = check_vector(f"mesh {name!r}: center", center)
    if not (r > 0 and L > 0 and np.isfinite(r) and np.isfinite(L)):
        raise ValueError(f"mesh {name!r}: cylinder radius and length must be positive, got {radius}, {length}")
    frame = _axis_frame(axis, name)
    phi = 2.0 * np.pi * np.arange(n) / n
    ring = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
    uvw = np.concatenate(
        [
            np.column_stack([ring, np.full(n, -0.5 * L)]),  # bottom ring 0..n-1
            np.column_stack([ring, np.full(n, 0.5 * L)]),  # top ring n..2n-1
            [[0.0, 0.0, -0.5 * L], [0.0, 0.0, 0.5 * L]],  # cap centres 2n, 2n+1
        ]
    )
    k = np.arange(n)
    k1 = (k + 1) % n
    cb, ct = 2 * n, 2 * n + 1
    t = np.concatenate(
        [
            np.stack([k, k1, n + k1], axis=1),  # side: normal = tangent x w, outward
            np.stack([k, n + k1, n + k], axis=1),
            np.stack([np.full(n, ct), n + k, n + k1], axis=1),  # top cap, +w
            np.stack([np.full(n, cb), k1, k], axis=1),  # bottom cap, -w
        ]
    ).astype(np.int64)
    return TriangleMesh(_to_world(uvw, frame, center), t, name)


def sphere_mesh(center, radius, subdivisions=3, name="sphere") -> TriangleMesh:
    """Icosphere of ``radius`` (m) at ``center``: an icosahedron whose triangles are each split
    into 4 ``subdivisions`` times, every new vertex projected onto the sphere (20 * 4^s triangles).
    All vertices lie on the sphere, so the mesh is inscribed and its volume falls slightly short of
    4/3 pi r^3 (by 0.86 % at s = 3, the shortfall shrinking about 4x per subdivision)."""
    r = float(radius)
    if isinstance(subdivisions, bool) or not isinstance(subdivisions, (int, np.integer)):
        raise ValueError(f"mesh {name!r}: subdivisions = {subdivisions!r} must be an integer >= 0")
    s = int(subdivisions)
    if not (r > 0 and np.isfinite(r)):
        raise ValueError(f"mesh {name!r}: sphere radius must be positive, got {radius}")
    if not 0 <= s <= MAX_SUBDIVISIONS:
        raise ValueError(f"mesh {name!r}: subdivisions = {s} is out of range: allowed 0..{MAX_SUBDIVISIONS} "
                         f"(20 * 4^s triangles: {20 * 4**MAX_SUBDIVISIONS:,} at {MAX_SUBDIVISIONS})")
    center = check_vector(f"mesh {name!r}: center", center)
    g = 0.5 * (1.0 + np.sqrt(5.0))
    v = []
    for a, b in itertools.product((-1.0, 1.0), (-g, g)):
        v += [(a, b, 0.0), (0.0, a, b), (b, 0.0, a)]
    v = np.array(v)
    # the 20 faces: the triples of vertices pairwise at the edge length 2
    d = np.linalg.norm(v[:, None] - v[None], axis=2)
    faces = [f for f in itertools.combinations(range(12), 3) if all(abs(d[i, j] - 2.0) < 1e-9 for i, j in itertools.combinations(f, 2))]
    t = np.array(faces, dtype=np.int64)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) < 0
    t[inward] = t[inward][:, [0, 2, 1]]
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(s):
        edges = np.sort(np.stack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]], axis=1).reshape(-1, 2), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = (len(v) + inv.reshape(-1)).reshape(-1, 3)  # midpoints of edges ab, bc, ca of each face
        v = np.concatenate([v, mid])
        A, B, C = t[:, 0], t[:, 1], t[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        t = np.concatenate(
            [np.stack(x, axis=1) for x in ((A, ab, ca), (B, bc, ab), (C, ca, bc), (ab, bc, ca))]
        )  # each keeps the orientation of its parent
    return TriangleMesh(r * v + np.asarray(center, dtype=np.float64).reshape(3), t, name)


def _polygon(points, name):
    """A simple polygon as float64 [n, 2], counter-clockwise, with repeated, collinear (flat)
    vertices removed; refuses spikes, self-intersections and zero area."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"mesh {name!r}: the polygon must be at least 3 finite (u, v) points, got shape {p.shape}")
    scale = float(np.max(p.max(axis=0) - p.min(axis=0)))
    if not scale > 0:
        raise ValueError(f"mesh {name!r}: the polygon has zero extent")
    changed = True
    while changed and len(p) >= 3:
        changed = False
        nxt = np.roll(p, -1, axis=0)
        same = np.linalg.norm(nxt - p, axis=1) <= 1e-12 * scale
        if same.any():
            p = p[~same]
            changed = True
            continue
        e0 = p - np.roll(p, 1, axis=0)
        e1 = np.roll(p, -1, axis=0) - p
        cr = e0[:, 0] * e1[:, 1] - e0[:, 1] * e1[:, 0]
        flat = np.abs(cr) <= 1e-10 * np.linalg.norm(e0, axis=1) * np.linalg.norm(e1, axis=1)
        if flat.any():
            i = int(np.argmax(flat))
            if np.dot(e0[i], e1[i]) < 0:
                raise ValueError(f"mesh {name!r}: the polygon folds back on itself at vertex {p[i].tolist()}")
            p = np.delete(p, i, axis=0)
            changed = True
    if len(p) < 3:
        raise ValueError(f"mesh {name!r}: the polygon has fewer than 3 distinct, non-collinear vertices")
    q = np.roll(p, -1, axis=0)
    area2 = float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))
    if area2 < 0:
        p = p[::-1].copy()
    # simplicity: no two non-adjacent edges may touch
    n = len(p)
    a, b = p, np.roll(p, -1, axis=0)
    eps = 1e-12 * scale * scale

    def orient(o, x, y):  # sign of the turn o -> x -> y, 0 within eps
        c = (x[..., 0] - o[..., 0]) * (y[..., 1] - o[..., 1]) - (x[..., 1] - o[..., 1]) * (y[..., 0] - o[..., 0])
        return np.where(np.abs(c) <= eps, 0.0, np.sign(c))

    A, B, C, D = a[:, None], b[:, None], a[None], b[None]
    o1, o2, o3, o4 = orient(A, B, C), orient(A, B, D), orient(C, D, A), orient(C, D, B)
    box = np.all((np.minimum(A, B) <= np.maximum(C, D) + 1e-12 * scale) & (np.minimum(C, D) <= np.maximum(A, B) + 1e-12 * scale), axis=2)
    hit = (o1 * o2 <= 0) & (o3 * o4 <= 0) & box
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    hit &= (j > i + 1) & ~((i == 0) & (j == n - 1))
    if hit.any():
        ii, jj = (int(x[0]) for x in np.nonzero(hit))
        raise ValueError(f"mesh {name!r}: the polygon is not simple: edge {p[ii].tolist()}-{b[ii].tolist()} meets edge {p[jj].tolist()}-{b[jj].tolist()}")
    return p


def _ear_clip(p, name):
    """Triangles (CCW, indices into p) of the simple CCW polygon p by ear clipping: repeatedly cut
    off a convex vertex whose triangle holds no other polygon vertex (inside or on it)."""
    scale = float(np.max(p.max(axis=0) - p.min(axis=0)))
    eps = 1e-12 * scale * scale
    idx = list(range(len(p)))
    tris = []

    def cross(o, x, y):
        return (x[..., 0] - o[..., 0]) * (y[..., 1] - o[..., 1]) - (x[..., 1] - o[..., 1]) * (y[..., 0] - o[..., 0])

    while len(idx) > 3:
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = p[i0], p[i1], p[i2]
            if cross(a, b, c) <= eps:
                continue  # reflex or flat vertex: not an ear
            rest = p[[j for j in idx if j not in (i0, i1, i2)]]
            if np.any((cross(a, b, rest) >= -eps) & (cross(b, c, rest) >= -eps) & (cross(c, a, rest) >= -eps)):
                continue
            tris.append((i0, i1, i2))
            del idx[k]
            break
        else:
            raise ValueError(f"mesh {name!r}: the polygon could not be triangulated (is it simple?)")
    tris.append(tuple(idx))
    return np.array(tris, dtype=np.int64)


def extrusion_mesh(polygon_2d, length, axis="x", origin=(0.0, 0.0, 0.0), name="extrusion") -> TriangleMesh:
    """A simple polygon extruded into a closed prism.

    ``polygon_2d`` is a list of (u, v) points (m), either winding, not repeating the first point
    (a repeat is dropped), convex or not (a trapezoid channel cross-section, a pier with
    cutwaters). The local frame is right-handed with w along ``axis``: for axis "x", (u, v) = (y, z);
    for "y", (u, v) = (z, x); for "z", (u, v) = (x, y). The prism spans w = 0 .. ``length`` (> 0) from
    ``origin`` (m), i.e. world = origin + u e_u + v e_v + w e_w. Collinear vertices are dropped
    (they do not change the shape); the caps are triangulated by ear clipping and each side is two
    triangles. Volume = polygon area * length.
    """
    L = float(length)
    if not (L > 0 and np.isfinite(L)):
        raise ValueError(f"mesh {name!r}: extrusion length must be positive, got {length}")
    frame = _axis_frame(axis, name)
    origin = check_vector(f"mesh {name!r}: origin", origin)
    p = _polygon(polygon_2d, name)
    n = len(p)
    cap = _ear_clip(p, name)
    uvw = np.concatenate([np.column_stack([p, np.zeros(n)]), np.column_stack([p, np.full(n, L)])])
    k = np.arange(n)
    k1 = (k + 1) % n
    t = np.concatenate(
        [
            np.stack([k, k1, n + k1], axis=1),  # sides: outward for a CCW polygon
            np.stack([k, n + k1, n + k], axis=1),
            cap + n,  # top (w = length), normal +w
            cap[:, [0, 2, 1]],  # bottom (w = 0), normal -w
        ]
    )
    return TriangleMesh(_to_world(uvw, frame, origin), t, name)


# --------------------------------------------------------------------------------------------
# I/O
# --------------------------------------------------------------------------------------------


def load_mesh(path, prim_path=None, name=None) -> TriangleMesh:
    """Read a triangle mesh, in metres.

    * ``.usd/.usda/.usdc/.usdz`` (pxr): the ``UsdGeom.Mesh`` at ``prim_path`` (or, if that prim is
      not a Mesh, every Mesh beneath it, merged); with ``prim_path=None`` the only Mesh on the stage,
      or **all Mesh prims merged** into one mesh when there are several (instance proxies included).
      Points are taken at the default time, mapped by each prim's local-to-world transform
      (pxr's row-vector convention: p_world = [p, 1] M) and scaled by the stage's metersPerUnit
      (``UsdGeom.GetStageMetersPerUnit``: where the stage does not author it, USD's fallback 0.01, cm).
      Faces of any vertex count become triangle fans (v0, vk, vk+1); ``orientation = leftHanded``
      and mirroring transforms reverse them, so the triangles keep the right-hand rule outward.
      A stage whose ``upAxis`` is Y (Maya, Houdini, many exporters) is turned to warpmps' Z up by
      +90 degrees about x, (x, y, z) -> (x, -z, y); a stage that does not author ``upAxis`` is taken
      as Z up (the warpmps convention, not USD's fallback Y), with a warning.
    * ``.stl/.obj/.ply/.off/.glb`` (trimesh, imported here; ``pip install "warpmps[meshes]"``):
      the file's geometry as one mesh (trimesh merges duplicate vertices, so an STL triangle soup
      becomes a connected mesh); the coordinates are taken as metres. A ``.glb`` is Y up by the
      glTF specification and is turned to Z up as a Y-up USD stage is; the others are taken as Z up.
      Text that is not UTF-8 (a comment or name in Latin-1 or cp1252) is read as Latin-1: the numbers and
      keywords are ASCII, so the geometry is the same (for ``.ply`` only the header is text).

    ``name`` defaults to the file name (with the prim path for a single USD prim). The result is
    validated (finite, indices in range) but not checked for closedness: see
    :meth:`TriangleMesh.check_closed`.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"path = {path!r} must be a mesh file's path (str or pathlib.Path)")
    path = pathlib.Path(path)
    ext = path.suffix.lower()
    allowed = ", ".join(MESH_EXTENSIONS)
    if ext not in MESH_EXTENSIONS:
        raise ValueError(f"cannot load mesh {str(path)!r}: unknown extension {path.suffix!r} (allowed: {allowed})")
    if not path.is_file():
        raise FileNotFoundError(f"mesh file {str(path)!r} not found (allowed extensions: {allowed})")
    if ext in USD_EXTENSIONS:
        return _load_usd(path, prim_path, name)
    if prim_path is not None:
        raise ValueError(f"prim_path = {prim_path!r} picks a prim of a USD file; {str(path)!r} is a {ext} file: leave it out")
    try:
        import trimesh  # noqa: PLC0415  (optional dependency)
    except ImportError as exc:
        raise ImportError(f"loading {path.suffix} meshes ({str(path)!r}) needs trimesh: {_TRIMESH_HINT}") from exc
    try:
        try:
            tm = trimesh.load_mesh(str(path))
        except (ImportError, UnicodeDecodeError) as exc:
            # text that is not UTF-8: trimesh guesses its encoding with the optional charset_normalizer (an
            # ImportError without it), and its PLY header reader decodes UTF-8 only. The numbers and keywords of
            # these formats are ASCII, so any 8-bit reading gives the same geometry: read it as Latin-1
            # (comments and names in cp1252 or Latin-1 from European CAD tools) and hand trimesh UTF-8.
            if isinstance(exc, ImportError) and getattr(exc, "name", None) != "charset_normalizer":
                raise  # another missing optional reader: as it is
            if ext == ".glb":
                raise  # binary glTF: no text to reread (refused below as a damaged file)
            tm = trimesh.load_mesh(io.BytesIO(_latin1_as_utf8(path.read_bytes(), ext)), file_type=ext[1:],
                                   resolver=trimesh.resolvers.FilePathResolver(str(path)))
    except (OSError, ImportError):  # a file that cannot be opened, another missing optional reader: as they are
        raise
    except Exception as exc:  # trimesh's parsers raise KeyError, ValueError, ... on a file that is not what its name says
        raise ValueError(f"cannot read mesh file {str(path)!r} as {ext} (not such a file, or a damaged one): {type(exc).__name__}: {exc}") from None
    if isinstance(tm, trimesh.Scene):
        tm = tm.to_mesh() if hasattr(tm, "to_mesh") else tm.dump(concatenate=True)
    if len(getattr(tm, "faces", ())) == 0:  # trimesh reads a text file that is no mesh (.obj, ASCII .stl) as an empty one
        raise ValueError(f"cannot read mesh file {str(path)!r} as {ext}: it holds no triangles (not such a file, an empty one, "
                         "or a damaged one)")
    v = np.asarray(tm.vertices, dtype=np.float64)
    if ext == ".glb":  # glTF 2.0: +Y up
        v = _y_up_to_z_up(v)
    return TriangleMesh(v, np.asarray(tm.faces, dtype=np.int64), name or path.name)


def _latin1_as_utf8(data: bytes, ext: str) -> bytes:
    """A text mesh file's bytes read as Latin-1 and written as UTF-8 (every byte is a Latin-1 character,
    so this never fails; ASCII is unchanged). For ``.ply`` only the header (to ``end_header``) is text:
    a binary PLY's body is kept byte for byte."""
    if ext == ".ply":
        end = data.find(b"end_header")
        if end >= 0:
            nl = data.find(b"\n", end)
            cut = len(data) if nl < 0 else nl + 1
            return data[:cut].decode("latin-1").encode("utf-8") + data[cut:]
    return data.decode("latin-1").encode("utf-8")


def _y_up_to_z_up(v):
    """Points of a Y-up frame in warpmps' Z-up frame: +90 degrees about x, (x, y, z) -> (x, -z, y)
    (a rotation: the triangles keep their orientation)."""
    return np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)


def _load_usd(path, prim_path, name):
    from pxr import Usd, UsdGeom  # noqa: PLC0415  (pxr is a dependency; imported on use to keep import light)

    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # pxr.Tf.ErrorException: a file USD cannot parse
        # pxr's lines read "Error in 'pxrInternal...' at line N in file F : 'what'": keep the quoted what
        said = [ln.rsplit(" : ", 1)[-1].strip().strip("'") for ln in str(exc).strip().splitlines() if ln.strip()]
        first = said[0] if said else type(exc).__name__
        raise ValueError(f"cannot read mesh file {str(path)!r} as {path.suffix} (not a USD file, or a damaged one): {first}") from None
    if stage is None:
        raise ValueError(f"cannot open USD stage {str(path)!r}")
    if prim_path is not None:
        root = stage.GetPrimAtPath(str(prim_path))
        if not root or not root.IsValid():
            raise ValueError(f"USD file {str(path)!r} has no prim at {str(prim_path)!r}")
        prims = [root] if root.IsA(UsdGeom.Mesh) else [p for p in Usd.PrimRange(root, Usd.TraverseInstanceProxies()) if p.IsA(UsdGeom.Mesh)]
        if not prims:
            raise ValueError(f"USD file {str(path)!r}: prim {str(prim_path)!r} is not a UsdGeom.Mesh and holds none")
    else:
        prims = [p for p in stage.Traverse(Usd.TraverseInstanceProxies()) if p.IsA(UsdGeom.Mesh)]
        if not prims:
            raise ValueError(f"USD file {str(path)!r} holds no UsdGeom.Mesh prim")
    if name is None:
        name = f"{path.name}:{prims[0].GetPath()}" if len(prims) == 1 else path.name
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    if not (math.isfinite(mpu) and mpu > 0.0):  # -1 mirrored the mesh; 0, nan and inf failed later with other messages
        raise ValueError(f"USD file {str(path)!r}: metersPerUnit = {mpu!r} must be a finite number > 0 (metres per stage unit)")
    authored = stage.HasAuthoredMetadata(UsdGeom.Tokens.upAxis)
    up = UsdGeom.GetStageUpAxis(stage)
    if authored and up not in (UsdGeom.Tokens.y, UsdGeom.Tokens.z):
        raise ValueError(f"USD file {str(path)!r}: upAxis = {str(up)!r} is not a USD up axis: allowed 'Y' or 'Z'")
    y_up = authored and up == UsdGeom.Tokens.y
    if not authored:
        warnings.warn(f"USD file {str(path)!r} does not author upAxis: its mesh is taken as Z up (USD's own fallback is Y; "
                      "author upAxis on the stage if the mesh comes in lying on its side)", stacklevel=3)
    time = Usd.TimeCode.Default()
    verts, tris, offset = [], [], 0
    for prim in prims:
        mesh = UsdGeom.Mesh(prim)
        pts = mesh.GetPointsAttr().Get(time)
        counts = mesh.GetFaceVertexCountsAttr().Get(time)
        idx = mesh.GetFaceVertexIndicesAttr().Get(time)
        if pts is None or counts is None or idx is None or len(pts) == 0 or len(counts) == 0:
            raise ValueError(f"mesh {name!r}: USD prim {prim.GetPath()} in {str(path)!r} has no points or faces at the default time")
        pts = np.array(pts, dtype=np.float64).reshape(-1, 3)
        counts = np.array(counts, dtype=np.int64)
        idx = np.array(idx, dtype=np.int64)
        if np.any(counts < 3) or counts.sum() != len(idx):
            raise ValueError(
                f"mesh {name!r}: USD prim {prim.GetPath()} in {str(path)!r} has invalid faceVertexCounts (a face under 3 vertices, or counts not summing to the {len(idx)} indices)"
            )
        # triangle fans: face f (start s_f, count c_f) gives (s, s + k, s + k + 1) for k = 1 .. c_f - 2
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        nt = counts - 2
        s = np.repeat(start, nt)
        k = np.arange(nt.sum()) - np.repeat(np.cumsum(nt) - nt, nt) + 1
        t = np.stack([idx[s], idx[s + k], idx[s + k + 1]], axis=1)
        M = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time), dtype=np.float64)
        pts = pts @ M[:3, :3] + M[3, :3]  # row vectors: p_world = [p, 1] M
        flip = mesh.GetOrientationAttr().Get(time) == UsdGeom.Tokens.leftHanded
        if np.linalg.det(M[:3, :3]) < 0:
            flip = not flip
        if flip:
            t = t[:, [0, 2, 1]]
        verts.append(pts * mpu)
        tris.append(t + offset)
        offset += len(pts)
    v = np.concatenate(verts)
    return TriangleMesh(_y_up_to_z_up(v) if y_up else v, np.concatenate(tris), name)


def write_usd_mesh(path, mesh: TriangleMesh, prim_path="/Mesh", meters_per_unit=1.0):
    """Write ``mesh`` as a ``UsdGeom.Mesh`` at ``prim_path`` on a new stage (``.usd/.usda/.usdc``;
    an existing file is overwritten) with upAxis Z and metersPerUnit ``meters_per_unit``: the
    points are stored in stage units (vertices / meters_per_unit, as float32, USD's point type),
    right-handed, with faceVertexCounts all 3, subdivisionScheme "none" and the extent. The prim's
    top-level ancestor becomes the default prim."""
    from pxr import Sdf, Usd, UsdGeom, Vt  # noqa: PLC0415

    path = pathlib.Path(path)
    if path.suffix.lower() not in (".usd", ".usda", ".usdc"):
        raise ValueError(f"cannot write USD mesh {str(path)!r}: extension must be one of .usd, .usda, .usdc")
    if not isinstance(mesh, TriangleMesh):
        raise ValueError(f"mesh = {mesh!r} must be a warpmps.meshes.TriangleMesh")
    if not (isinstance(prim_path, str) and Sdf.Path.IsValidPathString(prim_path) and Sdf.Path(prim_path).IsAbsolutePath()
            and Sdf.Path(prim_path).IsPrimPath()):
        raise ValueError(f"prim_path = {prim_path!r} must be an absolute USD prim path such as '/Mesh' or '/World/Bridge' "
                         "(letters, digits and _ between the slashes)")
    mpu = float(meters_per_unit)
    if not (mpu > 0 and np.isfinite(mpu)):
        raise ValueError(f"mesh {mesh.name!r}: meters_per_unit must be positive, got {meters_per_unit}")
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    um = UsdGeom.Mesh.Define(stage, Sdf.Path(prim_path))
    pts = (mesh.vertices / mpu).astype(np.float32)
    um.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    um.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(mesh.triangles), 3, dtype=np.int32)))
    um.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.triangles.reshape(-1).astype(np.int32)))
    um.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    um.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    um.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(axis=0), pts.max(axis=0)])))
    top = um.GetPrim()
    while top.GetParent() and top.GetParent().GetPath() != Sdf.Path.absoluteRootPath:
        top = top.GetParent()
    stage.SetDefaultPrim(top)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not stage.GetRootLayer().Export(str(path)):
        raise OSError(f"could not write USD mesh {mesh.name!r} to {str(path)!r}")


def write_stl(path, mesh: TriangleMesh):
    """Write ``mesh`` as binary STL (numpy only): an 80-byte header, the triangle count, then per
    triangle its unit normal (zero for a degenerate one) and three vertices as float32 (metres, STL
    has no unit) and a zero attribute word."""
    if not isinstance(mesh, TriangleMesh):
        raise ValueError(f"mesh = {mesh!r} must be a warpmps.meshes.TriangleMesh")
    if pathlib.Path(path).suffix.lower() != ".stl":
        raise ValueError(f"path = {str(path)!r}: an STL file is named .stl")
    a, b, c = mesh._corners()
    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.divide(nrm, ln, out=np.zeros_like(nrm), where=ln > 0)
    rec = np.zeros(len(mesh.triangles), dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]))
    rec["n"] = nrm
    rec["v"] = np.stack([a, b, c], axis=1)
    header = f"warpmps mesh {mesh.name}".encode("ascii", "replace")[:80].ljust(80, b" ")
    if header.lower().startswith(b"solid"):
        header = b"x" + header[:79]  # a binary STL must not look like ASCII STL
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        f.write(header)
        f.write(np.uint32(len(rec)).tobytes())
        f.write(rec.tobytes())


# --------------------------------------------------------------------------------------------
# Point classification
# --------------------------------------------------------------------------------------------


def inside(mesh: TriangleMesh, points, device="cpu") -> np.ndarray:
    """Boolean mask [N]: which ``points`` (m, [N, 3]) lie inside the closed ``mesh``.

    Checks the mesh with :meth:`TriangleMesh.check_closed` first (refusing an open one and flipping
    an inward-facing one in place), then builds a ``wp.Mesh`` (float32 points, ``support_winding_number``)
    on ``device`` and launches ``kernels/mesh_inside.py``: a point is inside where the generalised
    winding number exceeds 1/2. Coordinates are taken relative to the mesh's bounding-box centre
    before the float32 conversion, to keep round-off small far from the origin. Points exactly on
    (or within float32 round-off of) the surface are undefined: either answer may come back.
    """
    mesh.check_closed()
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"mesh {mesh.name!r}: points must have shape [N, 3], got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"mesh {mesh.name!r}: points must be finite")
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    dev = wp.get_device(device)
    lo, hi = mesh.bounds()
    c = 0.5 * (lo + hi)
    v = mesh.vertices - c
    p = pts - c
    # the nearest face is no farther than the farthest vertex: |p| + max |v| bounds it
    max_dist = 2.0 * (float(np.linalg.norm(p, axis=1).max()) + float(np.linalg.norm(v, axis=1).max())) + 1.0
    wp_points = wp.array(v.astype(np.float32), dtype=wp.vec3, device=dev)
    wp_indices = wp.array(mesh.triangles.reshape(-1).astype(np.int32), dtype=wp.int32, device=dev)
    wmesh = wp.Mesh(points=wp_points, indices=wp_indices, support_winding_number=True)
    wp_query = wp.array(p.astype(np.float32), dtype=wp.vec3, device=dev)
    wp_inside = wp.zeros(len(p), dtype=wp.int32, device=dev)
    wp.launch(
        _mesh_inside_kernels.mesh_inside,
        dim=len(p),
        inputs=[wmesh.id, float(max_dist), wp_query],
        outputs=[wp_inside],
        device=dev,
    )
    return wp_inside.numpy().astype(bool)

"""Rigid bodies from closed triangle meshes (bodies.mesh_shape): lattice filling, mass properties,
the surface small-particle rule, refusal of too-thin meshes, and a mesh body in a scene."""

from __future__ import annotations

import math

import numpy as np
import pytest

from warpmps.bodies import body_mass_properties, box_shape, cylinder_shape, mesh_shape
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.meshes import box_mesh, cylinder_mesh, extrusion_mesh, sphere_mesh

D0 = 0.1
RHO = 700.0


def sorted_points(p):
    p = np.round(np.asarray(p) / (1e-9), 0) * 1e-9  # round-off of the lattice arithmetic
    return p[np.lexsort(p.T[::-1])]


def rigid(shape):
    return shape.points[shape.kinds == "rigid"]


def test_box_mesh_matches_box_shape(device):
    """A box whose sides are whole multiples of d0 holds exactly box_shape's particles (box_shape is
    centred on the origin, mesh_shape keeps mesh coordinates: align the bounding-box centres)."""
    lo, size = np.array([1.0, -2.0, 0.3]), np.array([0.4, 0.3, 0.5])
    mesh = box_mesh(lo, lo + size, name="crate")
    ref = box_shape(size, D0, RHO)
    for kw in ({}, {"origin": lo}):  # the symmetric lattice, and the lattice from the box corner
        s = mesh_shape(mesh, D0, RHO, device=device, **kw)
        pts = rigid(s) - (lo + 0.5 * size)
        assert len(pts) == len(ref.points) == 4 * 3 * 5
        np.testing.assert_allclose(sorted_points(pts), sorted_points(ref.points), atol=1e-9)
        assert np.all(s.diameters[s.kinds == "rigid"] == D0) and s.density == RHO
    bare = mesh_shape(mesh, D0, RHO, small_particles=False, device=device)
    assert set(bare.kinds) == {"rigid"} and len(bare.points) == 60


def test_cylinder_mesh_mass_properties(device):
    """Mass, centre of mass and inertia of a cylinder mesh body (R = 10 d0, L = 12 d0, along x) vs
    the exact solid cylinder.

    Tolerance set by the lattice: each circular slice becomes the cells whose centres lie inside, so
    the filled section differs from the disc only within the one-cell band along the curved side,
    of area 2 pi R d0, i.e. 2 d0 / R = 20 % of the section. Cells entering and leaving that band
    mostly cancel: a sweep over R = 3..10 d0 (steps of d0 / 4) reached at most 0.23 of the band for
    the mass and 0.31 for the transverse moments; we allow a third of it, 2 d0 / (3 R) = 6.7 %, and
    twice that for the moment about the axis, which weighs the band at r = R against the mean
    r^2 = R^2 / 2 (the sweep: at most 0.23 of twice the band). Here the errors are 0.6 %, 1.1 %, 0.7 %.
    (Point masses also miss each cell's own moment d0^2 / 6 per unit mass: 0.3 % of R^2 / 2 here.)
    Symmetry is exact: the centre of mass is the cylinder's centre and I is diagonal."""
    R, L = 1.0, 1.2
    centre = np.array([0.3, -0.2, 0.5])
    mesh = cylinder_mesh(centre, R, L, axis="x", segments=256, name="log_mesh")
    s = mesh_shape(mesh, D0, RHO, small_particles=False, device=device)
    mass, com, _, inertia = body_mass_properties(s)
    m = RHO * math.pi * R**2 * L
    exact = np.array([0.5 * m * R**2, m * (3 * R**2 + L**2) / 12, m * (3 * R**2 + L**2) / 12])
    tol = 2 * D0 / (3 * R)
    assert mass == pytest.approx(m, rel=tol)
    np.testing.assert_allclose(com, centre, atol=1e-9)
    assert np.all(np.abs(np.diag(inertia) / exact - 1) <= np.array([2 * tol, tol, tol])), np.diag(inertia) / exact
    assert np.max(np.abs(inertia - np.diag(np.diag(inertia)))) < 1e-9 * exact.max()


def test_cylinder_mesh_matches_cylinder_shape(device):
    """The lattice of a cylinder mesh (diameter 10 d0: an even count, centres at (k + 1/2) d0 from
    the axis like cylinder_shape's) holds exactly cylinder_shape's particles."""
    mesh = cylinder_mesh((0.0, 0.0, 0.0), 0.5, 1.2, axis="x", segments=256, name="cyl")
    s = mesh_shape(mesh, D0, RHO, small_particles=False, device=device)
    ref = cylinder_shape(0.5, 1.2, D0, RHO)
    assert len(s.points) == len(ref.points)
    np.testing.assert_allclose(sorted_points(s.points), sorted_points(ref.points), atol=1e-9)


def test_small_particles_of_a_cube(device):
    """3 x 3 x 3 cells: 26 surface particles around 1 interior one. Each face has 3 x 2 x 2 = 12
    in-plane adjacent pairs, both exposed on that face; 6 faces give 72, and the 2 pairs along each
    of the 12 edges are exposed on two faces (counted twice, placed once): 72 - 24 = 48. The pairs
    that touch the centre cell are not exposed on a common face and get none."""
    mesh = box_mesh((0.0, 0.0, 0.0), (0.3, 0.3, 0.3), name="cube")
    s = mesh_shape(mesh, D0, RHO, device=device)
    small = s.points[s.kinds == "small_rigid"]
    assert (s.kinds == "rigid").sum() == 27
    assert len(small) == 48
    np.testing.assert_allclose(s.diameters[s.kinds == "small_rigid"], 0.29 * D0)
    # each one halfway between two rigid particles d0 apart, none at the centre cell's pairs
    r = np.linalg.norm(small[:, None] - rigid(s)[None], axis=2)
    assert np.all(np.sum(np.isclose(r, 0.5 * D0), axis=1) == 2)
    assert np.min(np.linalg.norm(small - 0.15, axis=1)) > 0.5 * D0 + 1e-9
    assert len(np.unique(np.round(small, 9), axis=0)) == 48
    s2 = mesh_shape(mesh, D0, RHO, small_ratio=0.35, device=device)
    np.testing.assert_allclose(s2.diameters[s2.kinds == "small_rigid"], 0.35 * D0)


def test_small_particles_of_a_line(device):
    """A 1 x 1 x 5 row of cells (a root on the lattice): the paper's midpoints between consecutive
    particles, 4 of them."""
    mesh = box_mesh((0.0, 0.0, 0.0), (0.5, 0.1, 0.1), name="rod")
    s = mesh_shape(mesh, D0, RHO, device=device)
    small = s.points[s.kinds == "small_rigid"]
    np.testing.assert_allclose(np.sort(small[:, 0]), [0.1, 0.2, 0.3, 0.4], atol=1e-12)
    np.testing.assert_allclose(small[:, 1:], 0.05, atol=1e-12)


def test_thin_meshes_are_refused(device):
    plate = box_mesh((0.0, 0.0, 0.0), (1.0, 1.0, 0.3 * D0), name="thin_plate")
    with pytest.raises(ValueError, match=r"'thin_plate'.*volume.*too thin for the lattice at d0 = 0\.1"):
        mesh_shape(plate, D0, RHO, device=device)
    # a sphere of radius 0.9 d0 with a cell centre at its centre: 1 cell for 3.05 d0^3 of mesh
    ball = sphere_mesh((0.0, 0.0, 0.0), 0.9 * D0, subdivisions=3, name="pebble")
    with pytest.raises(ValueError, match=r"'pebble'.*too thin for the lattice at d0 = 0\.1.*under half"):
        mesh_shape(ball, D0, RHO, device=device, origin=(-0.5 * D0,) * 3)


def test_mesh_body_in_a_scene(device):
    """Two L-shaped mesh bodies (with small particles) a cell apart, added with add_body and
    finalized: the builder's overlap check passes; a third body overlapping one of them is refused."""
    poly = [(0.0, 0.0), (0.4, 0.0), (0.4, 0.1), (0.1, 0.1), (0.1, 0.3), (0.0, 0.3)]
    mesh = extrusion_mesh(poly, 0.6, axis="x", name="bracket")
    shape = mesh_shape(mesh, D0, RHO, device=device)
    assert (shape.kinds == "small_rigid").any()

    def scene(extra=False):
        b = SceneBuilder(D0, device=device)
        b.add_body(shape, (0.0, 0.0, 1.0), name="a")
        b.add_body(shape, (0.7, 0.0, 1.0), name="b")  # 0.6 m long: one d0 gap
        if extra:
            b.add_body(shape, (0.0, 0.0, 1.0 + 0.3 * D0), name="c")  # rigid pairs 0.3 d0 apart
        return b

    model, state = scene().finalize(SolverConfig(sound_speed=10.0), 10.0, device)
    assert {"rigid", "small_rigid"} <= model.kinds_present
    with pytest.raises(ValueError, match="overlap"):
        scene(extra=True).finalize(SolverConfig(sound_speed=10.0), 10.0, device)

"""warpmps.meshes: closed triangle meshes (constructors, closedness, I/O) and the winding-number
inside test (kernels/mesh_inside.py), against exact answers."""

import math
import subprocess
import sys

import numpy as np
import pytest

from warpmps import meshes
from warpmps.meshes import TriangleMesh, box_mesh, cylinder_mesh, extrusion_mesh, load_mesh, sphere_mesh, write_stl, write_usd_mesh

RTOL = 1e-12  # float64 sums of a few hundred terms: round-off ~1e-15 relative, 1e-12 leaves margin
F32 = 1e-6  # files store float32 points: ~6e-8 relative rounding per coordinate, 1e-6 leaves margin

L_SHAPE = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 2.0), (0.0, 2.0)]  # area 3
# a trapezoid channel cross-section with a rectangular notch cut into its bed:
# trapezoid (bottom 0..4, top -1..5, height 2) = 10, minus notch 1.5..2.5 x 0..0.5 = 0.5 -> 9.5
NOTCHED_TRAPEZOID = [(0.0, 0.0), (1.5, 0.0), (1.5, 0.5), (2.5, 0.5), (2.5, 0.0), (4.0, 0.0), (5.0, 2.0), (-1.0, 2.0)]


def shoelace(poly):
    p = np.asarray(poly, dtype=float)
    q = np.roll(p, -1, axis=0)
    return 0.5 * abs(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


# ---- constructors and volumes ---------------------------------------------------------------


def test_box_volume_area_bounds_exact():
    lo, hi = np.array([-1.0, 0.5, 2.0]), np.array([0.25, 3.0, 2.75])
    m = box_mesh(lo, hi, name="tank").check_closed()
    e = hi - lo
    assert len(m.triangles) == 12
    assert m.volume() == pytest.approx(np.prod(e), rel=RTOL)
    assert m.area() == pytest.approx(2 * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0]), rel=RTOL)
    blo, bhi = m.bounds()
    np.testing.assert_array_equal(blo, lo)
    np.testing.assert_array_equal(bhi, hi)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_cylinder_volume_is_exact_polygon_prism(axis):
    r, length, n = 0.3, 1.7, 48
    c = np.array([1.0, -2.0, 0.5])
    m = cylinder_mesh(c, r, length, axis=axis, segments=n, name="pile").check_closed()
    prism = 0.5 * n * r**2 * math.sin(2 * math.pi / n) * length  # regular n-gon area * length, exact
    assert m.volume() == pytest.approx(prism, rel=RTOL)
    k = "xyz".index(axis)
    lo, hi = m.bounds()
    assert hi[k] - lo[k] == pytest.approx(length, rel=RTOL)  # the length lies along the axis
    np.testing.assert_allclose(0.5 * (lo + hi), c, atol=1e-12)  # centred (n even: symmetric ring)


def test_sphere_volume_within_inscribed_polytope_bounds():
    r, c = 0.8, np.array([0.1, 0.2, -0.3])
    exact = 4.0 / 3.0 * math.pi * r**3
    short = {}
    for s in (2, 3):
        m = sphere_mesh(c, r, subdivisions=s, name="ball").check_closed()
        assert len(m.triangles) == 20 * 4**s
        np.testing.assert_allclose(np.linalg.norm(m.vertices - c, axis=1), r, rtol=1e-14)  # on the sphere
        a, b, d = m._corners()
        nrm = np.cross(b - a, d - a)
        h = np.einsum("ij,ij->i", nrm / np.linalg.norm(nrm, axis=1, keepdims=True), a - c)  # centre-to-face-plane
        assert np.all(h > 0)  # every triangle faces outward
        V, A = m.volume(), m.area()
        # V = sum_t A_t h_t / 3 with r_in = min h_t <= h_t < r, so r_in A / 3 <= V < r A / 3, and A < 4 pi r^2
        # (a convex body inside the ball has the smaller surface): a band of 0.45 % at s = 3 around V.
        assert h.min() * A / 3 <= V < r * A / 3 < exact
        assert V == pytest.approx(np.sum(0.5 * np.linalg.norm(nrm, axis=1) * h) / 3, rel=RTOL)  # cone sum, independently
        short[s] = 1.0 - V / exact
    # the icosphere's known undershoot: 0.861 % at s = 3 (a second-order error: about 4x less per level)
    assert 0.0085 < short[3] < 0.0087
    assert 3.8 < short[2] / short[3] < 4.05


def test_extrusion_of_non_convex_polygons_is_closed_with_area_times_length():
    for poly, area in ((L_SHAPE, 3.0), (NOTCHED_TRAPEZOID, 9.5)):
        assert shoelace(poly) == pytest.approx(area, rel=RTOL)
        for winding in (poly, poly[::-1]):
            for axis in "xyz":
                m = extrusion_mesh(winding, 2.5, axis=axis, origin=(1.0, 2.0, 3.0), name="channel").check_closed()
                assert m.volume() == pytest.approx(area * 2.5, rel=RTOL)
                k = "xyz".index(axis)
                lo, hi = m.bounds()
                assert (lo[k], hi[k]) == pytest.approx(((1.0, 2.0, 3.0)[k], (1.0, 2.0, 3.0)[k] + 2.5), rel=RTOL)


def test_extrusion_drops_collinear_and_repeated_points_and_refuses_self_intersection():
    square = [(0, 0), (0.5, 0), (1, 0), (1, 1), (0, 1), (0, 0)]  # a collinear midpoint and a closing repeat
    m = extrusion_mesh(square, 1.0, axis="z", name="sq").check_closed()
    assert len(m.vertices) == 8 and m.volume() == pytest.approx(1.0, rel=RTOL)
    with pytest.raises(ValueError, match="bowtie.*not simple"):
        extrusion_mesh([(0, 0), (1, 1), (1, 0), (0, 1)], 1.0, name="bowtie")


def test_transformed_scale_rotate_translate():
    m = box_mesh((0, 0, 0), (1, 1, 1), name="unit")
    q = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))  # 90 deg about +z: (x, y) -> (-y, x)
    t = m.transformed(scale=(2.0, 1.0, 1.0), rotation=q, translation=(1.0, 2.0, 3.0))
    lo, hi = t.bounds()
    # scaled [0,2]x[0,1]x[0,1] -> rotated [-1,0]x[0,2]x[0,1] -> translated [0,1]x[2,4]x[3,4]
    np.testing.assert_allclose(lo, [0, 2, 3], atol=1e-15)
    np.testing.assert_allclose(hi, [1, 4, 4], atol=1e-15)
    assert t.volume() == pytest.approx(2.0, rel=RTOL)
    mirrored = m.transformed(scale=(-1.0, 1.0, 1.0))  # a mirror reverses the triangles: still outward
    assert mirrored.volume() == pytest.approx(1.0, rel=RTOL)
    np.testing.assert_array_equal(m.vertices, box_mesh((0, 0, 0), (1, 1, 1)).vertices)  # the original is unchanged


# ---- closedness -----------------------------------------------------------------------------


def test_box_with_a_missing_triangle_is_refused_with_its_name():
    m = box_mesh((0, 0, 0), (1, 1, 1), name="leaky_tank")
    open_box = TriangleMesh(m.vertices, m.triangles[1:], name="leaky_tank")
    with pytest.raises(ValueError, match=r"leaky_tank.*3 boundary edges.*e\.g\. the edge from \["):
        open_box.check_closed()


def test_box_with_a_flipped_triangle_is_refused():
    m = box_mesh((0, 0, 0), (1, 1, 1), name="twisted")
    t = m.triangles.copy()
    t[4] = t[4][[0, 2, 1]]
    with pytest.raises(ValueError, match=r"twisted.*0 boundary edges.*0 non-manifold.*3 mis-oriented"):
        TriangleMesh(m.vertices, t, name="twisted").check_closed()


def test_degenerate_input_is_refused_with_the_name():
    v = box_mesh((0, 0, 0), (1, 1, 1)).vertices
    t = box_mesh((0, 0, 0), (1, 1, 1)).triangles
    with pytest.raises(ValueError, match="'empty' has no triangles"):
        TriangleMesh(v, np.zeros((0, 3), dtype=np.int64), name="empty")
    bad = v.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="'nan' has 1 non-finite"):
        TriangleMesh(bad, t, name="nan")
    t2 = t.copy()
    t2[0, 0] = 8
    with pytest.raises(ValueError, match="'range'.*out of range"):
        TriangleMesh(v, t2, name="range")
    t3 = t.copy()
    t3[0, 1] = t3[0, 0]
    with pytest.raises(ValueError, match="'repeat'.*repeated vertex index"):
        TriangleMesh(v, t3, name="repeat").check_closed()


def test_inward_box_is_flipped_to_positive_volume(device):
    m = box_mesh((0, 0, 0), (1, 2, 3), name="inward")
    inward = TriangleMesh(m.vertices, m.triangles[:, ::-1], name="inward")
    assert inward.volume() == pytest.approx(-6.0, rel=RTOL)
    inward.check_closed()
    assert inward.volume() == pytest.approx(6.0, rel=RTOL)
    assert meshes.inside(inward, [[0.5, 1.0, 1.5], [2.0, 1.0, 1.5]], device=device).tolist() == [True, False]


def _merged(*parts, name="parts"):
    """One mesh of several (vertices, triangles) parts."""
    v, t, n = [], [], 0
    for m in parts:
        v.append(m.vertices)
        t.append(m.triangles + n)
        n += len(m.vertices)
    return TriangleMesh(np.concatenate(v), np.concatenate(t), name=name)


def test_a_flipped_shell_beside_another_is_turned_and_a_cavity_is_kept(device):
    """Each shell is oriented on its own. Two piers in one mesh, the second exported with its
    normals flipped: before, the global check passed (each shell consistent with itself, net
    volume > 0) and the flipped pier was 'outside' (winding -1), so it got no particles. It is now
    reversed, with a warning naming it: volume 0.008 + 0.001 m^3 and both inside. A hollow box
    (its inner shell facing inward, inside the outer one) is a real cavity and stays one, with no
    warning: volume 1 - 0.4^3 and the cavity outside."""
    import warnings

    a, b = box_mesh((0, 0, 0), (0.2, 0.2, 0.2)), box_mesh((0.5, 0, 0), (0.6, 0.1, 0.1))
    two = _merged(a, TriangleMesh(b.vertices, b.triangles[:, [0, 2, 1]]), name="two_piers")
    with pytest.warns(UserWarning, match=r"mesh 'two_piers': shell 1 \(12 triangles, from \[0.5, 0.0, 0.0\] to \[0.6, 0.1, 0.1\] m\) faced inward"):
        two.check_closed()
    assert two.volume() == pytest.approx(0.009, rel=RTOL)
    assert meshes.inside(two, [[0.1, 0.1, 0.1], [0.55, 0.05, 0.05], [0.35, 0.05, 0.05]], device=device).tolist() == [True, True, False]
    outer, inner = box_mesh((0, 0, 0), (1, 1, 1)), box_mesh((0.3, 0.3, 0.3), (0.7, 0.7, 0.7))
    hollow = _merged(outer, TriangleMesh(inner.vertices, inner.triangles[:, [0, 2, 1]]), name="hollow")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hollow.check_closed()
    assert hollow.volume() == pytest.approx(1.0 - 0.4**3, rel=RTOL)
    assert meshes.inside(hollow, [[0.5, 0.5, 0.5], [0.1, 0.1, 0.1]], device=device).tolist() == [False, True]
    # two equal piers, one flipped: their signed volumes sum to 0, which was refused as "encloses no
    # volume" before the shells were oriented; now the flipped one is turned: 2 x 0.001 m^3
    c = box_mesh((0.5, 0, 0), (0.6, 0.1, 0.1))
    twins = _merged(box_mesh((0, 0, 0), (0.1, 0.1, 0.1)), TriangleMesh(c.vertices, c.triangles[:, [0, 2, 1]]), name="twins")
    assert twins.volume() == pytest.approx(0.0, abs=1e-15)
    with pytest.warns(UserWarning, match="mesh 'twins': shell 1"):
        twins.check_closed()
    assert twins.volume() == pytest.approx(0.002, rel=RTOL)


def test_winding_number_of_a_box():
    """The solid-angle sum: 1 inside an outward box, -1 inside it reversed, 0 outside (float64
    round-off only)."""
    m = box_mesh((0, 0, 0), (1, 2, 3))
    for point, w in (((0.5, 1.0, 1.5), 1.0), ((0.1, 0.2, 2.9), 1.0), ((2.0, 1.0, 1.5), 0.0), ((-5.0, 7.0, 1.0), 0.0)):
        assert meshes._winding_number(point, m.vertices, m.triangles) == pytest.approx(w, abs=1e-12)
    assert meshes._winding_number((0.5, 1.0, 1.5), m.vertices, m.triangles[:, [0, 2, 1]]) == pytest.approx(-1.0, abs=1e-12)


# ---- inside ---------------------------------------------------------------------------------


def test_inside_box_and_sphere_match_analytic(device):
    rng = np.random.default_rng(7)
    lo, hi = np.array([100.0, -50.0, 7.0]), np.array([101.0, -49.5, 7.25])  # off the origin on purpose
    box = box_mesh(lo, hi, name="block")
    p = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), size=(4000, 3))
    dist = np.min(np.concatenate([np.abs(p - lo), np.abs(p - hi)], axis=1), axis=1)  # to the nearest face plane
    keep = dist > 1e-4  # points on the surface are undefined; float32 coordinates are good to ~1e-5 here
    got = meshes.inside(box, p, device=device)
    want = np.all((p > lo) & (p < hi), axis=1)
    np.testing.assert_array_equal(got[keep], want[keep])
    assert 500 < want[keep].sum() < 3500  # both answers are exercised

    c, r = np.array([0.2, -0.1, 0.3]), 0.5
    ball = sphere_mesh(c, r, subdivisions=3, name="ball")
    a, b, d = ball._corners()
    nrm = np.cross(b - a, d - a)
    r_in = np.min(np.einsum("ij,ij->i", nrm / np.linalg.norm(nrm, axis=1, keepdims=True), a - c))
    q = c + rng.uniform(-1.5 * r, 1.5 * r, size=(4000, 3))
    rq = np.linalg.norm(q - c, axis=1)
    # the icosphere lies between the balls of radius r_in and r: the analytic test holds outside that
    # shell, widened by 1e-4 for the points on (or within float32 round-off of) the surface
    keep = (rq < r_in - 1e-4) | (rq > r + 1e-4)
    got = meshes.inside(ball, q, device=device)
    np.testing.assert_array_equal(got[keep], rq[keep] < r)
    assert 500 < (rq[keep] < r).sum() < 3500


def test_inside_non_convex_extrusion(device):
    rng = np.random.default_rng(3)
    m = extrusion_mesh(L_SHAPE, 1.0, axis="z", name="L")
    p = rng.uniform([-0.5, -0.5, -0.5], [2.5, 2.5, 1.5], size=(3000, 3))
    x, y, z = p.T
    want = (z > 0) & (z < 1) & (x > 0) & (y > 0) & (((x < 2) & (y < 1)) | ((x < 1) & (y < 2)))
    # distance to the nearest of the surface's planes (x, y in {0, 1, 2}, z in {0, 1}): an upper bound on
    # closeness, enough to drop every point within 1e-4 of the surface
    near = np.min(np.abs(np.stack([x, x - 1, x - 2, y, y - 1, y - 2, z, z - 1])), axis=0) <= 1e-4
    got = meshes.inside(m, p, device=device)
    np.testing.assert_array_equal(got[~near], want[~near])
    assert not np.any(got & (x > 1.0 + 1e-4) & (y > 1.0 + 1e-4))  # the L's missing corner is outside
    assert got[~near].sum() > 300  # both answers are exercised


def test_inside_refuses_an_open_mesh(device):
    m = box_mesh((0, 0, 0), (1, 1, 1), name="open_box")
    with pytest.raises(ValueError, match="open_box"):
        meshes.inside(TriangleMesh(m.vertices, m.triangles[:-1], "open_box"), [[0.5, 0.5, 0.5]], device=device)


# ---- I/O ------------------------------------------------------------------------------------


def test_usd_round_trip_with_xform_and_meters_per_unit(tmp_path):
    from pxr import Gf, Usd, UsdGeom

    unit = box_mesh((0, 0, 0), (1, 1, 1), name="unit")
    p1 = tmp_path / "box.usda"
    write_usd_mesh(p1, unit, prim_path="/World/Box")
    stage = Usd.Stage.Open(str(p1))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    world = UsdGeom.Xform.Define(stage, "/World")
    world.AddTranslateOp().Set(Gf.Vec3d(1.0, 2.0, 3.0))
    box = UsdGeom.Xformable(stage.GetPrimAtPath("/World/Box"))
    box.AddOrientOp().Set(Gf.Quatf(math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))  # (w, x, y, z): 90 deg about z
    box.AddScaleOp().Set(Gf.Vec3f(2.0, 1.0, 1.0))  # op order translate(parent), orient, scale: scale first
    stage.GetRootLayer().Save()
    m = load_mesh(p1).check_closed()
    assert "box.usda" in m.name
    lo, hi = m.bounds()
    np.testing.assert_allclose(lo, [0, 2, 3], atol=F32)  # as in test_transformed_scale_rotate_translate
    np.testing.assert_allclose(hi, [1, 4, 4], atol=F32)
    assert m.volume() == pytest.approx(2.0, rel=F32)  # positive: orientation kept through the transform
    q = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    np.testing.assert_allclose(m.vertices, unit.transformed((2, 1, 1), q, (1, 2, 3)).vertices, atol=F32)

    # a second stage in centimetres: points and the translation are in cm, the result in metres
    p2 = tmp_path / "box_cm.usdc"
    write_usd_mesh(p2, unit, prim_path="/Box", meters_per_unit=0.01)
    stage = Usd.Stage.Open(str(p2))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    stored = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/Box")).GetPointsAttr().Get())
    assert stored.max() == pytest.approx(100.0)  # 1 m = 100 stage units
    UsdGeom.Xformable(stage.GetPrimAtPath("/Box")).AddTranslateOp().Set(Gf.Vec3d(250.0, 0.0, 0.0))
    stage.GetRootLayer().Save()
    m2 = load_mesh(p2, prim_path="/Box")
    np.testing.assert_allclose(m2.vertices, unit.vertices + [2.5, 0.0, 0.0], atol=F32)
    assert m2.volume() == pytest.approx(1.0, rel=F32)


def test_usd_quads_left_handed_and_merged_prims(tmp_path):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(tmp_path / "quads.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)  # unauthored, USD falls back to 0.01 (centimetres)
    cube = UsdGeom.Mesh.Define(stage, "/Cube")
    v = box_mesh((0, 0, 0), (1, 1, 1)).vertices
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]  # outward, right-handed
    cube.CreatePointsAttr(v.tolist())
    cube.CreateFaceVertexCountsAttr([4] * 6)
    cube.CreateFaceVertexIndicesAttr([i for q in quads for i in q[::-1]])  # reversed ...
    cube.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)  # ... and declared left-handed: still outward
    other = UsdGeom.Mesh.Define(stage, "/Other")
    other.CreatePointsAttr((v * 0.5 + 3.0).tolist())
    other.CreateFaceVertexCountsAttr([4] * 6)
    other.CreateFaceVertexIndicesAttr([i for q in quads for i in q])
    stage.GetRootLayer().Save()
    cube_only = load_mesh(tmp_path / "quads.usda", prim_path="/Cube")
    assert len(cube_only.triangles) == 12  # quads as 2-triangle fans
    assert cube_only.volume() == pytest.approx(1.0, rel=RTOL)  # before any flip by check_closed
    cube_only.check_closed()
    both = load_mesh(tmp_path / "quads.usda").check_closed()  # no prim_path, two Mesh prims: merged
    assert both.volume() == pytest.approx(1.0 + 0.125, rel=RTOL)


def test_a_y_up_stage_and_a_glb_come_in_z_up(tmp_path):
    """A pier 3 m tall along +Y in a Y-up USD stage, and in a .glb (Y up by the glTF
    specification), loads 3 m tall along +Z: (x, y, z) -> (x, -z, y), volume kept positive.
    Before, both came in lying on their side (z extent 1 m). A stage with no upAxis is taken as
    Z up, with a warning."""
    from pxr import Usd, UsdGeom

    pier = box_mesh((0, 0, 0), (1, 3, 2), name="pier")  # 3 m along y (up in a Y-up file)
    p = tmp_path / "pier_yup.usda"
    write_usd_mesh(p, pier, prim_path="/Pier")
    stage = Usd.Stage.Open(str(p))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.GetRootLayer().Save()
    m = load_mesh(p).check_closed()
    lo, hi = m.bounds()
    np.testing.assert_allclose(lo, [0, -2, 0], atol=F32)
    np.testing.assert_allclose(hi, [1, 0, 3], atol=F32)
    assert m.volume() == pytest.approx(6.0, rel=F32)
    stage = Usd.Stage.CreateNew(str(tmp_path / "no_axis.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    mesh = UsdGeom.Mesh.Define(stage, "/Pier")
    mesh.CreatePointsAttr(pier.vertices.tolist())
    mesh.CreateFaceVertexCountsAttr([3] * len(pier.triangles))
    mesh.CreateFaceVertexIndicesAttr(pier.triangles.ravel().tolist())
    stage.GetRootLayer().Save()
    with pytest.warns(UserWarning, match="does not author upAxis: its mesh is taken as Z up"):
        m = load_mesh(tmp_path / "no_axis.usda")
    np.testing.assert_allclose(m.bounds()[1], [1, 3, 2], atol=F32)
    trimesh = pytest.importorskip("trimesh")
    trimesh.Trimesh(pier.vertices, pier.triangles, process=False).export(str(tmp_path / "pier.glb"))
    g = load_mesh(tmp_path / "pier.glb").check_closed()
    np.testing.assert_allclose(g.bounds()[0], [0, -2, 0], atol=F32)
    np.testing.assert_allclose(g.bounds()[1], [1, 0, 3], atol=F32)
    assert g.volume() == pytest.approx(6.0, rel=F32)


def test_stl_round_trip_through_trimesh(tmp_path):
    pytest.importorskip("trimesh")
    ball = sphere_mesh((0.5, -1.0, 2.0), 0.3, subdivisions=2, name="ball")
    path = tmp_path / "ball.stl"
    write_stl(path, ball)
    assert path.stat().st_size == 84 + 50 * len(ball.triangles)  # binary STL layout
    m = load_mesh(path, name="ball_stl").check_closed()  # trimesh welds the triangle soup back together
    assert m.name == "ball_stl"
    assert len(m.vertices) == len(ball.vertices) and len(m.triangles) == len(ball.triangles)
    assert m.volume() == pytest.approx(ball.volume(), rel=F32)
    assert m.area() == pytest.approx(ball.area(), rel=F32)


@pytest.mark.parametrize("fmt", ["obj", "off", "ascii_stl", "ascii_ply", "binary_ply"])
def test_text_in_latin1_loads(tmp_path, fmt):
    """A mesh file whose comment or name is Latin-1 (a European CAD tool's "Bruecke" with a u-umlaut byte
    0xfc, not UTF-8): trimesh needed the optional charset_normalizer for it (the .ply header reader
    refused it outright). The geometry is ASCII, so the box comes in whole: its volume and bounds are
    exact (a 1 x 2 x 3 m box at (4, 5, 6); integers, no round-off)."""
    pytest.importorskip("trimesh")
    import struct

    box = box_mesh((4, 5, 6), (5, 7, 9))
    v, t = box.vertices, box.triangles
    words = "Br\xfccke \xfcber den Bach"
    num = lambda xs: " ".join(f"{float(x):g}" for x in xs)  # noqa: E731
    if fmt == "obj":
        text = f"# {words}\no {words}\n" + "".join(f"v {num(p)}\n" for p in v) + "".join(f"f {num(tri + 1)}\n" for tri in t)
    elif fmt == "off":
        text = f"OFF\n# {words}\n{len(v)} {len(t)} 0\n" + "".join(f"{num(p)}\n" for p in v) + "".join(f"3 {num(tri)}\n" for tri in t)
    elif fmt == "ascii_stl":
        facets = "".join("facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {num(v[k])}\n" for k in tri) + "endloop\nendfacet\n" for tri in t)
        text = f"solid {words}\n{facets}endsolid {words}\n"
    head = (f"ply\nformat {'ascii' if fmt == 'ascii_ply' else 'binary_little_endian'} 1.0\ncomment {words}\nelement vertex {len(v)}\n"
            f"property float x\nproperty float y\nproperty float z\nelement face {len(t)}\nproperty list uchar int vertex_indices\nend_header\n")
    if fmt == "ascii_ply":
        text = head + "".join(f"{num(p)}\n" for p in v) + "".join(f"3 {num(tri)}\n" for tri in t)
    ext = {"ascii_stl": "stl", "ascii_ply": "ply", "binary_ply": "ply"}.get(fmt, fmt)
    path = tmp_path / f"bruecke.{ext}"
    if fmt == "binary_ply":  # the body stays binary: only the header is text
        body = np.asarray(v, np.float32).tobytes() + b"".join(struct.pack("<B3i", 3, *map(int, tri)) for tri in t)
        path.write_bytes(head.encode("latin-1") + body)
    else:
        path.write_bytes(text.encode("latin-1"))
    with pytest.raises(UnicodeDecodeError):
        path.read_bytes().decode("utf-8")  # the file is not UTF-8 (else the test would not test the fallback)
    m = load_mesh(path).check_closed()
    assert m.volume() == pytest.approx(6.0, rel=1e-12)  # integers: the exact volume
    np.testing.assert_array_equal(m.vertices.min(axis=0), [4, 5, 6])
    np.testing.assert_array_equal(m.vertices.max(axis=0), [5, 7, 9])


def test_a_missing_optional_reader_is_named_not_called_damage(tmp_path, monkeypatch):
    """An ImportError of another optional reader than charset_normalizer comes through as it is (it names
    what to install), and a .glb that is not UTF-8 where text is expected is not reread as Latin-1 (it
    is binary): refused as a damaged file."""
    trimesh = pytest.importorskip("trimesh")
    path = tmp_path / "pier.glb"
    path.write_bytes(b"glTF\x02\x00\x00\x00")

    def missing(*args, **kwargs):
        exc = ModuleNotFoundError("No module named 'some_reader'")
        exc.name = "some_reader"
        raise exc

    monkeypatch.setattr(trimesh, "load_mesh", missing)
    with pytest.raises(ModuleNotFoundError, match="some_reader"):
        load_mesh(path)
    calls = []

    def not_utf8(*args, **kwargs):
        calls.append(args)
        raise UnicodeDecodeError("utf-8", b"\xfc", 0, 1, "invalid start byte")

    monkeypatch.setattr(trimesh, "load_mesh", not_utf8)
    with pytest.raises(ValueError, match=r"cannot read mesh file .*pier\.glb' as \.glb \(not such a file, or a damaged one\)"):
        load_mesh(path)
    assert len(calls) == 1  # read once, not again as Latin-1


def test_load_mesh_errors(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"model\.fbx.*allowed: .*\.usd.*\.stl"):
        load_mesh(tmp_path / "model.fbx")
    with pytest.raises(FileNotFoundError, match=r"missing\.stl.*allowed extensions"):
        load_mesh(tmp_path / "missing.stl")
    write_stl(tmp_path / "box.stl", box_mesh((0, 0, 0), (1, 1, 1)))
    monkeypatch.setitem(sys.modules, "trimesh", None)  # as if trimesh were not installed
    with pytest.raises(ImportError, match=r'pip install "warpmps\[meshes\]"'):
        load_mesh(tmp_path / "box.stl")


def test_import_does_not_load_trimesh():
    code = "import sys, warpmps.meshes; assert 'trimesh' not in sys.modules, 'trimesh imported'"
    subprocess.run([sys.executable, "-c", code], check=True)

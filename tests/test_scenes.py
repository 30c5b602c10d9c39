"""The public scene API (issue 15): user scenes, scene files, solids and water from geometry and
meshes, the Recorder, and the built-in cases written on the API with unchanged particle sets."""

import hashlib
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

import h5py
import numpy as np
import pytest

import warpmps
from warpmps import geometry as G
from warpmps import meshes
from warpmps.builder import SceneBuilder
from warpmps.cli import main
from warpmps.config import ConfigError

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def _particles(shape, d, device, **kw):
    b = SceneBuilder(d, device=device)
    b.add_solid(shape, **kw)
    b.build_solids()
    return np.concatenate(b._x), np.concatenate(b._kind)


# ---------------------------------------------------------------------------------- geometry

@pytest.mark.parametrize("fmt", ["usda", "stl"])
def test_box_and_cylinder_meshes_give_the_primitives_particles(tmp_path, device, fmt):
    """A box and a cylinder read from USD and STL files fill exactly the lattice cells of the
    primitives (same positions, same wall/dummy kinds, same order)."""
    if fmt == "stl":
        pytest.importorskip("trimesh")
    d = 0.05
    write = meshes.write_usd_mesh if fmt == "usda" else meshes.write_stl
    box = meshes.box_mesh((0.0, -0.1, 0.0), (0.5, 0.3, 0.25), name="box")
    write(str(tmp_path / f"box.{fmt}"), box)
    x1, k1 = _particles(G.Box((0.0, -0.1, 0.0), (0.5, 0.3, 0.25)), d, device)
    x2, k2 = _particles(G.MeshSolid(str(tmp_path / f"box.{fmt}")), d, device)
    assert len(x1) > 100 and np.array_equal(x1, x2) and np.array_equal(k1, k2)

    # cylinder: a 512-gon deviates from the circle by r (1 - cos(pi/512)) = 4e-6 m; the test holds
    # only where no cell centre lies within that band of the surface, which is checked first
    r, length = 0.23, 0.4
    c = (0.0, 0.0, 0.0)
    xs = (np.arange(-8, 8) + 0.5) * d
    radial = np.hypot(*np.meshgrid(xs, xs))
    assert np.min(np.abs(radial - r)) > 1e-4
    cyl = meshes.cylinder_mesh(c, r, length, axis="z", segments=512, name="cyl")
    write(str(tmp_path / f"cyl.{fmt}"), cyl)
    x1, k1 = _particles(G.Cylinder(c, r, length, axis="z"), d, device)
    x2, k2 = _particles(G.MeshSolid(str(tmp_path / f"cyl.{fmt}")), d, device)
    assert len(x1) > 100 and np.array_equal(x1, x2) and np.array_equal(k1, k2)


def test_sphere_mesh_fill_volume(device):
    """Water filling a sphere mesh: the filled volume N d0^3 is within one lattice cell layer of
    the exact sphere, |V_fill - V| < A d0 / 2 (A the sphere's area: the lattice cuts the surface
    within half a cell either way), and the equivalent radius within 0.1 d0 of r."""
    r, d = 0.3, 0.05
    b = SceneBuilder(d, device=device)
    b.add_fluid(G.MeshSolid(meshes.sphere_mesh((0.0, 0.0, 0.0), r, subdivisions=5)))
    b.build_solids()
    v_fill, v = b.count * d**3, 4.0 / 3.0 * np.pi * r**3
    assert abs(v_fill - v) < 4 * np.pi * r**2 * d / 2
    assert abs((3 * v_fill / (4 * np.pi)) ** (1 / 3) - r) < 0.1 * d


def test_open_and_thin_meshes_are_refused(device):
    box = meshes.box_mesh((0, 0, 0), (0.4, 0.4, 0.4), name="leaky_box")
    leaky = meshes.TriangleMesh(box.vertices, box.triangles[:-1], name="leaky_box")
    with pytest.raises(ValueError, match="leaky_box"):
        G.MeshSolid(leaky)
    plate = meshes.box_mesh((0.0, 0.0, 0.005), (0.5, 0.5, 0.02), name="thin_plate")  # 0.3 d0 thick, between cell centres
    b = SceneBuilder(0.05, device=device)
    b.add_solid(G.MeshSolid(plate))
    with pytest.raises(ValueError, match="thin_plate.*too thin"):
        b.build_solids()
    slab = meshes.box_mesh((0.0, 0.0, 0.0), (0.5, 0.5, 0.04), name="half_slab")  # 0.8 d0: one cell row of two
    b = SceneBuilder(0.05, device=device)
    b.add_solid(G.MeshSolid(slab))
    b.build_solids()  # holds one layer of cells (0.025 centres): 0.0125 m^3 of 0.01 m^3, accepted
    assert b.count == 100


def test_channel_piers_and_layers(device):
    """A trapezoidal channel with a round and a cutwater pier: walls on every wetted face, dummy
    layers beneath, nothing deeper; each pier's cells follow its plan area."""
    d = 0.05
    sec = G.trapezoid_section(0.6, 0.3, 1.0)
    b = SceneBuilder(d, device=device)
    b.add_solid(G.Channel(sec, 1.0), name="channel")
    b.add_solid(G.pier((0.5, 0.45), 0.1, 0.3, 0.0, 0.3, shape="round", name="round"))
    b.add_solid(G.pier((0.5, 0.8), 0.1, 0.3, 0.0, 0.3, shape="cutwater", name="cut"))
    b.add_fluid(G.Box((0.0, 0.0, 0.0), (1.0, 1.2, 0.2)))
    b.build_solids()
    x, k = np.concatenate(b._x), np.concatenate(b._kind)
    lo, hi = b.solids["channel"]
    ground = x[lo:hi]
    # every ground particle lies within 3 cells (Chebyshev, 3 layers) below the bed surface
    assert np.all(ground[:, 2] < G.Channel(sec, 1.0).ground(ground[:, 1]))
    assert set(b.solids) == {"channel", "round", "cut"}
    fluid = x[k == 0]
    assert len(fluid) > 0 and np.all(fluid[:, 2] >= G.Channel(sec, 1.0).ground(fluid[:, 1]))  # a centre on the bank line is open
    # plan areas: round-nosed 0.2 x 0.1 + pi 0.05^2, cutwater 0.2 x 0.1 + 0.1 x 0.05; a 6-cell-high pier,
    # minus the cells below the bed (owned by the channel): compare the columns over the bed with the area / d^2 within 30 %
    for name, area in (("round", 0.2 * 0.1 + np.pi * 0.05**2), ("cut", 0.2 * 0.1 + 0.1 * 0.05)):
        a, e = b.solids[name]
        cols = {tuple(np.round(p[:2] / d, 3)) for p in x[a:e]}
        assert abs(len(cols) * d * d - area) < 0.3 * area, (name, len(cols) * d * d, area)
    with pytest.raises(ValueError, match="pier shape"):
        G.pier((0, 0), 0.1, 0.3, 0.0, 0.3, shape="oval")


def test_a_channel_inside_a_union_or_moved_keeps_its_bed_layers(device):
    """A Channel is solid below its bounds (its ground); a Union holding it, or the channel moved
    or turned about z, is too, so the bed keeps its wall and dummy layers. Before, both lost the
    flag: one wall layer under the bed and no dummies, and the bed's number density too low.
    The channel's particles must be the same set (moved by the translation) in every form;
    turned about x the channel is no longer a ground."""
    from warpmps.kernels.common import DUMMY

    d = 0.05
    sec = G.trapezoid_section(0.6, 0.3, 1.0)

    def particles(shape):
        b = SceneBuilder(d, device=device)
        b.add_solid(shape, name="channel")
        b.build_solids()
        x, k = np.concatenate(b._x), np.concatenate(b._kind)
        return {tuple(v) for v in np.round(x / d, 3)}, {tuple(v) for v in np.round(x[k == DUMMY] / d, 3)}  # all, dummies

    ch = G.Channel(sec, 1.0)
    alone, dummies = particles(ch)
    assert dummies, "the channel alone has dummy layers under its bed"
    weir = G.Box((0.9, 0.0, 0.0), (1.0, 1.2, 0.05))
    union, _ = particles(G.Union(ch, weir))
    assert alone <= union, "every particle of the channel alone is in the union"
    moved, _ = particles(G.Transformed(ch, translation=(2 * d, 0.0, 0.0)))
    assert moved == {(a + 2.0, b, c) for a, b, c in alone}
    assert G.Transformed(ch, rotation=(0.0, 0.0, np.sin(0.2), np.cos(0.2))).unbounded_below
    assert not G.Transformed(ch, rotation=(np.sin(0.2), 0.0, 0.0, np.cos(0.2))).unbounded_below


# ---------------------------------------------------------------------------------- scene API

@dataclass(frozen=True)
class PoolParams:
    d0: float = 0.04
    depth: float = 0.16


class Pool(warpmps.Scene):
    name = "pool_test"
    description = "still water in a box (test)"
    Params = PoolParams
    run_defaults = {"duration": 0.02, "output_interval": 0.01}

    def reference_speed(self, p, solver):
        return (2 * 9.81 * p.depth) ** 0.5

    def build(self, b, p, solver):
        b.add_fluid(G.Box((0, 0, 0), (0.24, 0.24, p.depth)))
        b.add_solid(G.Box((-0.12, -0.12, -0.12), (0.36, 0.36, 0.0)), name="floor")
        b.add_tank((0, 0, 0.0), (0.24, 0.24, p.depth + 0.12))
        b.add_diagnostic(warpmps.diagnostics.WaterLevel("level", [(0.12, 0.12, 0.0)], 0.06, 1.0))


def test_a_mesh_drawn_in_millimetres_is_refused_with_the_unit_named(tmp_path):
    """An STL pier 0.4 m wide drawn in millimetres is read as 400 m: the lattice at d0 = 0.02 m is
    refused before it is built, the message giving the box's size, the mesh and the unit to scale by."""
    path = tmp_path / "pier_mm.stl"
    meshes.write_stl(path, meshes.box_mesh((0.0, 0.0, 0.0), (400.0, 400.0, 1200.0)))
    b = SceneBuilder(0.02, device="cpu")
    b.add_solid(G.MeshSolid(str(path)))
    with pytest.raises(ConfigError, match=r"the solids' bounding box \(400 x 400 x 1200 m\).* 'pier_mm.stl', is 1200 m across.*scale=0.001"):
        b.build_solids()
    b = SceneBuilder(0.02, device="cpu")
    b.add_solid(G.MeshSolid(str(path), scale=0.001))  # the same file in metres builds
    b.build_solids()
    assert len(b._x) > 0


def test_user_scene_with_overlapping_solids_is_refused():
    with pytest.raises(ValueError, match="overlap"):  # the tank's floor overlaps the solid floor: refused before any run
        warpmps.Simulation(Pool, device="cpu")


class Pool2(Pool):
    name = "pool2_test"

    def build(self, b, p, solver):
        b.add_fluid_block((0, 0, 0), (0.24, 0.24, p.depth))
        b.add_tank((0, 0, 0), (0.24, 0.24, p.depth + 0.12))
        b.add_diagnostic(warpmps.diagnostics.WaterLevel("level", [(0.12, 0.12, 0.0)], 0.06, 1.0))


class PoolNotes(Pool2):
    name = "pool_notes_test"

    def build(self, b, p, solver):
        super().build(b, p, solver)
        b.attrs["notes"] = {"operator": "me", "flume": 3}  # metadata the run file cannot store as an attribute
        b.attrs["flume"] = 3


def test_a_scene_attribute_the_run_file_cannot_store_is_refused_before_any_work(tmp_path):
    """Before, a dict in attrs built and started, then failed at the first checkpoint with h5py's
    TypeError and no run file at all."""
    with pytest.raises(ConfigError, match=r"case 'pool_notes_test': attrs\['notes'\] = \{'operator': 'me', 'flume': 3\} cannot be stored "
                                          r"in the run file .*allowed: a number, a string, a flag or an array of numbers"):
        warpmps.Simulation(PoolNotes, device="cpu")


def test_scene_classes_instances_and_register_case(capsys):
    sim = warpmps.Simulation(Pool2, device="cpu", depth=0.12)
    sim.run()
    assert sim.series_array("level")[0] == pytest.approx(0.12, abs=0.5 * 0.04)  # the volume gauge within half a particle
    warpmps.register_case("pool_registered", Pool2())
    try:
        assert main(["cases"]) == 0
        assert "pool_registered" in capsys.readouterr().out
        assert warpmps.Simulation("pool_registered", device="cpu").case.name == "pool_registered"
        with pytest.raises(ConfigError, match="exists already"):
            warpmps.register_case("pool_registered", Pool())
    finally:
        warpmps.unregister_case("pool_registered")
    with pytest.raises(ConfigError, match="Params"):
        class Bad(warpmps.Scene):
            name = "bad"

            def build(self, b, p, solver):
                pass
        warpmps.Simulation(Bad, device="cpu")
    with pytest.raises(ConfigError, match="unknown parameter 'depht'"):
        warpmps.Simulation(Pool2, device="cpu", depht=0.1)


def _hash_setup(setup):
    m, s = setup.model, setup.state
    h = hashlib.sha256()
    n = m.initial_count
    for a in (s.particle_x.numpy()[:n], s.particle_v.numpy()[:n], m.particle_kind.numpy()[:n], m.particle_diameter.numpy()[:n],
              m.particle_density.numpy()[:n], m.particle_body.numpy()[:n], m.particle_rest.numpy()[:n], s.body_q.numpy(), s.body_v.numpy()):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def test_builtin_cases_initial_sets_unchanged():
    """Hashes of every built-in case's initial particles (positions, velocities, kinds, diameters,
    densities, bodies, rest shapes, body poses), recorded before the rewrite on the Scene API
    (tests/data/initial_sets.json): the rewrite changed no particle."""
    import warp as wp

    recorded = json.loads((ROOT / "tests" / "data" / "initial_sets.json").read_text())
    for key, rec in recorded.items():
        case = warpmps.make_case(key.split(":")[0], rec["overrides"])
        setup = warpmps.scenes.build(case, wp.get_device("cpu"))
        assert setup.model.initial_count == rec["particles"] and setup.model.capacity == rec["capacity"], key
        assert _hash_setup(setup) == rec["sha256"], key
        assert [d.name for d in setup.diagnostics][: len(rec["diagnostics"])] == rec["diagnostics"], key


# ---------------------------------------------------------------------------------- outputs

def test_recorder_files_equal_the_clis(tmp_path):
    """Simulation.run(outputs=Recorder(...)) writes the run file and USD stage the CLI writes."""
    from pxr import Usd, UsdGeom

    kw = ["--set", "d0=0.02", "--set", "output_interval=0.005"]
    a, b = tmp_path / "cli", tmp_path / "api"
    assert main(["run", "dam_break", "--device", "cpu", "--out", str(a), "--duration", "0.02", "--quiet", "--frames"] + kw) == 0
    sim = warpmps.Simulation("dam_break", device="cpu", d0=0.02, output_interval=0.005, duration=0.02)
    rec = warpmps.Recorder(str(b), frames=True)
    sim.run(outputs=rec)
    assert {os.path.basename(p) for p in rec.paths} == {"dam_break.h5", "dam_break.usdc", "dam_break.usd_frames", "dam_break.frames.h5"}
    with h5py.File(a / "dam_break.h5") as fa, h5py.File(b / "dam_break.h5") as fb:
        assert fa.attrs["config"] == fb.attrs["config"] and fa.attrs["steps"] == fb.attrs["steps"]
        for grp in ("series", "checkpoint"):
            for name in fa[grp]:
                if isinstance(fa[grp][name], h5py.Dataset):
                    assert np.array_equal(fa[grp][name][...], fb[grp][name][...]), name
    sa, sb = (Usd.Stage.Open(str(p / "dam_break.usdc")) for p in (a, b))
    wa, wb = (UsdGeom.Points(s.GetPrimAtPath("/World/Water")) for s in (sa, sb))
    assert wa.GetPointsAttr().GetTimeSamples() == wb.GetPointsAttr().GetTimeSamples()
    for t in wa.GetPointsAttr().GetTimeSamples():
        assert np.array_equal(np.asarray(wa.GetPointsAttr().Get(t)), np.asarray(wb.GetPointsAttr().Get(t)))


SCENE_ARGS = ["--device", "cpu", "--quiet", "--no-usd", "--set", "d0=0.03", "--set", "output_interval=0.01"]


def test_scene_file_kill_and_restart_without_the_file(tmp_path, capsys):
    """A scene file runs from the CLI, is killed, and restarts bit for bit from the source stored in
    its run file with the file gone; a changed file is refused unless --changed-scene says which."""
    src = EXAMPLES / "column_on_cutwater.py"
    scene_dir = tmp_path / "mine"
    scene_dir.mkdir()
    scene = scene_dir / "my_column.py"
    shutil.copy(src, scene)
    whole = tmp_path / "whole"
    assert main(["run", str(scene), "--out", str(whole), "--duration", "0.06"] + SCENE_ARGS) == 0

    cut = tmp_path / "cut"
    cmd = [sys.executable, "-m", "warpmps", "run", str(scene), "--out", str(cut), "--duration", "5", "--checkpoint-interval", "0.01"] + SCENE_ARGS
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=str(tmp_path))
    run_file = cut / "column_on_cutwater.h5"
    deadline = time.time() + 240
    try:
        while time.time() < deadline:
            if run_file.exists():
                try:
                    with h5py.File(run_file) as f:
                        if f["checkpoint"].attrs["time"] >= 0.02 - 1e-9:
                            break
                except (OSError, KeyError):
                    pass
            assert proc.poll() is None, "the run ended before it could be killed"
            time.sleep(0.1)
        else:
            pytest.fail("no checkpoint at t >= 0.02 s within 240 s")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    with h5py.File(run_file) as f:
        assert f.attrs["status"] == "running" and "def build" in f.attrs["scene_source"]
        t_cut = f["checkpoint"].attrs["time"]
    assert 0.02 - 1e-9 <= t_cut < 0.06
    os.remove(scene)  # restart without the user's file
    assert main(["run", "--restart", str(run_file), "--duration", "0.06", "--out", str(cut), "--device", "cpu", "--quiet", "--no-usd"]) == 0
    with h5py.File(whole / "column_on_cutwater.h5") as fw, h5py.File(run_file) as fc:
        assert fw.attrs["steps"] == fc.attrs["steps"]
        for name in ("particle_x", "particle_v", "particle_p", "particle_id"):
            assert np.array_equal(fw["checkpoint"][name][...], fc["checkpoint"][name][...]), name
        for name in fw["series"]:
            assert np.array_equal(fw["series"][name][...], fc["series"][name][...]), name
    # the file is back, edited: refused, then continued with the stored source
    scene.write_text(src.read_text().replace("segments=96", "segments=95"))
    capsys.readouterr()
    assert main(["run", "--restart", str(run_file), "--duration", "0.07", "--out", str(cut), "--device", "cpu", "--quiet", "--no-usd"]) == 2
    assert "has changed since the run" in capsys.readouterr().err
    assert main(["run", "--restart", str(run_file), "--duration", "0.07", "--out", str(cut), "--device", "cpu", "--quiet", "--no-usd",
                 "--changed-scene", "stored"]) == 0
    # another scene file given with --restart: refused (the run used to continue its stored scene
    # without a word); the same scene from another path (a copy) continues it
    capsys.readouterr()
    other = EXAMPLES / "trapezoid_bridge.py"
    assert main(["run", str(other), "--restart", str(run_file), "--duration", "0.08", "--out", str(cut), "--device", "cpu", "--quiet",
                 "--no-usd", "--changed-scene", "stored"]) == 2
    err = capsys.readouterr().err
    assert "holds a run of scene 'column_on_cutwater'" in err and "trapezoid_bridge.py" in err, err
    copy = tmp_path / "copy_of_my_column.py"
    shutil.copy(src, copy)
    assert main(["run", str(copy), "--restart", str(run_file), "--duration", "0.08", "--out", str(cut), "--device", "cpu", "--quiet",
                 "--no-usd", "--changed-scene", "stored"]) == 0


def test_examples_run_at_a_tiny_size(tmp_path):
    """Both example scenes run from the CLI; the trapezoid channel's inflow carries its discharge
    (U times the wetted area: within 5 %, the slab measurement on a lattice of 3 x 6 cells) and
    the water's mass balance is exact."""
    out = tmp_path / "ex"
    assert main(["run", str(EXAMPLES / "trapezoid_bridge.py"), "--device", "cpu", "--out", str(out), "--duration", "0.06", "--quiet"]) == 0
    with h5py.File(out / "trapezoid_bridge.h5") as f:
        u = f.attrs["inflow_velocity"]
        area = 0.6 * 0.15 + 1.0 * 0.15**2  # bed 0.6 m, banks 1 in 1, depth 0.15 m
        assert np.all(np.abs(f["series/discharge"][1:] - u * area) < 0.05 * u * area)
        assert np.all(f["series/mass_balance"][...] == 0.0)
        assert "force_piers" in f["series"] and f["series/force_piers"].attrs["units"] == "N"
    assert os.path.exists(out / "trapezoid_bridge.usdc")
    assert main(["run", str(EXAMPLES / "column_on_cutwater.py"), "--device", "cpu", "--out", str(out), "--duration", "0.02", "--quiet",
                 "--no-usd"]) == 0


def test_zero_domain_margin_and_lengths_of_whole_particles():
    """friction_slide took domain_margin = 0 as "not set" (``or``) and gave the slope length (4 m);
    floating_log rounded 0.6 m / 0.1 m = 6.000000000000001 up to 7 particles (notebook 02's tank
    was 0.7 m wide, not 0.6 m). Lengths exact to float round-off, as the scene's own numbers."""
    from warpmps.scenes._common import whole_cells

    assert whole_cells(0.6, 0.1) == 6 and whole_cells(0.3, 0.1) == 3 and whole_cells(0.61, 0.1) == 7 and whole_cells(0.05, 0.1) == 1
    assert whole_cells(0.6 + 1e-7, 0.1) == 7 and whole_cells(1e-12, 0.1) == 1 and whole_cells(0.0, 0.1) == 0  # 1e-7 m over is over
    with pytest.raises(ValueError, match="length = -0.1 m must be >= 0"):
        whole_cells(-0.1, 0.1)
    span = {}
    for m in (None, 0.0, 0.5):
        sim = warpmps.Simulation("friction_slide", device="cpu", **({} if m is None else {"domain_margin": m}))
        span[m] = np.array(sim.model.domain_hi) - np.array(sim.model.domain_lo)
    np.testing.assert_allclose(span[0.5] - span[0.0], 1.0, atol=1e-6)  # 0.5 m on each side
    np.testing.assert_allclose(span[None] - span[0.0], 2 * 4.0, atol=1e-6)  # the default: the slope length, 4 m
    sim = warpmps.Simulation("floating_log", device="cpu", d0=0.1, trunk_length=0.6, trunk_diameter=0.2, root_length=0.0,
                             margin=0.2, side_margin=0.2, depth=0.4)
    assert sim.attrs["tank_length"] == pytest.approx(1.0) and sim.attrs["tank_width"] == pytest.approx(0.6)

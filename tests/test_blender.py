"""``warpmps blender``: argument checks (no Blender needed), and, with Blender 4.2+ or a Python with
the ``bpy`` module, a render and a saved .blend of a tiny stage.

The Blender tests find Blender as ``warpmps blender`` does: ``$WARPMPS_BLENDER`` (a Blender
executable, or a Python with bpy such as ``/path/to/venv/bin/python``), else ``blender`` on PATH.
"""

import argparse
import importlib.util
import json
import os
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest

from warpmps import blender

BLENDER_REASON = "needs Blender 4.2+ or the bpy module (WARPMPS_BLENDER, or blender on PATH)"
FPS = 10.0
FRAMES = (0, 4)  # start, end time codes


def make_stage(path, fps=FPS, frames=FRAMES, parts=("floor", "wall_y_min")):
    """A tiny warpmps-like stage: boundary parts, time-sampled water with a per-vertex
    displayColor, and one log whose translate / orient / scale are time-sampled."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    st = Usd.Stage.CreateNew(str(path))
    st.SetMetadata("metersPerUnit", 1.0)
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.z)
    st.SetTimeCodesPerSecond(fps)
    st.SetFramesPerSecond(fps)
    st.SetStartTimeCode(frames[0])
    st.SetEndTimeCode(frames[1])
    st.SetDefaultPrim(UsdGeom.Xform.Define(st, "/World").GetPrim())
    UsdGeom.Scope.Define(st, "/World/Boundary")
    u, v = np.meshgrid(np.linspace(0.0, 1.0, 21), np.linspace(0.0, 0.5, 11), indexing="ij")
    u, v = u.ravel(), v.ravel()
    shapes = {"floor": np.stack([u, v, np.zeros_like(u)], -1), "wall_y_min": np.stack([u, np.zeros_like(u), v], -1)}
    for name in parts:
        p = UsdGeom.Points.Define(st, f"/World/Boundary/{name}")
        p.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(shapes[name].astype(np.float32)))
        p.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.full(len(u), 0.05, np.float32)))
        p.CreateDisplayColorPrimvar().Set(Vt.Vec3fArray([Gf.Vec3f(0.55, 0.55, 0.55)]))
    water = UsdGeom.Points.Define(st, "/World/Water")
    colour = UsdGeom.PrimvarsAPI(water.GetPrim()).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                                                  UsdGeom.Tokens.vertex)
    rng = np.random.default_rng(1)
    for k, f in enumerate(range(frames[0], frames[1] + 1)):
        n = 300 + 20 * k  # the particle count changes between frames
        x = rng.uniform([0.02, 0.02, 0.03], [0.4, 0.48, 0.3], (n, 3)).astype(np.float32)
        x[:, 0] += 0.05 * k
        water.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(x), f)
        water.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.full(n, 0.04, np.float32)), f)
        c = np.zeros((n, 3), np.float32)
        c[:, 0] = x[:, 2] * 2.0
        c[:, 1] = 0.4
        c[:, 2] = 0.9
        colour.Set(Vt.Vec3fArray.FromNumpy(c), f)
    UsdGeom.Scope.Define(st, "/World/Bodies")
    log = UsdGeom.Points.Define(st, "/World/Bodies/log_000")
    rest = np.stack([np.linspace(-0.1, 0.1, 6), np.zeros(6), np.zeros(6)], -1).astype(np.float32)
    log.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(rest))
    log.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.full(6, 0.04, np.float32)))
    log.CreateDisplayColorPrimvar().Set(Vt.Vec3fArray([Gf.Vec3f(0.55, 0.35, 0.2)]))
    translate, orient, scale = log.AddTranslateOp(), log.AddOrientOp(), log.AddScaleOp()
    for k, f in enumerate(range(frames[0], frames[1] + 1)):
        translate.Set(Gf.Vec3d(0.55 + 0.05 * k, 0.25, 0.35), f)
        orient.Set(Gf.Quatf(float(np.cos(0.1 * k)), 0.0, 0.0, float(np.sin(0.1 * k))), f)
        scale.Set(Gf.Vec3f(0.0, 0.0, 0.0) if k == 0 else Gf.Vec3f(1.0, 1.0, 1.0), f)  # not yet released at the start
    st.GetRootLayer().Save()
    return str(path)


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    return make_stage(tmp_path_factory.mktemp("blender_stage") / "RUN.usdc")


@pytest.fixture
def no_blender(monkeypatch, tmp_path):
    """An environment where no Blender is found."""
    monkeypatch.delenv(blender.ENV_VAR, raising=False)
    empty = tmp_path / "empty_bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))


# ---------------------------------------------------------------------------------------- no Blender needed
def test_import_needs_no_bpy():
    r = subprocess.run([sys.executable, "-c", "import sys, warpmps.blender; print('bpy' in sys.modules)"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"
    assert os.path.isfile(blender.SCRIPT)


def test_stage_info(stage, tmp_path):
    info = blender.stage_info(stage)
    assert info["fps"] == FPS
    assert (info["start"], info["end"]) == FRAMES
    assert info["boundary_parts"] == ["floor", "wall_y_min"]
    assert info["bodies"] == ["log_000"]
    assert info["has_water"]


def test_stage_info_older_layout(tmp_path):
    """An older stage: /World/Boundary is one Points prim; fps falls back to timeCodesPerSecond."""
    from pxr import Usd, UsdGeom

    path = str(tmp_path / "old.usda")
    st = Usd.Stage.CreateNew(path)
    st.SetTimeCodesPerSecond(25)
    st.SetStartTimeCode(3)
    st.SetEndTimeCode(9)
    UsdGeom.Points.Define(st, "/World/Boundary").GetPointsAttr().Set([(0, 0, 0), (1, 0, 0)])
    st.GetRootLayer().Save()
    info = blender.stage_info(path)
    assert info["fps"] == 25.0
    assert (info["start"], info["end"]) == (3, 9)
    assert info["boundary_parts"] == ["Boundary"]
    # the default hide (wall_y_min) is dropped quietly from a stage without it; a named one is refused
    assert blender._check_hide(blender.DEFAULT_HIDE, info["boundary_parts"]) == []
    with pytest.raises(ValueError, match="known parts: Boundary"):
        blender._check_hide(("wall_x_min",), info["boundary_parts"])


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(view="front"), ["view", "'front'", "side, oblique, top"]),
        (dict(samples=0), ["samples", "1..4096"]),
        (dict(samples=5000), ["samples", "1..4096"]),
        (dict(samples=2.5), ["samples", "integer"]),
        (dict(resolution=(0, 90)), ["resolution", "1..8192"]),
        (dict(resolution=(9000, 90)), ["resolution", "1..8192"]),
        (dict(resolution="160by90"), ["resolution", "WxH"]),
        (dict(render="x.png", frame=5), ["frame", "0..4"]),
        (dict(render="x.png", frame=-1), ["frame", "0..4"]),
        (dict(render="x.png", frames="3:1"), ["frames", "A <= B"]),
        (dict(render="x_#.png", frames="0:9"), ["frames", "0..4"]),
        (dict(render="x_#.png", frames="0:2:0"), ["frames", "STEP"]),
        (dict(render="x_#.png", frames="a:b"), ["frames", "A:B"]),
        (dict(render="x.png", frames="0:2"), ["render", "'#'", "{frame}"]),
        (dict(render="x_{frame:zz}.png", frames="0:2"), ["render", "'{frame:zz}'", "not an integer format"]),
        (dict(render="x_{frame:s}.png", frame=1), ["render", "'{frame:s}'", "not an integer format"]),
        (dict(render="x_{frame:.2f}.png", frame=1), ["render", "'{frame:.2f}'", "not an integer format"]),  # 1.00
        (dict(render="x_{frame:c}.png", frame=1), ["render", "'{frame:c}'", "not an integer format"]),  # a control character
        (dict(render="x_{frame:%}.png", frame=1), ["render", "'{frame:%}'", "not an integer format"]),  # 100.000000%
        (dict(render="{frame:zz}/x_#.png", frames="0:2"), ["render", "'{frame:zz}'"]),  # in a folder of the path, too
        (dict(render="x.png", frame=1, blender=""), ["blender = ''", "WARPMPS_BLENDER", "PATH"]),
        (dict(render="x.png", frame=1, blender="  "), ["blender = '  '"]),
        (dict(render="x.png", frame=1, frames="0:2"), ["frame and frames"]),
        (dict(frame=1), ["render"]),
        (dict(render="x.jpg"), ["render", ".png"]),
        (dict(save="x.txt"), ["save", ".blend"]),
        (dict(hide=("wall_z_max",)), ["hide", "'wall_z_max'", "known parts: floor, wall_y_min", "none"]),
        (dict(hide=("none", "floor")), ["hide", "none"]),
    ],
)
def test_bad_arguments(stage, tmp_path, no_blender, kwargs, words):
    """Every bad argument is refused before Blender is looked for (none is found here)."""
    for key in ("render", "save"):
        if key in kwargs:
            kwargs[key] = str(tmp_path / kwargs[key])
    with pytest.raises(ValueError) as e:
        blender.open_in_blender(stage, **kwargs)
    for w in words:
        assert w in str(e.value), (w, str(e.value))
    assert not list(tmp_path.glob("*.png")) and not list(tmp_path.glob("*.blend"))


def test_missing_stage(tmp_path, no_blender):
    path = tmp_path / "no_such_run.usdc"
    with pytest.raises(FileNotFoundError, match="no_such_run.usdc") as e:
        blender.open_in_blender(path)
    assert isinstance(e.value, ValueError)  # a bad argument, too


def test_no_blender_found(stage, tmp_path, no_blender):
    out = tmp_path / "new_dir" / "f.png"
    with pytest.raises(RuntimeError, match="needs Blender 4.2 or later: put `blender` on PATH, set WARPMPS_BLENDER, or pass blender="):
        blender.open_in_blender(stage, render=out, frame=1)
    assert blender.find_blender() is None
    assert not out.parent.exists()  # nothing created when Blender is missing


def test_find_blender(tmp_path, monkeypatch, no_blender):
    exe = tmp_path / "blender-4.2"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    py = tmp_path / "python3.11"
    py.write_text("#!/bin/sh\n")
    py.chmod(0o755)
    assert blender.find_blender(str(exe)) == [str(exe), "-b", "--python-exit-code", "1", "--python", blender.SCRIPT, "--"]
    assert blender.find_blender(str(py)) == [str(py), blender.SCRIPT]
    assert blender.find_blender(str(tmp_path / "missing")) is None
    with pytest.raises(ValueError, match="blender = ''"):  # empty (an unset shell variable): refused, not read as "not given"
        blender.find_blender("")
    monkeypatch.setenv(blender.ENV_VAR, str(py))
    assert blender.find_blender() == [str(py), blender.SCRIPT]
    monkeypatch.delenv(blender.ENV_VAR)
    (tmp_path / "empty_bin" / "blender").symlink_to(exe)
    assert blender.find_blender()[0].endswith("blender")
    assert blender.find_blender(script="check.py")[-2:] == ["check.py", "--"]


@pytest.mark.skipif(importlib.util.find_spec("bpy") is not None, reason="this Python has bpy")
def test_python_without_bpy(stage, tmp_path):
    """A Python without bpy given as Blender: the failure names it, with the script's error."""
    with pytest.raises(RuntimeError, match="(?s)exit status 1.*No module named 'bpy'.*without the bpy module"):
        blender.open_in_blender(stage, save=tmp_path / "s.blend", blender=sys.executable)


def _cli(argv):
    p = argparse.ArgumentParser(prog="warpmps")
    blender.add_parser(p.add_subparsers(dest="command", required=True))
    return blender.main(p.parse_args(argv))


def test_cli_errors(stage, no_blender, capsys):
    assert _cli(["blender", stage, "--samples", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warpmps: error: --samples 0") and "1..4096" in err[0]
    assert _cli(["blender", stage, "--hide", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("warpmps: error: --hide 'nope'") and "floor, wall_y_min" in err
    assert _cli(["blender", stage + ".missing"]) == 2
    assert "no such USD stage" in capsys.readouterr().err
    assert _cli(["blender", stage, "--resolution", "160x90"]) == 1  # valid, but no Blender here
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warpmps: error: no Blender found") and "WARPMPS_BLENDER" in err[0]


# ---------------------------------------------------------------------------------------- with Blender
RUNNER = blender.find_blender()
needs_blender = pytest.mark.skipif(RUNNER is None, reason=BLENDER_REASON)

CHECK_SCRIPT = r'''
import json, sys
import bpy
argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
bpy.ops.wm.open_mainfile(filepath=argv[0])
sc = bpy.context.scene
def reads(ob, name):
    for slot in ob.material_slots:
        m = slot.material
        if m is not None and m.node_tree is not None:
            for n in m.node_tree.nodes:
                if n.bl_idname == "ShaderNodeAttribute" and n.attribute_name == name:
                    return True
    return False
obs = {ob.name: ob for ob in bpy.data.objects}
out = {
    "fps": sc.render.fps / sc.render.fps_base,
    "frame_start": sc.frame_start, "frame_end": sc.frame_end,
    "camera": sc.camera is not None and sc.camera.type == "CAMERA",
    "wall_hidden": obs["wall_y_min"].hide_render, "floor_hidden": obs["floor"].hide_render,
    "water_reads_display_color": reads(obs["Water"], "displayColor"),
    "suns": sum(1 for ob in bpy.data.objects if ob.type == "LIGHT" and ob.data.type == "SUN"),
    "world": sc.world is not None,
    "log_material": [s.material.name for s in obs["log_000"].material_slots if s.material],
}
print("CHECK " + json.dumps(out))
'''


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", path
    return struct.unpack(">II", head[16:24])


def png_pixels(path):
    """The 8-bit RGB(A) pixels of a PNG (stdlib only: zlib and the scanline filters)."""
    data = open(path, "rb").read()
    w, h = png_size(path)
    pos, idat, depth, ctype = 8, b"", None, None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            depth, ctype = body[8], body[9]
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    assert depth == 8 and ctype in (2, 6), (depth, ctype)
    bpp = 3 if ctype == 2 else 4
    raw = zlib.decompress(idat)
    stride = w * bpp
    rows, prev = [], bytearray(stride)
    for y in range(h):
        ftype, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if ftype == 1:
                line[i] = (line[i] + a) & 255
            elif ftype == 2:
                line[i] = (line[i] + b) & 255
            elif ftype == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif ftype == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line))
        prev = line
    return np.frombuffer(b"".join(rows), np.uint8).reshape(h, w, bpp)[..., :3]


def run_check(blend):
    cmd = blender.find_blender(script=_check_script_path(blend)) + [str(blend)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("CHECK ")]
    assert lines, r.stdout[-2000:]
    return json.loads(lines[-1][6:])


def _check_script_path(blend):
    path = os.path.join(os.path.dirname(str(blend)), "warpmps_check_blend.py")  # not a stdlib module's name
    with open(path, "w") as f:
        f.write(CHECK_SCRIPT)
    return path


@needs_blender
def test_render_and_save(stage, tmp_path):
    png = tmp_path / "img" / "frame.png"  # the folder is created
    blend = tmp_path / "scene.blend"
    written = blender.open_in_blender(stage, render=png, frame=2, resolution=(160, 90), samples=4, save=blend, timeout=120)
    assert written == [str(png), str(blend)]
    assert png_size(png) == (160, 90)
    px = png_pixels(png).astype(float)
    assert px.std() > 5.0, "a uniform image"
    # the water is coloured (blue dominates somewhere), not the default white or grey
    assert ((px[..., 2] - px[..., 0]) > 40).sum() > 20
    check = run_check(blend)
    assert check["fps"] == pytest.approx(FPS)
    assert (check["frame_start"], check["frame_end"]) == FRAMES
    assert check["wall_hidden"] is True and check["floor_hidden"] is False
    assert check["water_reads_display_color"] is True
    assert check["camera"] and check["suns"] == 1 and check["world"]
    assert check["log_material"] == ["warpmps_log"]


@needs_blender
def test_render_frames_side_view(stage, tmp_path):
    pattern = tmp_path / "f_{frame:03d}.png"
    written = blender.open_in_blender(stage, render=pattern, frames="1:4:2", view="side", hide="none", resolution=(64, 36),
                                      samples=1, timeout=120)
    assert written == [str(tmp_path / "f_001.png"), str(tmp_path / "f_003.png")]
    for p in written:
        assert png_size(p) == (64, 36)
    written = blender.open_in_blender(stage, render=tmp_path / "t_##.png", frame=4, view="top", resolution=(48, 48), samples=1)
    assert written == [str(tmp_path / "t_04.png")]


@needs_blender
def test_timeout(stage, tmp_path):
    with pytest.raises(RuntimeError, match="did not finish within 0.2 s"):
        blender.open_in_blender(stage, save=tmp_path / "s.blend", timeout=0.2)


@needs_blender
def test_script_refuses_bad_input(tmp_path):
    """The Blender-side script on its own: a missing file and a bad option end in one error line."""
    for args, words in [([str(tmp_path / "missing.usdc")], "no such file"),
                        ([str(tmp_path / "missing.usdc"), "--view", "front"], "invalid choice"),
                        ([make_stage(tmp_path / "s.usda"), "--hide", "wall_q"], "known parts: floor, wall_y_min"),
                        ([make_stage(tmp_path / "t.usda"), "--render", str(tmp_path / "a.png"), "--frame", "9"], "0..4"),
                        ([make_stage(tmp_path / "u.usda"), "--render", str(tmp_path / "a_{frame:zz}.png"), "--frame", "1"],
                         "not an integer format")]:
        r = subprocess.run(RUNNER + args, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
        assert "blender_open_stage: error:" in r.stderr and words in r.stderr

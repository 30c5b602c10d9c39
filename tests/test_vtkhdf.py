"""VTKHDF export of particle frames (warpmps.io.vtkhdf), read back with VTK's own vtkHDFReader: a
temporal MultiBlockDataSet of the blocks water, boundary and bodies."""

import os
import shutil

import h5py
import numpy as np
import pytest

import warpmps
from support import CPU_KERNELS, NO_CPU_REASON
from warpmps.io.frames import FrameWriter, read_frames
from warpmps.io.vtkhdf import export_vtkhdf, write_vtkhdf
from warpmps.model import KIND_NAMES

vtk = pytest.importorskip("vtk")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402

ARRAYS = ("velocity", "pressure", "id", "kind", "diameter")
BLOCK_KINDS = {"water": ("fluid", "inflow"), "boundary": ("wall", "dummy", "small_wall"), "bodies": ("rigid", "small_rigid")}
"""The blocks, in their order, and the kinds of each (stated here, not taken from the module)."""
SDDP = vtk.vtkStreamingDemandDrivenPipeline


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Two logs dropped into a small tank of water (9524 particles: 1200 water, 8100 walls and
    dummies, 224 log particles of 2 bodies) over 0.02 s with an output every 0.01 s: frames at
    t = 0, 0.01, 0.02 s, with body poses, exported to VTKHDF."""
    if not CPU_KERNELS:
        pytest.skip(NO_CPU_REASON)
    d = tmp_path_factory.mktemp("vtkhdf")
    frames_path = str(d / "log_drop.frames.h5")
    sim = warpmps.Simulation("log_drop", device="cpu", logs=2, trunk_length=0.6, root_length=0.3, medium="water", depth=0.3,
                             output_interval=0.01)
    writer = FrameWriter(frames_path)
    writer.write(sim)  # the initial state, t = 0
    sim.run(0.02, on_output=writer.write)
    writer.close()
    out = str(d / "log_drop.vtkhdf")
    assert export_vtkhdf(frames_path, out) == out
    return list(read_frames(frames_path)), out, frames_path


def _reader(path, poses=False):
    r = vtk.vtkHDFReader()
    r.SetFileName(path)
    r.UpdateInformation()
    if poses:  # VTK 9.7 leaves a composite file's field arrays out of the selection: enabled by name
        for name in ("body_position", "body_orientation"):
            r.GetFieldDataArraySelection().EnableArray(name)
    return r


def _blocks(mb):
    """{block name: its vtkPolyData} of the reader's output, checking it is the three blocks in order."""
    assert isinstance(mb, vtk.vtkMultiBlockDataSet)
    assert mb.GetNumberOfBlocks() == len(BLOCK_KINDS)
    out = {}
    for i in range(mb.GetNumberOfBlocks()):
        poly = mb.GetBlock(i)
        assert isinstance(poly, vtk.vtkPolyData)
        out[mb.GetMetaData(i).Get(vtk.vtkCompositeDataSet.NAME())] = poly
    assert list(out) == list(BLOCK_KINDS)
    return out


def _check_poly(poly, rows, sel, names):
    n = int(sel.sum())
    assert poly.GetNumberOfPoints() == n
    assert poly.GetNumberOfVerts() == n and poly.GetNumberOfCells() == n  # one vertex cell a particle
    assert np.array_equal(vtk_to_numpy(poly.GetVerts().GetConnectivityArray()), np.arange(n))
    assert np.array_equal(vtk_to_numpy(poly.GetVerts().GetOffsetsArray()), np.arange(n + 1))
    pd = poly.GetPointData()
    assert sorted(pd.GetArrayName(j) for j in range(pd.GetNumberOfArrays())) == sorted(names)
    if n == 0:
        return
    pts = vtk_to_numpy(poly.GetPoints().GetData())
    # exact: the frames' float32 values are stored and read back as float32, nothing is computed
    assert pts.dtype == np.float32 and np.array_equal(pts, rows["position"][sel])
    for name in names:
        a = vtk_to_numpy(pd.GetArray(name))
        want = rows[name][sel] if name in rows else np.full(n, -1, np.int32)  # body: -1 in older frames files
        assert a.shape == want.shape, name
        # exact: the same dtype (float32, int32, int8) written and read, no conversion on the way
        assert a.dtype.itemsize == want.dtype.itemsize and a.dtype.kind == want.dtype.kind, name
        assert np.array_equal(a, want), name


def _check_step(mb, frame, poses=False):
    """Each block holds exactly the frame's particles of its kinds, in the frame's order, with
    their fields; together the blocks hold every particle once (there is no removed one here)."""
    _, rows, bp, bo = frame
    blocks = _blocks(mb)
    kind = rows["kind"]
    for name, kinds in BLOCK_KINDS.items():
        sel = np.isin(kind, [KIND_NAMES[k] for k in kinds])
        _check_poly(blocks[name], rows, sel, ARRAYS + (("body",) if name == "bodies" else ()))
    ids = [vtk_to_numpy(p.GetPointData().GetArray("id")) for p in blocks.values() if p.GetNumberOfPoints()]
    ids = np.concatenate(ids) if ids else np.zeros(0, np.int32)
    assert np.array_equal(np.sort(ids), np.sort(rows["id"]))
    fd = blocks["bodies"].GetFieldData()
    if poses:
        assert np.array_equal(vtk_to_numpy(fd.GetArray("body_position")), bp)
        assert np.array_equal(vtk_to_numpy(fd.GetArray("body_orientation")), bo)
    return blocks


def test_vtk_reads_frames(run):
    frames, path, _ = run
    assert len(frames) == 3  # t = 0, 0.01, 0.02
    r = _reader(path, poses=True)
    assert r.GetNumberOfSteps() == len(frames)
    times = [fr[0] for fr in frames]
    for k in (0, 1):  # by index
        r.SetStep(k)
        r.Update()
        assert r.GetTimeValue() == times[k]  # exact: the float64 time is stored as is
        _check_step(r.GetOutput(), frames[k], poses=True)
    last = len(frames) - 1  # the last step, by its time value
    r.UpdateTimeStep(times[last])
    assert r.GetStep() == last and r.GetTimeValue() == times[last]
    blocks = _check_step(r.GetOutput(), frames[last], poses=True)
    # the bodies block is exactly the particles that belong to a body, with the body's index
    rows = frames[last][1]
    body = vtk_to_numpy(blocks["bodies"].GetPointData().GetArray("body"))
    assert len(body) == int((rows["body"] >= 0).sum()) == 224 and sorted(set(body.tolist())) == [0, 1]
    assert np.array_equal(body, rows["body"][rows["body"] >= 0])
    for name in ("water", "boundary"):
        assert blocks[name].GetPointData().GetArray("body") is None


def test_time_values_as_paraview_sees_them(run):
    """ParaView's way (vtkSISourceProxy): the reader's information first (UpdatePipelineInformation:
    TIME_STEPS, TIME_RANGE), then each time asked for through a filter after it (UpdatePipeline:
    UpdateInformation, UPDATE_TIME_STEP, Update), information asked again before each: the step at
    or before the time is given, with its time in DATA_TIME_STEP and in each block's "Time" field
    array. (The flow that a temporal composite file without a top-level Steps fails in VTK 9.7:
    always step 0.)"""
    frames, path, _ = run
    times = [fr[0] for fr in frames]
    r = _reader(path)
    info = r.GetOutputInformation(0)
    assert list(info.Get(SDDP.TIME_STEPS())) == times and list(info.Get(SDDP.TIME_RANGE())) == [times[0], times[-1]]
    f = vtk.vtkPassThrough()  # as ParaView's vtkPVPostFilter after every source
    f.SetInputConnection(r.GetOutputPort())
    for asked, k in ((times[1], 1), (0.5 * (times[1] + times[2]), 1), (times[2], 2), (times[0], 0), (1.0, 2), (-1.0, 0)):
        r.UpdateInformation()
        sddp = f.GetExecutive()
        sddp.UpdateInformation()
        sddp.GetOutputInformation(0).Set(SDDP.UPDATE_TIME_STEP(), asked)
        assert sddp.Update(0) == 1
        out = f.GetOutput()
        assert out.GetInformation().Get(vtk.vtkDataObject.DATA_TIME_STEP()) == times[k]
        for poly in _check_step(out, frames[k]).values():
            assert vtk_to_numpy(poly.GetFieldData().GetArray("Time")).tolist() == [times[k]]
    r = _reader(path)  # and a reader asked twice for its information, then for times
    r.UpdateInformation()
    for k in (2, 1):
        r.UpdateTimeStep(times[k])
        assert r.GetStep() == k
        _check_step(r.GetOutput(), frames[k])


def test_layout(run):
    frames, path, _ = run
    times = [fr[0] for fr in frames]
    with h5py.File(path, "r") as f:
        g = f["VTKHDF"]
        assert list(g.attrs["Version"]) == [2, 2]
        t = g.attrs.get_id("Type").get_type()
        assert not t.is_variable_str() and t.get_cset() == h5py.h5t.CSET_ASCII
        assert g.attrs["Type"] == b"MultiBlockDataSet"
        assert list(g) == ["Assembly", *BLOCK_KINDS, "Steps"]  # in creation order (tracked), nothing else
        assert g["Steps"].attrs["NSteps"] == len(frames) and np.array_equal(g["Steps/Values"][...], times)
        assert "Type" not in g["Steps"].attrs  # no block
        a = g["Assembly"]
        assert list(a) == list(BLOCK_KINDS)
        for name in BLOCK_KINDS:
            link = a.get(name, getlink=True)
            assert isinstance(link, h5py.SoftLink) and link.path == f"/VTKHDF/{name}"
            b = g[name]
            assert b.attrs["Type"] == b"PolyData" and list(b.attrs["Version"]) == [2, 2]
            st = b["Steps"]
            assert st.attrs["NSteps"] == len(frames)
            assert np.array_equal(st["Values"][...], times)
            assert st["CellOffsets"].shape == (len(frames), 4) and st["ConnectivityIdOffsets"].shape == (len(frames), 4)
            assert b["Points"].attrs["units"] == "m" and b["PointData/velocity"].attrs["units"] == "m/s"
            for topo in ("Lines", "Polygons", "Strips"):
                assert b[topo]["Connectivity"].shape == (0,) and not b[topo]["NumberOfCells"][...].any()
            assert ("body" in b["PointData"]) == (name == "bodies")
        fd = g["bodies/FieldData"]
        assert fd["body_position"].shape == (len(frames) * 2, 3) and fd["body_orientation"].shape == (len(frames) * 2, 4)
        assert np.array_equal(fd["body_position"][...], np.concatenate([fr[2] for fr in frames]))
        assert np.array_equal(g["bodies/Steps/FieldDataSizes/body_position"][...], [[3, 2]] * len(frames))


def _rows(rng, kind, body=True):
    n = len(kind)
    rows = {"position": rng.random((n, 3), dtype=np.float32), "velocity": rng.random((n, 3), dtype=np.float32),
            "id": rng.permutation(100)[:n].astype(np.int32), "diameter": rng.random(n, dtype=np.float32),
            "kind": np.asarray(kind, np.int8), "pressure": rng.random(n, dtype=np.float32) * 1e3}
    if body:
        rows["body"] = np.where(np.isin(kind, [KIND_NAMES["rigid"], KIND_NAMES["small_rigid"]]), rng.integers(0, 3, n), -1).astype(np.int32)
    return rows


def _check_all_steps(path, frames, poses=False):
    r = _reader(path, poses=poses)
    assert r.GetNumberOfSteps() == len(frames)
    for k in range(len(frames)):
        r.SetStep(k)
        r.Update()
        _check_step(r.GetOutput(), frames[k], poses=poses)


def test_particle_count_changes_and_empty_blocks(tmp_path):
    """Steps of different sizes (as when particles enter or leave) and blocks of no particle in
    some steps, the first and the last included: every step's points, cells and arrays are its own.
    (Empty steps need the padded layout of the module docstring: VTK 9.7 misplaces the cells of the
    step after one of no point otherwise.)"""
    rng = np.random.default_rng(1)
    water, boundary, bodies = ([KIND_NAMES[k] for k in kinds] for kinds in BLOCK_KINDS.values())
    frames = []
    for k, (nw, nb, nr) in enumerate(((5, 0, 3), (0, 4, 0), (6, 0, 2), (0, 0, 0), (3, 2, 4), (0, 5, 1), (7, 1, 0))):
        kind = np.concatenate([rng.choice(water, nw), rng.choice(boundary, nb), rng.choice(bodies, nr)])
        rng.shuffle(kind)
        frames.append((0.01 * k, _rows(rng, kind), rng.random((3, 3)), rng.random((3, 4))))
    path = write_vtkhdf(frames, tmp_path / "vary.vtkhdf")
    _check_all_steps(path, frames, poses=True)
    with h5py.File(path, "r") as f:  # a step of no point: two Offsets values, one cell slot in CellOffsets
        w = f["VTKHDF/water"]
        assert np.array_equal(w["Vertices/Offsets"][:8], [0, 1, 2, 3, 4, 5, 0, 0])
        assert np.array_equal(w["Steps/CellOffsets"][:, 0], [0, 5, 6, 12, 13, 16, 17])
        assert np.array_equal(w["Steps/ConnectivityIdOffsets"][:, 0], [0, 5, 5, 11, 11, 14, 14])


def test_a_sloped_run_is_written_in_the_worlds_axes(tmp_path):
    """A run on a slope (channel frame: x down the bed) is written turned by its slope angle about
    +y, as the USD stage's /World rotateY turns it: p' = R p, v' = R v, body centres R c and a body
    orientation q' with q' (u) = R q (u) for a body-frame vector u. Checked against the matrix
    written out here; float32 positions to 1e-6 m (their round-off at < 1 m), poses to 1e-12.
    A still surface at channel height h descends by x sin(theta) in the world."""
    from warpmps.bodies import quat_to_matrix

    rng = np.random.default_rng(5)
    theta = 0.3
    R = np.array([[np.cos(theta), 0.0, np.sin(theta)], [0.0, 1.0, 0.0], [-np.sin(theta), 0.0, np.cos(theta)]])
    kind = np.array([KIND_NAMES["fluid"]] * 4 + [KIND_NAMES["rigid"]] * 2, np.int8)
    rows = _rows(rng, kind)
    rows["position"][:4] = np.array([[0.0, 0.1, 0.2], [0.5, 0.1, 0.2], [0.9, 0.3, 0.2], [0.2, 0.2, 0.2]], np.float32)  # a level surface
    q = rng.normal(size=(3, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    frames = [(0.0, rows, rng.random((3, 3)), q)]
    path = write_vtkhdf(frames, tmp_path / "slope.vtkhdf", slope_angle=theta)
    with h5py.File(path, "r") as f:
        w, b = f["VTKHDF/water"], f["VTKHDF/bodies"]
        np.testing.assert_allclose(w["Points"][...], rows["position"][:4].astype(np.float64) @ R.T, atol=1e-6)
        np.testing.assert_allclose(w["PointData/velocity"][...], rows["velocity"][:4].astype(np.float64) @ R.T, atol=1e-6)
        np.testing.assert_allclose(b["Points"][...], rows["position"][4:].astype(np.float64) @ R.T, atol=1e-6)
        np.testing.assert_allclose(b["FieldData/body_position"][...], frames[0][2] @ R.T, atol=1e-12)
        got = b["FieldData/body_orientation"][...]
        for k in range(3):
            np.testing.assert_allclose(quat_to_matrix(got[k]), R @ quat_to_matrix(q[k]), atol=1e-12)
        z = w["Points"][:, 2]
        np.testing.assert_allclose(z, 0.2 * np.cos(theta) - rows["position"][:4, 0] * np.sin(theta), atol=1e-6)
    # export_vtkhdf takes the slope from the run file beside the frames file
    run_file, frames_file = tmp_path / "case.h5", tmp_path / "case.frames.h5"
    with h5py.File(run_file, "w") as f:
        f.attrs["slope_angle"] = theta
    w = FrameWriter(str(frames_file), run_id="x")
    w.write_snapshot((0.0, rows, frames[0][2], q, 3))
    w.close()
    export_vtkhdf(frames_file, tmp_path / "case.vtkhdf")
    with h5py.File(tmp_path / "case.vtkhdf", "r") as f, h5py.File(path, "r") as g:
        assert np.array_equal(f["VTKHDF/water/Points"][...], g["VTKHDF/water/Points"][...])


def test_older_frames_and_removed_particles(tmp_path):
    """Rows without a body column (frames files written before it): body = -1 in the bodies block.
    A removed particle is in no block. Without body poses there is no field data."""
    rng = np.random.default_rng(2)
    frames = [(0.0, _rows(rng, [0, 3, 1, 4, 3], body=False), None, None), (0.5, _rows(rng, [3, 0, 2, 5, 6], body=False), None, None)]
    removed = (1.0, _rows(rng, [0, KIND_NAMES["removed"], 4, 1], body=False), None, None)
    path = write_vtkhdf(frames + [removed], tmp_path / "old.vtkhdf")
    r = _reader(path)
    assert r.GetNumberOfSteps() == 3
    for k, frame in enumerate(frames):
        r.SetStep(k)
        r.Update()
        _check_step(r.GetOutput(), frame)
    r.SetStep(2)
    r.Update()
    blocks = _blocks(r.GetOutput())
    rows = removed[1]
    assert [blocks[name].GetNumberOfPoints() for name in BLOCK_KINDS] == [1, 1, 1]
    assert np.array_equal(vtk_to_numpy(blocks["bodies"].GetPointData().GetArray("body")), [-1])
    assert np.array_equal(vtk_to_numpy(blocks["boundary"].GetPoints().GetData()), rows["position"][3:])
    with h5py.File(path, "r") as f:
        assert "FieldData" not in f["VTKHDF/bodies"]


def test_older_frames_file(run, tmp_path):
    """A frames file without the body column, through export_vtkhdf."""
    frames, _, frames_path = run
    old = tmp_path / "old.frames.h5"
    shutil.copy(frames_path, old)
    with h5py.File(old, "a") as f:
        del f["frames/body"]
    path = export_vtkhdf(old, tmp_path / "old.vtkhdf")
    r = _reader(str(path))
    r.SetStep(1)
    r.Update()
    rows = dict(frames[1][1])
    del rows["body"]
    blocks = _check_step(r.GetOutput(), (frames[1][0], rows, None, None))
    assert blocks["bodies"].GetNumberOfPoints() == 224


def test_one_frame(tmp_path):
    """One frame: the reader sees a static file (no time steps), with the same blocks."""
    rng = np.random.default_rng(3)
    frame = (0.25, _rows(rng, [0, 1, 3, 4, 6, 2]), rng.random((3, 3)), rng.random((3, 4)))
    path = write_vtkhdf([frame], tmp_path / "one.vtkhdf")
    r = _reader(str(path), poses=True)
    assert not r.GetOutputInformation(0).Has(SDDP.TIME_STEPS())
    r.Update()
    _check_step(r.GetOutput(), frame, poses=True)


def test_no_frame(tmp_path):
    out = tmp_path / "empty.vtkhdf"
    with pytest.raises(ValueError, match="empty.vtkhdf"):
        write_vtkhdf([], out)
    assert not os.path.exists(out)
    frames_path = tmp_path / "empty.frames.h5"  # a frames file holding no frame yet
    with h5py.File(frames_path, "w") as f:
        g = f.create_group("frames")
        g.create_dataset("time", shape=(0,), dtype="f8")
        g.create_dataset("offset", data=np.zeros(1, np.int64))
        for name, shape, dtype in (("position", (0, 3), "f4"), ("velocity", (0, 3), "f4"), ("id", (0,), "i4"), ("diameter", (0,), "f4"),
                                   ("kind", (0,), "i1"), ("pressure", (0,), "f4"), ("body", (0,), "i4")):
            g.create_dataset(name, shape=shape, dtype=dtype)
    with pytest.raises(ValueError, match="empty.frames.h5 holds no frame"):
        export_vtkhdf(frames_path, out)
    assert not os.path.exists(out)


def test_bad_rows(tmp_path):
    """An unknown kind code, or rows of different lengths, name the frame; nothing is written."""
    rng = np.random.default_rng(4)
    out = tmp_path / "bad.vtkhdf"
    with pytest.raises(ValueError, match="frame 1: unknown particle kind code 42"):
        write_vtkhdf([(0.0, _rows(rng, [0, 1]), None, None), (0.1, _rows(rng, [0, 42]), None, None)], out)
    rows = _rows(rng, [0, 1, 3])
    rows["body"] = rows["body"][:2]
    with pytest.raises(ValueError, match="frame 0: body has shape"):
        write_vtkhdf([(0.0, rows, None, None)], out)
    assert not os.path.exists(out) and not os.path.exists(str(out) + ".tmp")


def test_export_vtk_command(tmp_path, capsys):
    """``warpmps export-vtk RUN.h5`` writes CASE.vtkhdf beside the run file, which VTK reads with
    the frames' times (a dam break: its bodies block holds no particle in any frame); a run without
    frames, and a frames file given as the run file, are refused in one line (exit 2)."""
    from warpmps.cli import main

    if not CPU_KERNELS:
        pytest.skip(NO_CPU_REASON)
    out = tmp_path / "run"
    args = ["run", "dam_break", "--d0", "0.025", "--duration", "0.04", "--frames", "--out", str(out),  # frames at 50 fps: t = 0, 0.02, 0.04 s
            "--quiet", "--no-usd", "--device", "cpu"]
    assert main(args) == 0
    run_file = out / "dam_break.h5"
    assert main(["export-vtk", str(run_file)]) == 0
    frames = list(read_frames(str(out / "dam_break.frames.h5")))
    r = _reader(str(out / "dam_break.vtkhdf"))
    assert r.GetNumberOfSteps() == len(frames) >= 2
    r.SetStep(len(frames) - 1)
    r.Update()
    blocks = _check_step(r.GetOutput(), frames[-1])
    assert blocks["bodies"].GetNumberOfPoints() == 0 and blocks["water"].GetNumberOfPoints() > 0
    capsys.readouterr()
    assert main(["export-vtk", str(out / "dam_break.frames.h5")]) == 2
    assert "is a frames file, not a run file" in capsys.readouterr().err
    os.remove(out / "dam_break.frames.h5")
    assert main(["export-vtk", str(run_file)]) == 2
    assert "no particle frames beside" in capsys.readouterr().err


def test_run_with_vtk_option(tmp_path):
    """``warpmps run --vtk`` writes CASE.vtkhdf at the end (the frames are written for it): the last
    step VTK reads is the last frame."""
    from warpmps.cli import main

    if not CPU_KERNELS:
        pytest.skip(NO_CPU_REASON)
    out = tmp_path / "run"
    assert main(["run", "dam_break_small", "--duration", "0.02", "--set", "output_interval=0.01", "--vtk", "--out", str(out), "--quiet",
                 "--no-usd", "--device", "cpu"]) == 0
    frames = list(read_frames(str(out / "dam_break_small.frames.h5")))
    r = _reader(str(out / "dam_break_small.vtkhdf"))
    assert r.GetNumberOfSteps() == len(frames) == 2  # frames at 50 fps: t = 0 and 0.02 s
    r.SetStep(1)
    r.Update()
    _check_step(r.GetOutput(), frames[-1])

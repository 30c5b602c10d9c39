"""A full disk (ENOSPC) while a run writes its outputs ends cleanly: an OSError that keeps the errno
and names the file, no half-written tmp file, the previous run file intact, and no segfault or
"Exception ignored" noise at exit. Injected failures (the lowest write each writer makes from
Python) run in this process; a real full disk (a small tmpfs, where this test may mount one) runs
the CLI in a subprocess."""

from __future__ import annotations

import errno
import glob
import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

import warpmps
from warpmps.io.frames import FrameWriter, frames_run_id, read_frames


@pytest.fixture(scope="module")
def sim():
    s = warpmps.Simulation("dam_break_small", device="cpu")
    s.step(2)
    return s


def _leftovers(folder):
    """Half-written files: every writer's tmp names."""
    return sorted(p for p in glob.glob(os.path.join(folder, "**", "*"), recursive=True) + glob.glob(os.path.join(folder, "**", ".*"), recursive=True)
                  if ".tmp" in os.path.basename(p))


def _checkpoint_x(path):
    with h5py.File(path, "r") as f:
        assert "checkpoint" in f and f.attrs["status"] in ("completed", "running")
        return f["checkpoint/particle_x"][...], float(f.attrs["time"])


def _fail_writes_to(monkeypatch, tmp):
    """os.write fails with ENOSPC on the file ``tmp`` once it exists (after a partial write, as a
    full disk does); every other descriptor writes as usual."""
    real_write = os.write

    def write(fd, data):
        try:
            mine = os.path.samestat(os.fstat(fd), os.stat(tmp))
        except OSError:
            mine = False
        if mine:
            real_write(fd, bytes(memoryview(data).cast("B")[:100]))
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", write)


# ---------------------------------------------------------------------------------------- run file
def test_run_file_enospc_keeps_previous(sim, tmp_path, monkeypatch):
    path = str(tmp_path / "dam_break_small.h5")
    sim.write(path, status="running")
    before = open(path, "rb").read()
    x0, t0 = _checkpoint_x(path)
    sim.step(2)
    with monkeypatch.context() as m:
        _fail_writes_to(m, f"{path}.tmp-{os.getpid()}")
        with pytest.raises(OSError) as ei:
            sim.write(path)
    e = ei.value
    assert e.errno == errno.ENOSPC and e.filename == path
    assert str(e) == f"no space left on device while writing {path} (the previous run file is intact)"
    assert isinstance(e.__cause__, OSError) and e.__cause__.errno == errno.ENOSPC
    assert _leftovers(str(tmp_path)) == []
    assert open(path, "rb").read() == before  # untouched, and readable
    x, t = _checkpoint_x(path)
    assert t == t0 and np.array_equal(x, x0)
    sim.write(path)  # the disk has room again: the next write replaces it
    x1, t1 = _checkpoint_x(path)
    assert t1 == sim.time > t0 and _leftovers(str(tmp_path)) == []


def test_run_file_enospc_first_write(sim, tmp_path, monkeypatch):
    path = str(tmp_path / "out" / "first.h5")
    _fail_writes_to(monkeypatch, f"{path}.tmp-{os.getpid()}")
    with pytest.raises(OSError) as ei:
        sim.write(path)
    assert ei.value.errno == errno.ENOSPC and path in str(ei.value) and "no run file was written" in str(ei.value)
    assert not os.path.exists(path) and _leftovers(str(tmp_path)) == []


def test_run_file_failed_rename_and_open(sim, tmp_path, monkeypatch):
    """Any failed step (the tmp file cannot be created, the rename fails) is an OSError naming the
    file, with nothing left behind."""
    path = str(tmp_path / "r.h5")
    sim.write(path)
    before = open(path, "rb").read()

    def no_replace(src, dst):
        raise OSError(errno.EIO, "Input/output error")

    with monkeypatch.context() as m:
        m.setattr(os, "replace", no_replace)
        with pytest.raises(OSError) as ei:
            sim.write(path)
    assert ei.value.errno == errno.EIO and str(ei.value) == f"input/output error while writing {path} (the previous run file is intact)"
    assert _leftovers(str(tmp_path)) == [] and open(path, "rb").read() == before
    real_open = os.open

    def no_space_open(p, *a, **k):
        if str(p).startswith(path + ".tmp-"):
            raise OSError(errno.ENOSPC, "No space left on device", p)
        return real_open(p, *a, **k)

    with monkeypatch.context() as m:
        m.setattr(os, "open", no_space_open)
        with pytest.raises(OSError) as ei:
            sim.write(path)
    assert ei.value.errno == errno.ENOSPC and path in str(ei.value) and open(path, "rb").read() == before


# ---------------------------------------------------------------------------------------- USD
@pytest.mark.parametrize("kind", ["oserror", "tf_error"])
def test_usd_frame_enospc(sim, tmp_path, monkeypatch, kind):
    pytest.importorskip("pxr")
    from pxr import Sdf, Tf, Usd, UsdGeom

    from warpmps.io.usd import UsdWriter

    stage = str(tmp_path / "dam_break_small.usdc")
    w = UsdWriter(stage, fps=1e5, run_id="run-7")
    w.begin(sim)
    w.write(sim)
    sim.step(1)
    frame = w.frame_of(sim.time)
    real_save = Sdf.Layer.Save

    def save(layer, *a, **k):
        if ".tmp_frame_" in layer.realPath:  # a truncated frame, then the error pxr gives on a full disk
            with open(layer.realPath, "wb") as f:
                f.write(b"PXR-USDC\0\0\0\0")
            if kind == "tf_error":
                Tf.RaiseRuntimeError("Error occurred writing file: No space left on device")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(layer, *a, **k)

    with monkeypatch.context() as m:
        m.setattr(Sdf.Layer, "Save", save)
        with pytest.raises(OSError) as ei:
            w.write(sim)
    e = ei.value
    name = os.path.join(w.dir, f"frame_{frame:06d}.usdc")
    assert e.errno == errno.ENOSPC and e.filename == name
    assert str(e) == f"no space left on device while writing {name} (the stage keeps the 1 frame written before)"
    if kind == "tf_error":
        assert isinstance(e.__cause__, Tf.ErrorException)
    assert _leftovers(str(tmp_path)) == [] and not os.path.exists(name)
    st = Usd.Stage.Open(stage)
    assert UsdGeom.Points(st.GetPrimAtPath("/World/Water")).GetPointsAttr().GetTimeSamples() == [float(w.frames[0])]
    assert st.GetRootLayer().customLayerData["warpmps_run_id"] == "run-7"
    del st
    w.write(sim)  # room again: the same frame is written
    assert w.frames[-1] == frame and os.path.exists(name) and _leftovers(str(tmp_path)) == []


def test_usd_stage_and_static_enospc(sim, tmp_path, monkeypatch):
    """The stage file and the static layer: the same (an OSError naming them, nothing left)."""
    pytest.importorskip("pxr")
    from pxr import Sdf

    from warpmps.io.usd import UsdWriter

    real_save = Sdf.Layer.Save

    def failing(marker):
        def save(layer, *a, **k):
            if marker in layer.realPath:
                raise OSError(errno.ENOSPC, "No space left on device")
            return real_save(layer, *a, **k)

        return save

    stage = str(tmp_path / "s.usdc")
    w = UsdWriter(stage, fps=1e5)
    with monkeypatch.context() as m:
        m.setattr(Sdf.Layer, "Save", failing(".tmp_static"))
        with pytest.raises(OSError) as ei:
            w.begin(sim)
    assert ei.value.errno == errno.ENOSPC and "static.usdc" in str(ei.value) and _leftovers(str(tmp_path)) == []
    w.begin(sim)
    w.write(sim)
    sim.step(1)
    with monkeypatch.context() as m:
        m.setattr(Sdf.Layer, "Save", failing("s.usdc.tmp"))
        with pytest.raises(OSError) as ei:
            w.write(sim)
    assert ei.value.errno == errno.ENOSPC and str(ei.value) == f"no space left on device while writing {stage} (the previous stage is intact)"
    assert _leftovers(str(tmp_path)) == []


# ---------------------------------------------------------------------------------------- frames
def test_frames_enospc(sim, tmp_path, monkeypatch):
    path = str(tmp_path / "dam_break_small.frames.h5")
    w = FrameWriter(path, run_id="run-7")
    w.write(sim)
    sim.step(1)
    w.write(sim)
    real_flush = h5py.File.flush

    def flush(f):
        if os.path.abspath(f.filename) == os.path.abspath(path):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_flush(f)

    sim.step(1)
    with monkeypatch.context() as m:
        m.setattr(h5py.File, "flush", flush)
        with pytest.raises(OSError) as ei:
            w.write(sim)
    e = ei.value
    assert e.errno == errno.ENOSPC and e.filename == path
    assert str(e) == f"no space left on device while writing {path} (it keeps the 2 frames written before)"
    assert w.f is None and w.failed is e  # closed, and marked failed
    with pytest.raises(OSError, match="no longer written") as ei2:
        w.write(sim)  # later frames: a clear error, the broken handle is not touched
    assert ei2.value.errno == errno.ENOSPC
    w.close()
    frames = list(read_frames(path))
    assert len(frames) == 2 and frames[0][0] < frames[1][0]
    assert frames_run_id(path) == "run-7" and _leftovers(str(tmp_path)) == []


def test_frames_enospc_at_creation_leaves_nothing(sim, tmp_path, monkeypatch):
    path = str(tmp_path / "new.frames.h5")

    def flush(f):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(h5py.File, "flush", flush)
    with pytest.raises(OSError) as ei:
        FrameWriter(path).write(sim)
    assert ei.value.errno == errno.ENOSPC and "no frame was written" in str(ei.value) and not os.path.exists(path)


def test_run_ids(sim, tmp_path):
    a = str(tmp_path / "a.frames.h5")
    w = FrameWriter(a, run_id="2026-01-02T03:04:05-abcd")
    w.write(sim)
    w.close()
    assert frames_run_id(a) == "2026-01-02T03:04:05-abcd"
    r = FrameWriter(a)  # a restart keeps the id of its frames file
    r.resume(sim.time)
    r.close()
    assert frames_run_id(a) == "2026-01-02T03:04:05-abcd" and len(list(read_frames(a))) == 1
    b = str(tmp_path / "b.frames.h5")
    w = FrameWriter(b)
    w.write(sim)
    w.close()
    assert frames_run_id(b) is None
    pytest.importorskip("pxr")
    from pxr import Usd

    from warpmps.io.usd import UsdWriter

    for rid, stage in (("r-1", str(tmp_path / "with.usdc")), (None, str(tmp_path / "without.usdc"))):
        u = UsdWriter(stage, fps=10, run_id=rid)
        u.begin(sim)
        u.write(sim)
        st = Usd.Stage.Open(stage)
        assert st.GetRootLayer().customLayerData.get("warpmps_run_id") == rid
        del st


# ---------------------------------------------------------------------------------------- a real full disk
@pytest.fixture
def small_disk(tmp_path):
    """A 2 MiB tmpfs at tmp_path/disk (root only, in some containers): skipped where it cannot be
    mounted; unmounted at the end."""
    disk = tmp_path / "disk"
    disk.mkdir()
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(disk)], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError) as e:
        pytest.skip(f"cannot mount a tmpfs here: {e}")
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {(r.stderr or r.stdout).strip() or 'mount exited ' + str(r.returncode)}")
    try:
        yield str(disk)
    finally:
        if subprocess.run(["umount", str(disk)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def _free(folder):
    st = os.statvfs(folder)
    return st.f_bavail * st.f_frsize


def _fill(disk, leave):
    """Fill the disk but ``leave`` bytes (to the page)."""
    fd = os.open(os.path.join(disk, "filler"), os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    try:
        while _free(disk) > leave:
            os.write(fd, b"\0" * min(65536, max(4096, _free(disk) - leave)))
    except OSError as e:
        if e.errno != errno.ENOSPC:
            raise
    finally:
        os.close(fd)
    assert _free(disk) <= leave


CLI = [sys.executable, "-m", "warpmps", "run", "dam_break_small", "--device", "cpu", "--duration", "0.01", "--frames", "--quiet"]


@pytest.fixture(scope="module")
def full_size(tmp_path_factory):
    """Bytes a whole run of CLI writes (on a roomy disk): the free space of each case is a share of it."""
    out = str(tmp_path_factory.mktemp("roomy"))
    r = subprocess.run(CLI + ["--out", out], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return sum(os.path.getsize(p) for p in glob.glob(os.path.join(out, "**", "*"), recursive=True) if os.path.isfile(p))


def _check_outputs_readable(out):
    run = os.path.join(out, "dam_break_small.h5")
    if os.path.exists(run):
        _checkpoint_x(run)
    frames = os.path.join(out, "dam_break_small.frames.h5")
    if os.path.exists(frames):
        assert len(list(read_frames(frames))) >= 1
    stage = os.path.join(out, "dam_break_small.usdc")
    if os.path.exists(stage):
        from pxr import Usd

        assert Usd.Stage.Open(stage).GetPrimAtPath("/World/Water").IsValid()


@pytest.mark.parametrize("share", [0.1, 0.3, 0.5, 0.8, 1.2])  # the writers in turn: USD static and frame, frames file, run file, its rewrite
def test_cli_on_a_full_disk(small_disk, full_size, share):
    out = os.path.join(small_disk, "out")
    _fill(small_disk, int(share * full_size))
    r = subprocess.run(CLI + ["--out", out], capture_output=True, text=True, timeout=300)
    err = r.stderr
    assert r.returncode == 4, err  # a failed write (cli.EXIT_IO), not a segfault (139)
    assert "Exception ignored" not in err and "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("warpmps: error:"), err
    assert "no space left on device while writing" in last and out in last, err
    assert _leftovers(small_disk) == [], err
    os.remove(os.path.join(small_disk, "filler"))
    _check_outputs_readable(out)


def test_cli_on_a_disk_with_no_room(small_disk):
    out = os.path.join(small_disk, "out")
    os.makedirs(out)
    _fill(small_disk, 0)
    r = subprocess.run(CLI + ["--out", out], capture_output=True, text=True, timeout=300)
    assert r.returncode not in (0, 139, -11) and "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("warpmps: error:"), r.stderr
    assert not os.path.exists(os.path.join(out, ".warpmps.lock"))  # no empty lock left behind


def test_frames_on_a_full_disk_keep_their_frames(small_disk):
    """The frames file on a real full disk: the OSError, the frames flushed before readable, and a
    clean exit (no HDF5 object left open on the failing file)."""
    script = textwrap.dedent(f"""
        import errno, os, numpy as np
        from warpmps.io.frames import FrameWriter
        path = os.path.join({small_disk!r}, "f.frames.h5")
        rng = np.random.default_rng(0)
        def snap(t, n=3000):
            rows = {{"position": rng.random((n, 3)).astype("f4"), "velocity": rng.random((n, 3)).astype("f4"), "id": np.arange(n, dtype="i4"),
                    "diameter": np.full(n, 0.01, "f4"), "kind": np.zeros(n, "i1"), "pressure": rng.random(n).astype("f4")}}
            return (t, rows, None, None, 0)
        w = FrameWriter(path, run_id="r")
        for k in range(3):
            w.write_snapshot(snap(0.1 * k))
        st = os.statvfs({small_disk!r})
        with open(os.path.join({small_disk!r}, "filler"), "wb") as f:
            f.write(b"\\0" * max(0, st.f_bavail * st.f_frsize - 8192))
        try:
            for k in range(3, 100):
                w.write_snapshot(snap(0.1 * k))
        except OSError as e:
            assert e.errno == errno.ENOSPC and e.filename == path, e
            print("FAILED", w._count)
        w.close()
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    kept = int(r.stdout.split()[-1])
    assert r.stdout.startswith("FAILED") and kept >= 3
    path = os.path.join(small_disk, "f.frames.h5")
    frames = list(read_frames(path))
    assert len(frames) == kept and frames_run_id(path) == "r"
    for t, rows, _, _ in frames:
        assert len(np.unique(rows["id"])) == len(rows["id"]) == 3000 and np.all(rows["diameter"] > 0)

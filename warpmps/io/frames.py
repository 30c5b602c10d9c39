"""Particle frames in HDF5, appended one frame at a time (``CASE.frames.h5``).

Layout (all chunked and gzip-compressed, growing along the first axis):
``/frames/time`` [F] (s), ``/frames/offset`` [F + 1] (frame k is rows offset[k]:offset[k+1] of the
particle datasets, so the count may change between frames), ``/frames/position`` [P, 3] (m),
``/frames/velocity`` [P, 3] (m/s), ``/frames/id`` [P], ``/frames/diameter`` [P] (m),
``/frames/kind`` [P] (kind codes, names in the ``kinds`` attribute), ``/frames/pressure`` [P] (Pa),
``/frames/body`` [P] (the body a particle belongs to, -1: none; absent in files written before it),
and ``/frames/body_position`` [F, K, 3], ``/frames/body_orientation`` [F, K, 4] (x, y, z, w).
The file is written in HDF5's single-writer/multiple-reader mode and flushed after every frame,
so a run that is killed leaves a file that SWMR readers (``h5py.File(path, "r", swmr=True)``, as
:func:`read_frames` does) open, holding every whole frame (``offset`` and ``time`` are extended
last). A restart rebuilds the file from such a read. The root attribute ``run_id`` (when given)
names the run (:func:`frames_run_id`).

A failed write (a full disk) raises an ``OSError`` (:class:`warpmps.io.hdf5.OutputWriteError`, with
the errno) naming the file; the writer then closes the file without writing any more to it (so no
HDF5 object is left open on it) and refuses later frames. The file is left as a killed run leaves
it: the frames flushed before open with :func:`read_frames`.
"""

from __future__ import annotations

import json
import os

import h5py
import numpy as np

from ..model import KIND_NAMES
from . import ensure_parent
from .hdf5 import OutputWriteError, remove_quietly, write_error


def _discard_writes(f):
    """Point the descriptor HDF5 writes ``f`` through at a scratch file in memory, so that what it
    still holds (its caches, written when each object closes) goes nowhere and closing never fails
    on a full disk; the file on disk keeps what reached it before."""
    if os.name != "posix":
        return
    try:
        fd = f.id.get_vfd_handle()
    except Exception:
        return
    if not isinstance(fd, int) or fd <= 2:
        return
    try:
        sink = os.memfd_create("warpmps-discarded") if hasattr(os, "memfd_create") else os.open(os.devnull, os.O_RDWR)
    except OSError:
        sink = os.open(os.devnull, os.O_RDWR)
    try:
        os.dup2(sink, fd)
    finally:
        os.close(sink)


class FrameWriter:
    """Appends frames to ``path``. kinds: the particle kinds written (None: all); run_id: a string
    stored as the root attribute ``run_id`` (None: none)."""

    def __init__(self, path, kinds=None, run_id=None):
        self.path = os.fspath(path)
        self.kinds = None if kinds is None else [KIND_NAMES[k] for k in kinds]
        self.run_id = None if run_id is None else str(run_id)
        self.f = None
        self.failed = None  # the OSError that stopped the writer
        self._ds = {}  # the open datasets: each stays open, so HDF5 writes its data at flush, where a failure is seen
        self._count = 0  # frames flushed
        self._file = self.path  # the file written: path, or its rebuild during resume()
        self._note = None  # what a failure leaves, when not the frames flushed
        self._with_body = True  # the body column; a file written before it is continued without it (resume)

    def _check(self):
        if self.failed is not None:
            raise OutputWriteError(self.failed.errno, f"{self.path} is no longer written after a failed write: {self.failed}",
                                   self.path) from self.failed

    def _fail(self, exc, created=False):
        """After a failed write: close the file without writing more to it, mark the writer failed,
        and return the OSError to raise (a file holding no frame, or a rebuild, is removed)."""
        f = self.f
        if f is not None:
            _discard_writes(f)
            try:
                f.close()  # closes every object of the file, the open datasets included
            except Exception:
                pass
        self.f, self._ds = None, {}
        empty = created or self._count == 0  # a file holding no frame is not left behind
        if self._note is not None:
            note = self._note
        elif empty:
            note = "no frame was written"
        else:
            note = f"it keeps the {self._count} frame{'' if self._count == 1 else 's'} written before"
        if empty or self._file != self.path:
            remove_quietly(self._file)
        self.failed = write_error(exc, self.path, note)
        return self.failed

    def _open_datasets(self):
        g = self.f["frames"]
        self._ds = {name: g[name] for name in g}
        self._ds[""] = g  # kept open too: no object of the file closes before the file does
        self._count = max(0, len(self._ds["offset"]) - 1)

    def _create(self, n_bodies):
        try:
            self.f = h5py.File(ensure_parent(self._file), "w", libver="latest")
            self._build(self.f, n_bodies)
        except Exception as e:
            raise self._fail(e, created=True) from e

    def _build(self, f, n_bodies):
        if self.run_id is not None:
            f.attrs["run_id"] = self.run_id
        # every object created is kept until the file closes: one dropped here would be closed by
        # h5py's dealloc, whose failed write on a full disk is only printed and breaks HDF5's state
        ds = self._ds = {"": f.create_group("frames")}
        g = ds[""]
        g.attrs["kinds"] = json.dumps(KIND_NAMES)
        opts = dict(compression="gzip", compression_opts=1)
        ds["time"] = g.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        ds["offset"] = g.create_dataset("offset", data=np.zeros(1, np.int64), maxshape=(None,), chunks=(1024,))
        for name, width, dtype in (("position", 3, "f4"), ("velocity", 3, "f4"), ("id", 0, "i4"), ("diameter", 0, "f4"), ("kind", 0, "i1"),
                                   ("pressure", 0, "f4")) + ((("body", 0, "i4"),) if self._with_body else ()):
            shape, maxshape, chunks = ((0, width), (None, width), (65536, width)) if width else ((0,), (None,), (65536,))
            ds[name] = g.create_dataset(name, shape=shape, maxshape=maxshape, dtype=dtype, chunks=chunks, **opts)
        if n_bodies:
            ds["body_position"] = g.create_dataset("body_position", shape=(0, n_bodies, 3), maxshape=(None, n_bodies, 3), dtype="f8",
                                                   chunks=(64, n_bodies, 3))
            ds["body_orientation"] = g.create_dataset("body_orientation", shape=(0, n_bodies, 4), maxshape=(None, n_bodies, 4), dtype="f8",
                                                      chunks=(64, n_bodies, 4))
        for name, unit in (("time", "s"), ("position", "m"), ("velocity", "m/s"), ("diameter", "m"), ("pressure", "Pa")):
            ds[name].attrs["units"] = unit
        self._count = 0
        f.swmr_mode = True

    def write(self, sim):
        self.write_snapshot(self.snapshot(sim))

    def snapshot(self, sim):
        """Copy one frame from the device: (time, rows, body positions, body orientations, body count)."""
        n = sim.particle_count
        kind = sim.model.particle_kind.numpy()[:n]
        sel = np.ones(n, bool) if self.kinds is None else np.isin(kind, self.kinds)
        bs = sim.body_state() if sim.model.body_count else None
        rows = {"position": sim.state.particle_x.numpy()[:n][sel], "velocity": sim.state.particle_v.numpy()[:n][sel],
                "id": sim.model.particle_id.numpy()[:n][sel], "diameter": sim.model.particle_diameter.numpy()[:n][sel],
                "kind": kind[sel].astype(np.int8), "pressure": sim.state.particle_p.numpy()[:n][sel],
                "body": sim.model.particle_body.numpy()[:n][sel]}
        return (sim.time, rows, None if bs is None else bs["position"], None if bs is None else bs["orientation"], sim.model.body_count)

    def write_snapshot(self, snap):
        time_, rows, bp, bo, n_bodies = snap
        self._check()
        if self.f is None:
            self._create(n_bodies)
        self._append(time_, rows, bp, bo)

    def _append(self, time_, rows, body_position, body_orientation):
        self._check()
        try:
            self._append_open(time_, rows, body_position, body_orientation)
        except Exception as e:
            raise self._fail(e) from e
        self._count += 1

    def _append_open(self, time_, rows, body_position, body_orientation):
        g = self._ds
        start = int(g["offset"][-1])
        end = start + len(rows["position"])
        if "body" in g and "body" not in rows:  # rows made without the column: no body
            rows = dict(rows, body=np.full(end - start, -1, np.int32))
        elif "body" not in g and "body" in rows:  # a file from before the column, continued as it was
            rows = {k: v for k, v in rows.items() if k != "body"}
        for name, data in rows.items():
            ds = g[name]
            ds.resize(end, axis=0)
            ds[start:end] = data
        if body_position is not None:
            for name, val in (("body_position", body_position), ("body_orientation", body_orientation)):
                ds = g[name]
                ds.resize(ds.shape[0] + 1, axis=0)
                ds[-1] = val
        self.f.flush()  # the rows on disk before the frame is counted: a failed flush leaves time and offset as they were
        ds = g["time"]
        ds.resize(ds.shape[0] + 1, axis=0)
        ds[-1] = time_
        ds = g["offset"]
        ds.resize(ds.shape[0] + 1, axis=0)
        ds[-1] = end
        self.f.flush()

    def resume(self, t):
        """Continue after a restart, keeping the frames at times <= t (s). The file is rebuilt from
        a read-only (SWMR) read, because a writer that was killed leaves it flagged as open."""
        if not os.path.exists(self.path):
            return
        kept = [fr for fr in read_frames(self.path) if fr[0] <= t + 1e-9 * max(1.0, abs(t))]
        if self.run_id is None:  # the restarted run keeps its id
            self.run_id = frames_run_id(self.path)
        if kept and "body" not in kept[0][1]:
            self._with_body = False  # continued without the body column: -1 would say "no body" for its earlier frames
        self._file = self.path + ".tmp"
        self._note = "the frames file before the restart is intact"
        try:
            for time_, rows, bp, bo in kept:
                if self.f is None:
                    self._create(0 if bp is None else len(bp))
                self._append(time_, rows, bp, bo)
            if self.f is not None:
                self._close()
                try:
                    os.replace(self._file, self.path)
                except OSError as e:
                    raise self._fail(e) from e
        finally:
            if os.path.exists(self._file):
                remove_quietly(self._file)
            self._file, self._note = self.path, None
        if kept:
            try:
                self.f = h5py.File(self.path, "a", libver="latest")
                self._open_datasets()
                self.f.swmr_mode = True
            except Exception as e:
                raise self._fail(e) from e

    def _close(self):
        """Close the file; a failed close (its last data not written) fails the writer."""
        if self.f is None:
            return
        try:
            self.f.close()
        except Exception as e:
            raise self._fail(e) from e
        self.f, self._ds = None, {}

    def close(self):
        """Flush and close the file (an OSError naming it when that fails; nothing to do after a failure)."""
        self._close()


class CutShortError(OSError, ValueError):
    """A file shorter than its HDF5 superblock says: an OSError (HDF5 cannot read it) that is also a
    ValueError (bad input, not a failed write: the CLI exits 2)."""


HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def check_whole(path):
    """Raise CutShortError naming ``path`` when the file is shorter than the end the HDF5 superblock
    records (a copy or download cut short). HDF5 refuses such a file at once in a plain open,
    but a SWMR open retries each metadata read that fails its checksum, with growing waits: a cut
    frames file would hang its reader. Superblock versions 2 and 3 (what ``libver="latest"``
    writes) are checked; other files are left to HDF5."""
    with open(path, "rb") as fh:
        head = fh.read(48)
        size = os.fstat(fh.fileno()).st_size
    if len(head) < 12 or head[:8] != HDF5_SIGNATURE or head[8] not in (2, 3):
        return
    o = head[9]  # size of addresses (bytes)
    if o not in (2, 4, 8) or len(head) < 12 + 3 * o:
        return
    base = int.from_bytes(head[12:12 + o], "little")
    end = int.from_bytes(head[12 + 2 * o:12 + 3 * o], "little")
    if base + end > size:
        raise CutShortError(f"{path} is cut short: {size} bytes, where its HDF5 superblock records {base + end} "
                            "(a copy or transfer that did not finish?); it cannot be read")


def _open_swmr(path):
    check_whole(path)
    return h5py.File(path, "r", libver="latest", swmr=True)


def frames_run_id(path):
    """The run id stored in the frames file ``path`` (its root attribute ``run_id``), or None."""
    with _open_swmr(path) as f:
        rid = f.attrs.get("run_id")
    if rid is None:
        return None
    return rid.decode() if isinstance(rid, bytes) else str(rid)


def _whole_frames(t, off, rows, body_rows=None):
    """How many frames are whole: a write that failed part-way (a full disk) can leave ``time`` or
    ``offset`` longer than what was written into them (values 0); the frames end before the first
    whose time goes back or whose rows are not there."""
    nf = min(len(t), len(off) - 1)
    if body_rows is not None:
        nf = min(nf, body_rows)
    for k in range(nf):
        if not (off[k] <= off[k + 1] <= rows and np.isfinite(t[k]) and (k == 0 or t[k] >= t[k - 1])):
            return k
    return nf


ROW_NAMES = ("position", "velocity", "id", "diameter", "kind", "pressure", "body")  # "body": not in older files
"""The per-particle datasets of a frames file."""


class FramesFile:
    """A frames file open for reading (SWMR, so a file a running or killed writer left opens):
    ``times`` [F] (s) of its whole frames, ``frame(k)`` one of them. A file without the frames
    datasets raises KeyError; one HDF5 cannot read, OSError."""

    def __init__(self, path):
        self.f = _open_swmr(path)
        try:
            g = self.g = self.f["frames"]
            t = g["time"][...]
            off = g["offset"][...]
            nf = _whole_frames(t, off, min(len(g[name]) for name in ROW_NAMES if name in g), len(g["body_position"]) if "body_position" in g else None)
            self.times = t[:nf]
            self.offset = off[: nf + 1]
        except BaseException:
            self.f.close()
            raise

    def __len__(self):
        return len(self.times)

    def frame(self, k, names=ROW_NAMES):
        """(time, dict of per-particle arrays ``names``, body positions or None, orientations or None)."""
        g = self.g
        a, b = int(self.offset[k]), int(self.offset[k + 1])
        rows = {name: g[name][a:b] for name in names if name in g}
        bp = g["body_position"][k] if "body_position" in g else None
        bo = g["body_orientation"][k] if "body_orientation" in g else None
        return float(self.times[k]), rows, bp, bo

    def close(self):
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_frames(path):
    """Yield (time, dict of per-particle arrays, body positions or None, orientations or None)."""
    with FramesFile(path) as ff:
        for k in range(len(ff)):
            yield ff.frame(k)
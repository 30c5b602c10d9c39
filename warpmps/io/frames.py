"""Particle frames in HDF5, appended one frame at a time (``CASE.frames.h5``).

Layout (all chunked and gzip-compressed, growing along the first axis):
``/frames/time`` [F] (s), ``/frames/offset`` [F + 1] (frame k is rows offset[k]:offset[k+1] of the
particle datasets, so the count may change between frames), ``/frames/position`` [P, 3] (m),
``/frames/velocity`` [P, 3] (m/s), ``/frames/id`` [P], ``/frames/diameter`` [P] (m),
``/frames/kind`` [P] (kind codes, names in the ``kinds`` attribute), ``/frames/pressure`` [P] (Pa),
and ``/frames/body_position`` [F, K, 3], ``/frames/body_orientation`` [F, K, 4] (x, y, z, w).
The file is written in HDF5's single-writer/multiple-reader mode and flushed after every frame,
so a run that is killed leaves a file that SWMR readers (``h5py.File(path, "r", swmr=True)``, as
:func:`read_frames` does) open, holding every whole frame (``offset`` and ``time`` are extended
last). A restart rebuilds the file from such a read.
"""

from __future__ import annotations

import json
import os

import h5py
import numpy as np

from ..model import KIND_NAMES
from . import ensure_parent


class FrameWriter:
    def __init__(self, path, kinds=None):
        self.path = os.fspath(path)
        self.kinds = None if kinds is None else [KIND_NAMES[k] for k in kinds]
        self.f = None

    def _create(self, n_bodies):
        f = h5py.File(ensure_parent(self.path), "w", libver="latest")
        g = f.create_group("frames")
        g.attrs["kinds"] = json.dumps(KIND_NAMES)
        opts = dict(compression="gzip", compression_opts=1)
        g.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        g.create_dataset("offset", data=np.zeros(1, np.int64), maxshape=(None,), chunks=(1024,))
        for name, width, dtype in (("position", 3, "f4"), ("velocity", 3, "f4"), ("id", 0, "i4"), ("diameter", 0, "f4"), ("kind", 0, "i1"),
                                   ("pressure", 0, "f4")):
            shape, maxshape, chunks = ((0, width), (None, width), (65536, width)) if width else ((0,), (None,), (65536,))
            g.create_dataset(name, shape=shape, maxshape=maxshape, dtype=dtype, chunks=chunks, **opts)
        if n_bodies:
            g.create_dataset("body_position", shape=(0, n_bodies, 3), maxshape=(None, n_bodies, 3), dtype="f8", chunks=(64, n_bodies, 3))
            g.create_dataset("body_orientation", shape=(0, n_bodies, 4), maxshape=(None, n_bodies, 4), dtype="f8", chunks=(64, n_bodies, 4))
        for name, unit in (("time", "s"), ("position", "m"), ("velocity", "m/s"), ("diameter", "m"), ("pressure", "Pa")):
            g[name].attrs["units"] = unit
        f.swmr_mode = True
        self.f = f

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
                "kind": kind[sel].astype(np.int8), "pressure": sim.state.particle_p.numpy()[:n][sel]}
        return (sim.time, rows, None if bs is None else bs["position"], None if bs is None else bs["orientation"], sim.model.body_count)

    def write_snapshot(self, snap):
        time_, rows, bp, bo, n_bodies = snap
        if self.f is None:
            self._create(n_bodies)
        self._append(time_, rows, bp, bo)

    def _append(self, time_, rows, body_position, body_orientation):
        g = self.f["frames"]
        start = int(g["offset"][-1])
        end = start + len(rows["position"])
        for name, data in rows.items():
            ds = g[name]
            ds.resize(end, axis=0)
            ds[start:end] = data
        if body_position is not None:
            for name, val in (("body_position", body_position), ("body_orientation", body_orientation)):
                ds = g[name]
                ds.resize(ds.shape[0] + 1, axis=0)
                ds[-1] = val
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
        final = self.path
        self.path = final + ".tmp"
        try:
            for time_, rows, bp, bo in kept:
                if self.f is None:
                    self._create(0 if bp is None else len(bp))
                self._append(time_, rows, bp, bo)
            if self.f is not None:
                self.f.close()
                self.f = None
                os.replace(self.path, final)
        finally:
            if os.path.exists(self.path):
                os.remove(self.path)
            self.path = final
        if kept:
            f = h5py.File(self.path, "a", libver="latest")
            f.swmr_mode = True
            self.f = f

    def close(self):
        if self.f is not None:
            self.f.close()
            self.f = None


def read_frames(path):
    """Yield (time, dict of per-particle arrays, body positions or None, orientations or None)."""
    with h5py.File(path, "r", libver="latest", swmr=True) as f:
        g = f["frames"]
        t = g["time"][...]
        off = g["offset"][...]
        nf = min(len(t), len(off) - 1)
        for k in range(nf):
            a, b = int(off[k]), int(off[k + 1])
            rows = {name: g[name][a:b] for name in ("position", "velocity", "id", "diameter", "kind", "pressure")}
            bp = g["body_position"][k] if "body_position" in g else None
            bo = g["body_orientation"][k] if "body_orientation" in g else None
            yield float(t[k]), rows, bp, bo

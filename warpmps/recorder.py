"""Recorder: the files of a run, written while it runs, the same from Python and from the CLI.

    sim = warpmps.Simulation("dam_break", device="cpu")
    rec = warpmps.Recorder("out", usd=True, frames=False)
    sim.run(0.1, outputs=rec)          # out/dam_break.h5, out/dam_break.usdc (+ .usd_frames/)
    rec.paths                           # every file written

Files (``NAME`` is the case name unless given):

- ``DIR/NAME.h5``: the run file (configuration, series, bodies, checkpoint; see
  :mod:`warpmps.io.hdf5`), rewritten atomically every ``checkpoint_interval`` simulated seconds
  (default: a tenth of the run) and at the end.
- ``DIR/NAME.usdc`` (``usd=True``): the USD stage, one frame every ``1/fps`` s (fps: the largest
  rate <= 50 that the output interval divides), frames in ``DIR/NAME.usd_frames/``.
- ``DIR/NAME.frames.h5`` (``frames=True``): every particle at every frame.

Frames are copied off the device at output times and written by one background thread, in
order, while the next steps run; a checkpoint waits for the frames before it, so the run file never
points past frames that are not on disk. A restarted Simulation (``Simulation.restart``) resumes
the files beside its run file: the USD stage and frames keep what is before the checkpoint.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import time
import uuid
from concurrent.futures import ThreadPoolExecutor

from .config import ConfigError
from .scene import _not_a_stem

LOCK_NAME = ".warpmps.lock"


class FolderBusy(ConfigError):
    """Another run owns the output folder (its lock file names the process and host)."""


class OutputLock:
    """``DIR/.warpmps.lock``: one run at a time writes into a folder.

    The owner holds an exclusive ``flock`` on the lock file for as long as it runs, and writes its
    PID, host, case and start time into it. The kernel drops the flock when the process ends, however
    it ends, so a lock file left by a killed run is free to take (it is reported as stale, naming
    its owner), an empty or unreadable one too, and a recycled PID does not matter. A second run
    finds the flock held and refuses with :class:`FolderBusy`, naming the owner. A lock file that
    names another host is refused too (a shared file system may not carry flocks between hosts).
    """

    def __init__(self, folder, case="?"):
        self.path = os.path.join(os.fspath(folder), LOCK_NAME)
        self.case = case
        self.stale = None  # the owner of a stale lock that was replaced
        self.held = False
        self._fd = None

    def acquire(self):
        import fcntl

        if self.held:
            return self
        me = {"pid": os.getpid(), "host": socket.gethostname(), "case": self.case, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        for _ in range(5):
            fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise FolderBusy(self._busy(self._owner())) from None
            try:
                if os.fstat(fd).st_ino != os.stat(self.path).st_ino:  # released and removed while we opened it: again
                    os.close(fd)
                    continue
            except FileNotFoundError:
                os.close(fd)
                continue
            owner = self._owner()
            if owner is not None and owner.get("host") not in (None, socket.gethostname()):
                os.close(fd)
                raise FolderBusy(self._busy(owner))
            try:
                os.ftruncate(fd, 0)
                os.write(fd, json.dumps(me).encode())
                os.fsync(fd)
            except OSError as e:  # e.g. no space left for the lock's few bytes: leave no empty lock behind
                self._remove_and_close(fd)
                raise OSError(e.errno, f"cannot write the lock file {self.path}: {e.strerror or e}") from None
            self.stale = owner if owner else None
            self._fd = fd
            self.held = True
            return self
        raise FolderBusy(f"cannot take the lock {self.path}: it keeps being replaced")

    def _busy(self, owner):
        who = "an unreadable lock" if not owner else (f"run {owner.get('case', '?')!r} (PID {owner.get('pid')} on "
                                                     f"{owner.get('host')}, started {owner.get('started', '?')})")
        return (f"--out = {os.path.dirname(self.path)!r} is in use by {who}: wait for it to end, give another --out, "
                f"or remove {self.path} if that run is gone")

    def _owner(self):
        try:
            with open(self.path) as f:
                return json.load(f)
        except (OSError, ValueError):
            return None

    def _remove_and_close(self, fd):
        try:
            os.remove(self.path)
        except OSError:
            pass
        os.close(fd)

    def release(self):
        if self.held:
            self.held = False
            fd, self._fd = self._fd, None
            self._remove_and_close(fd)  # removed while still locked: a waiting opener sees another inode and retries

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False


def run_files(stem):
    """The files a run with this stem (``DIR/NAME``) writes."""
    return [stem + ".h5", stem + ".usdc", stem + ".usd_frames", stem + ".frames.h5"]


MAX_FRAME_STEP = 2**31 - 1
"""The most output intervals between two frames (frame_step's k)."""


def frame_step(output_interval, fps=None):
    """(frames per second, samples per frame): every k-th sample is a frame, k >= 1 an integer."""
    if fps is None:
        k = max(1, int(round(1.0 / (50.0 * output_interval) + 0.4999999)))
        return 1.0 / (k * output_interval), k
    from .config import _is_real

    if not (_is_real(fps) and math.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps = {fps!r} must be > 0")
    k = 1.0 / (fps * output_interval)
    if k > MAX_FRAME_STEP:  # a frame every 4e19 samples did not fit the run file's int64 attribute
        raise ConfigError(f"fps = {fps:g}: a frame every {k:.3g} output intervals; allowed {1.0 / output_interval:g} / k for k = 1.."
                          f"{MAX_FRAME_STEP} (at least {1.0 / (MAX_FRAME_STEP * output_interval):.3g} frames per second)")
    if k < 1 - 1e-9 or abs(k - round(k)) > 1e-6 * k:
        raise ConfigError(f"fps = {fps:g}: a frame must be a whole number of output intervals ({output_interval:g} s); allowed: "
                          f"{1.0 / output_interval:g} / k for k = 1, 2, 3, ...")
    return fps, int(round(k))


def _stored_run_id(path):
    import h5py

    try:
        with h5py.File(path, "r") as f:
            rid = f.attrs.get("run_id")
    except OSError:
        return None
    return None if rid is None else str(rid)


def check_out_dir(path, label="--out"):
    """The output directory must exist or be creatable, and be writable."""
    import tempfile

    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".warpmps-write-test-"):
            pass
    except OSError as e:
        raise ConfigError(f"{label} = {path!r} cannot be written ({e.strerror or e}): give a writable directory") from None


class Recorder:
    """Writes a run's files while Simulation.run advances (``sim.run(T, outputs=recorder)``).

    Args:
        out: output directory (created if missing).
        name: file stem (default: the case name).
        usd: write the USD stage. fps: its frame rate (None: from the output interval).
        usd_kinds: particle kinds shown as water points; usd_fields: per-particle primvars
            (``pressure``, ``number_density``).
        usd_color: the water's colour in the stage: ``speed`` (default), ``pressure`` or ``none``;
            usd_color_range: (lo, hi) in the field's unit (None: from the initial water column,
            see :mod:`warpmps.io.usd`).
        frames: also write every particle at every frame to ``NAME.frames.h5``.
        checkpoint_interval: rewrite the run file with a checkpoint every this many simulated
            seconds (None: a tenth of the run).
    """

    def __init__(self, out="out", name=None, usd=True, fps=None, usd_kinds=("fluid",), usd_fields=("pressure",), frames=False,
                 checkpoint_interval=None, usd_color="speed", usd_color_range=None):
        from .io.usd import check_options

        from .config import _is_bool, _is_real

        for key, flag in (("usd", usd), ("frames", frames)):
            if not _is_bool(flag):
                raise ConfigError(f"{key} = {flag!r} must be True or False")
        usd_fields = () if usd_fields is None else usd_fields  # None: no fields
        for key, given, what in (("usd_kinds", usd_kinds, "particle kind names such as 'fluid'"),
                                 ("usd_fields", usd_fields, "field names (pressure, number_density), or () for none")):
            if not isinstance(given, (str, tuple, list)):
                raise ConfigError(f"{key} = {given!r}: give {what}")
        usd_kinds = (usd_kinds,) if isinstance(usd_kinds, str) else tuple(usd_kinds)
        usd_fields = (usd_fields,) if isinstance(usd_fields, str) else tuple(usd_fields)
        check_options(usd_kinds, usd_fields, "usd_kinds", "usd_fields", usd_color, usd_color_range, "usd_color")
        if checkpoint_interval is not None and not (_is_real(checkpoint_interval) and math.isfinite(checkpoint_interval)
                                                    and checkpoint_interval > 0):
            raise ConfigError(f"checkpoint_interval = {checkpoint_interval!r} must be > 0 (s)")
        if fps is not None and not (_is_real(fps) and math.isfinite(fps) and fps > 0):
            raise ConfigError(f"fps = {fps!r} must be a number > 0")
        fps = None if fps is None else float(fps)
        checkpoint_interval = None if checkpoint_interval is None else float(checkpoint_interval)
        if name is not None and (not isinstance(name, str) or _not_a_stem(name)):
            raise ConfigError(f"name = {name!r}: a file stem without a folder (not starting with .)")
        if not isinstance(out, (str, os.PathLike)) or not os.fspath(out):
            raise ConfigError(f"out = {out!r}: give the output folder (a path)")
        self.out = os.fspath(out)
        self.name = name
        self.usd = bool(usd)
        self.fps = fps
        self.usd_kinds = usd_kinds
        self.usd_fields = usd_fields
        self.usd_color = usd_color
        self.usd_color_range = None if usd_color_range is None else tuple(float(v) for v in usd_color_range)
        self.frames = bool(frames)
        self.checkpoint_interval = checkpoint_interval
        self.paths = []
        self.replaced = []  # files of an earlier run with this name, removed when this run started
        self.lock = None
        self._open = False

    def acquire(self, sim_or_case_name):
        """Take the output folder's lock now (``open`` takes it if not yet held): a CLI run
        refuses a busy folder before it builds anything. Raises FolderBusy."""
        check_out_dir(self.out, "out")
        name = getattr(getattr(sim_or_case_name, "case", None), "name", sim_or_case_name)
        if self.lock is None:
            self.lock = OutputLock(self.out, str(name))
        return self.lock.acquire()

    def release(self):
        if self.lock is not None:
            self.lock.release()

    def stem(self, sim):
        return os.path.join(self.out, self.name or sim.case.name)

    @property
    def run_file(self):
        return self._path

    def open(self, sim, t_end):
        """Prepare the files for a run of sim to t_end (s): take the folder's lock, replace the
        files of an earlier run of the same name (a fresh run) or resume them (a restarted one),
        and write the first frame."""
        self.acquire(sim)
        try:
            self._open_files(sim, t_end)
        except BaseException:
            self.release()
            raise

    def _open_files(self, sim, t_end):
        stem = self.stem(sim)
        self._path = stem + ".h5"
        interval = sim.case.run.output_interval
        self._interval = interval
        self._fps, self._per_frame = frame_step(interval, self.fps)
        origin = getattr(sim, "restarted_from", None)
        resume = origin is not None and os.path.exists(stem + ".h5") and os.path.samefile(stem + ".h5", origin)
        # (a restart into another folder starts its files there afresh, even over a run of the same name)
        if resume:
            run_id = _stored_run_id(stem + ".h5") or uuid.uuid4().hex
            if not self.frames and os.path.exists(stem + ".frames.h5"):
                self.frames = True  # the run wrote frames: keep writing them, not a file cut at the interrupt
        else:
            run_id = (_stored_run_id(origin) if origin is not None else None) or uuid.uuid4().hex  # a restart keeps its run's id
            self.replaced = [p for p in run_files(stem) if os.path.lexists(p)]
            for p in self.replaced:  # an earlier run's files are replaced as a whole, never mixed with this run's
                if os.path.isdir(p) and not os.path.islink(p):
                    shutil.rmtree(p)
                else:
                    os.remove(p)
        sim.attrs.update({"usd_fps": self._fps, "usd_frame_every": self._per_frame, "usd_kinds": ",".join(self.usd_kinds),
                          "usd_fields": ",".join(self.usd_fields), "usd_color": self.usd_color, "run_id": run_id, "outputs_usd": int(self.usd),
                          "outputs_frames": int(self.frames)})
        self.run_id = run_id
        self._usd = self._frames = None
        self.paths = [self._path]
        if self.usd:
            from .io.usd import UsdWriter

            self._usd = UsdWriter(stem + ".usdc", self._fps, kinds=self.usd_kinds, fields=self.usd_fields, run_id=run_id,
                                  color=self.usd_color, color_range=self.usd_color_range)
            if resume:
                self._usd.resume(sim)
            else:
                self._usd.begin(sim)
                self._usd.write(sim)
            self.paths += [stem + ".usdc", self._usd.dir]
        if self.frames:
            from .io.frames import FrameWriter

            self._frames = FrameWriter(stem + ".frames.h5", run_id=run_id)
            if resume:
                self._frames.resume(sim.time)
            else:
                self._frames.write(sim)
            self.paths.append(stem + ".frames.h5")
        if not resume:
            # the run file from the start: a run killed before its first checkpoint (SIGKILL, out of
            # memory, power) leaves a file to restart from, not only the frames of its first seconds
            sim.write(self._path, status="running")
        self._every = self.checkpoint_interval or max(t_end - sim.time, 1e-12) / 10.0
        self._last_checkpoint = sim.time
        self._last_frame = sim.output_index
        self._writer = ThreadPoolExecutor(max_workers=1)
        self._pending = []
        self._open = True

    def _settle(self, block=False):
        while self._pending and (block or self._pending[0].done()):
            self._pending.pop(0).result()  # re-raises a failed write

    def on_output(self, sim):
        """After each sample: queue the frame (at frame times) and write a checkpoint when due."""
        self._settle()
        at_output_time = abs(sim.time - sim.output_index * self._interval) <= 1e-9 * max(1.0, sim.time)
        if at_output_time and sim.output_index % self._per_frame == 0 and sim.output_index != self._last_frame:
            self._last_frame = sim.output_index
            if self._usd is not None:
                self._pending.append(self._writer.submit(self._usd.write_arrays, *self._usd.snapshot(sim)))
            if self._frames is not None:
                self._pending.append(self._writer.submit(self._frames.write_snapshot, self._frames.snapshot(sim)))
        if sim.time >= self._last_checkpoint + self._every - 1e-12:
            self._settle(block=True)  # the run file never points past frames that are not on disk
            sim.write(self._path, status="running")
            self._last_checkpoint = sim.time

    def close(self, sim, write=True, status=None):
        """Finish the frames and write the final run file (``write=False``: only finish; the
        last checkpoint stands), then release the folder. ``status``: the run file's status
        attribute (None: complete)."""
        if not self._open:
            return
        self._open = False
        try:
            try:
                self._settle(block=True)
            finally:
                self._writer.shutdown(wait=True)
                if self._frames is not None:
                    self._frames.close()
            if write:
                sim.write(self._path, status=status)
        finally:
            self.release()

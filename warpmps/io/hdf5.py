"""HDF5 run file: root attributes (config JSON, versions, device, counts, wall time) and /series/.

Written atomically: the file is built in memory (HDF5's core driver, no backing store), its image
is written with plain I/O into ``PATH.tmp-<pid>`` beside the target, fsynced, then renamed, so a
crash or a full disk never leaves a half-written file under the target name and never corrupts an
existing one; a failed write removes the tmp file and raises an :class:`OutputWriteError` (an
``OSError`` with the errno, e.g. ENOSPC) naming the file. No HDF5 object is ever left open on a
failing file. Series hold only committed samples (a guard trip stops before any non-finite value is
sampled).

``/parts`` (scenes whose builder named boundary parts): attribute ``names`` (JSON list) and
``part_of_id`` [initial particles] (int16): the part of each particle built with the scene, by id,
as an index into ``names`` (-1: none). The USD export splits the walls by it.
"""

from __future__ import annotations

import errno as _errno
import itertools
import json
import os
import re
import warnings

import h5py
import numpy as np
import warp as wp

from . import ensure_parent


class OutputWriteError(OSError):
    """A failed write of an output file: ``errno`` (e.g. ``errno.ENOSPC``, or None when the library
    that failed names none), ``filename`` (the file being written) and a plain message (``str()``,
    also ``strerror``)."""

    def __str__(self):
        return self.strerror if self.strerror else super().__str__()


_KNOWN_ERRNOS = tuple(getattr(_errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EROFS", "EACCES", "EPERM", "EIO", "ENOENT", "ENOTDIR",
                                                   "EISDIR", "EMFILE", "ENAMETOOLONG") if hasattr(_errno, n))


def errno_of(exc):
    """The errno of a failed write: an OSError's own, else the one HDF5 (``errno = 28``) or USD (the
    system's message, "No space left on device") puts in its message, else that of its cause; or None."""
    seen = 0
    while exc is not None and seen < 8:
        n = getattr(exc, "errno", None)
        if isinstance(n, int) and n > 0:
            return n
        text = str(exc)
        m = re.search(r"errno = (\d+)", text)
        if m and int(m.group(1)) > 0:
            return int(m.group(1))
        for n in _KNOWN_ERRNOS:
            if os.strerror(n) in text:
                return n
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return None


def write_error(exc, path, note=None):
    """An :class:`OutputWriteError` for exc, a failed write of ``path``: "no space left on device while
    writing PATH (NOTE)". Raise it ``from exc``."""
    path = os.fspath(path)
    n = errno_of(exc)
    if n:
        what = os.strerror(n)
        msg = f"{what[:1].lower()}{what[1:]} while writing {path}"
    else:
        reason = " ".join(str(exc).split())[:200] or type(exc).__name__
        msg = f"writing {path} failed ({reason})"
    if note:
        msg += f" ({note})"
    return OutputWriteError(n, msg, path)


def remove_quietly(path):
    """Remove a half-written file if it is there (no error if it cannot be)."""
    try:
        os.remove(path)
    except OSError:
        pass


def write_file_atomic(path, data, note=None):
    """Write the bytes ``data`` to ``path`` atomically: into ``PATH.tmp-<pid>`` (plain ``os.write``,
    then fsync), renamed over ``path``. On failure the tmp file is removed, ``path`` is left as it
    was, and an :class:`OutputWriteError` naming ``path`` is raised (note: called with whether
    ``path`` exists, gives the words in parentheses)."""
    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        try:
            ensure_parent(path)
            flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0)
            fd = os.open(tmp, flags, 0o666)
            try:
                view = memoryview(data).cast("B")
                while len(view):
                    view = view[os.write(fd, view):]
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, path)
        except BaseException:
            remove_quietly(tmp)
            raise
    except OSError as e:
        raise write_error(e, path, note(os.path.exists(path)) if callable(note) else note) from e
    try:  # the rename itself reaches the disk (best effort: not every system can fsync a folder)
        dfd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def _run_file_note(exists):
    return "the previous run file is intact" if exists else "no run file was written"


_images = itertools.count()


def check_attrs(attrs, where):
    """Refuse (ConfigError naming the key) a scene attribute that the run file could not store as
    an HDF5 attribute (a dict, None, a list of mixed types, ...): checked when the Simulation is
    built, before any work, rather than at the first checkpoint."""
    import io

    from ..config import ConfigError

    with h5py.File(io.BytesIO(), "w") as f:
        for key, val in attrs.items():
            if not isinstance(key, str):
                raise ConfigError(f"{where}: attrs key {key!r} must be a string")
            try:
                f.attrs[key] = val
            except (TypeError, ValueError) as e:
                raise ConfigError(f"{where}: attrs[{key!r}] = {repr(val)[:80]} cannot be stored in the run file ({e}); allowed: a number, "
                                  "a string, a flag or an array of numbers (a dict as a JSON string)") from None


def write_run(sim, path, checkpoint=True, status=None):
    """Write the run file ``path`` (see the module's documentation): built in memory, then written
    atomically; a failed write raises an :class:`OutputWriteError` and leaves a previous ``path``
    intact."""
    path = os.fspath(path)
    image = run_file_image(sim, checkpoint=checkpoint, status=status)
    write_file_atomic(path, image, note=_run_file_note)


def run_file_image(sim, checkpoint=True, status=None) -> bytes:
    """The bytes of the run file, built in memory (no file is touched)."""
    from .. import __version__

    name = f"warpmps-run-{os.getpid()}-{next(_images)}.h5"  # only a name: nothing is written under it
    with h5py.File(name, "w", driver="core", backing_store=False, block_size=1 << 20) as f:
        f.attrs["config"] = sim.case.to_json()
        f.attrs["case"] = sim.case.name
        if sim.case.definition is not None:
            from ..scene import scene_source_of

            src = scene_source_of(sim.case.definition)
            if src is not None:  # a scene of the user's: its source, so that restarts need no file
                f.attrs["scene_source"], f.attrs["scene_sha256"], f.attrs["scene_path"] = src
        f.attrs["warpmps_version"] = __version__
        f.attrs["warp_version"] = wp.config.version
        f.attrs["device"] = str(sim.device) + (f" ({sim.device.name})" if sim.device.is_cuda else "")
        f.attrs["d0"] = sim.model.d0
        f.attrs["particles"] = sim.particle_count
        from ..model import KIND_NAMES

        kinds_now = sim.model.particle_kind.numpy()[: sim.particle_count]
        for kind in sorted(sim.model.kinds_present):
            f.attrs[f"particles_{kind}"] = int(np.count_nonzero(kinds_now == KIND_NAMES[kind]))
        f.attrs["steps"] = sim.steps
        f.attrs["time"] = sim.time
        f.attrs["wall_time_s"] = sim.wall_time
        f.attrs["sound_speed"] = sim.model.sound_speed
        f.attrs["n0"] = sim.model.n0
        f.attrs["stages"] = json.dumps(sim.stages)
        f.attrs["status"] = "stopped" if sim.stopped is not None else (status or "completed")
        if sim.stopped is not None:
            f.attrs["stop_reason"] = str(sim.stopped)
        for key, val in sim.attrs.items():
            f.attrs[key] = val
        g = f.create_group("series")
        for name, values in sim.series.items():
            data = np.asarray(values, dtype=np.float64)
            if not np.all(np.isfinite(data)):
                raise ValueError(f"series {name!r} holds a non-finite value; refusing to write it")
            ds = g.create_dataset(name, data=data)
            meta = sim.series_meta[name]
            ds.attrs["units"] = meta["units"]
            for k, v in meta["attrs"].items():
                ds.attrs[k] = v
        if sim.model.body_count:
            bg = f.create_group("bodies")
            bg.attrs["names"] = json.dumps(sim.body_names)
            bg.attrs["mass_kg"] = sim.model.body_mass
            units = {"position": "m", "orientation": "1 (unit quaternion x, y, z, w)", "velocity": "m/s", "angular_velocity": "rad/s"}
            for name, values in sim.bodies.items():
                data = np.asarray(values, dtype=np.float64)
                if not np.all(np.isfinite(data)):
                    raise ValueError(f"bodies/{name} holds a non-finite value; refusing to write it")
                ds = bg.create_dataset(name, data=data)
                ds.attrs["units"] = units[name]
                ds.attrs["shape"] = "[T, K, 4]" if name == "orientation" else "[T, K, 3]"
            with warnings.catch_warnings():  # "no log released yet" is for a user asking, not for every checkpoint
                warnings.simplefilter("ignore")
                fates = sim.fates()
            if fates is not None:
                ds = bg.create_dataset("fate", data=np.array(fates, dtype=h5py.string_dtype()))
                ds.attrs["when"] = sim.time
                ds.attrs["meaning"] = "each body's fate at the end of the run (see the case's documentation)"
        if getattr(sim, "part_names", None):
            pg = f.create_group("parts")
            pg.attrs["names"] = json.dumps(sim.part_names)
            pg.attrs["meaning"] = "the boundary's named parts: part_of_id[id] indexes names (-1: none), for the particles built with the scene"
            pg.create_dataset("part_of_id", data=np.asarray(sim.particle_part, np.int16), compression="gzip", shuffle=True)
        if checkpoint:
            from .checkpoint import write_checkpoint

            write_checkpoint(sim, f.create_group("checkpoint"))
        f.flush()
        return f.id.get_file_image()

"""HDF5 run file: root attributes (config JSON, versions, device, counts, wall time) and /series/.

Written atomically: into ``PATH.tmp-<pid>`` beside the target, then renamed, so a crash never
leaves a half-written file under the target name and never corrupts an existing one. Series hold
only committed samples (a guard trip stops before any non-finite value is sampled).
"""

from __future__ import annotations

import json
import os
import warnings

import h5py
import numpy as np
import warp as wp

from . import ensure_parent


def write_run(sim, path, checkpoint=True, status=None):
    from .. import __version__

    path = ensure_parent(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        with h5py.File(tmp, "w") as f:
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
            if checkpoint:
                from .checkpoint import write_checkpoint

                write_checkpoint(sim, f.create_group("checkpoint"))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)

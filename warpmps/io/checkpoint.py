"""Checkpoints: the full state of a run in an HDF5 group, and restart from it.

A checkpoint holds every per-particle array of the model and the state (in their current,
possibly reordered order), the active count, the clock (time, step, dt), the bodies' poses,
velocities and angular momenta, the solver's speed maximum (it sets the next dt) and reordering
counter, each diagnostic's accumulators, and the series sampled so far; the run file's root
attribute ``config`` holds the case. Restoring all of it into a Simulation built from the same
case makes the continued run follow the uninterrupted one exactly (bit for bit on the CPU).
"""

from __future__ import annotations

import json

import numpy as np
import warp as wp

from ..config import Case
from ..kernels.particles import ParticleState, Particles
from ..model import record_fields

PARTICLE_MODEL = tuple("particle_" + name for name, _ in record_fields(Particles))
"""Datasets of the particle record (model.particle_kind, ...), one per field."""
PARTICLE_STATE = tuple("particle_" + name for name, _ in record_fields(ParticleState))
CLOCK = ("particle_count", "time", "step", "dt", "counters", "escaped_mass")
BODY_STATE = ("body_q", "body_v", "body_w", "body_L")


def _set(arr: wp.array, values):
    arr.assign(wp.array(np.asarray(values), dtype=arr.dtype, device=arr.device))


def write_checkpoint(sim, group):
    """Write sim's full state into the h5py group."""
    m, s, solver = sim.model, sim.state, sim.solver
    for name in PARTICLE_MODEL:
        group.create_dataset(name, data=getattr(m, name).numpy(), compression="gzip", compression_opts=1)
    for name in PARTICLE_STATE:
        group.create_dataset(name, data=getattr(s, name).numpy(), compression="gzip", compression_opts=1)
    for name in CLOCK + BODY_STATE:
        group.create_dataset(name, data=getattr(s, name).numpy())
    carried = solver.carried_state()
    group.create_dataset("speed_max", data=carried["speed_max"])
    if "neighbor_list" in carried:
        ng = group.create_group("neighbor_list")
        for name, values in carried["neighbor_list"].items():
            ng.create_dataset(name, data=values, **({"compression": "gzip", "compression_opts": 1} if name == "x_ref" else {}))
    group.attrs["steps_since_reorder"] = carried["steps_since_reorder"]
    group.attrs["reorders"] = carried["reorders"]
    group.attrs["wall_time_s"] = sim.wall_time
    group.attrs["output_index"] = sim.output_index
    diag = group.create_group("diagnostics")
    for d in sim.diagnostics:
        st = d.state() if hasattr(d, "state") else {}
        for key, val in st.items():
            diag.create_dataset(f"{d.name}.{key}", data=val)
    group.attrs["time"] = float(s.time.numpy()[0])
    group.attrs["step"] = int(s.step.numpy()[0])


def case_from_file(f, changed_scene=None) -> Case:
    """The Case of an open run file: a registered case by name, or the scene whose source the
    file stores (a scene file; see :func:`warpmps.scene.scene_from_run_file`)."""
    from .. import scenes
    from ..scene import scene_from_run_file

    cfg = json.loads(f.attrs["config"])
    stored = scene_from_run_file(f.attrs, cfg["case"], changed_scene)
    values = {}
    values.update(cfg["scene"])
    values.update(cfg["solver"])
    values.update(cfg["run"])
    for k, v in list(values.items()):
        if isinstance(v, list):
            values[k] = tuple(v)
    if values.get("dt") is not None and values.get("dt_mode", "adaptive") != "fixed":
        import warnings

        # written before dt without dt_mode = 'fixed' was refused: that dt was never used (the step was adaptive)
        warnings.warn(f"the run file stores dt = {values['dt']!r} s with dt_mode = {values.get('dt_mode', 'adaptive')!r}: that dt "
                      "was never used (the step is adaptive) and is left out of the restart", UserWarning, stacklevel=2)
        values["dt"] = None
    if stored is None and cfg["case"] not in scenes.CASES:
        from ..config import ConfigError

        raise ConfigError(f"the run file's case {cfg['case']!r} is not registered here and the file stores no scene source: "
                          "register the scene (warpmps.register_case) before restarting")
    return scenes.make_case(stored if stored is not None else cfg["case"], values)


OPTIONAL = ("particle_member", "escaped_mass")
"""Datasets a checkpoint written by an earlier version may lack (read_checkpoint fills them in)."""
ATTRS = ("steps_since_reorder", "reorders", "wall_time_s", "output_index")


def _shape_of(arr: wp.array) -> tuple:
    """The shape of ``arr.numpy()`` without copying it: vec3 and quaternion elements add an axis."""
    return tuple(arr.shape) + tuple(getattr(arr.dtype, "_shape_", ()))


def check_checkpoint(sim, f):
    """Raise ValueError naming the run file and what is wrong unless the checkpoint of the open
    run file ``f`` holds every dataset and attribute :func:`read_checkpoint` restores, each of the
    shape that ``sim`` (built from the file's case) gives it, and a finite clock: a damaged or
    hand-edited file is refused before any of it is restored, not restored in part."""
    g = f["checkpoint"]
    m, s = sim.model, sim.state

    def damaged(what):
        return ValueError(f"{f.filename}: {what}: the run file is damaged (restart from an intact copy, or run the case again)")

    if "particle_kind" in g and g["particle_kind"].shape[0] != m.capacity:
        raise ValueError(f"the checkpoint holds {g['particle_kind'].shape[0]} particle slots, the case builds {m.capacity}: "
                         "restart with the configuration stored in the file")
    arrays = [(name, getattr(m, name)) for name in PARTICLE_MODEL] + [(name, getattr(s, name)) for name in PARTICLE_STATE + CLOCK + BODY_STATE]
    missing = [name for name, _ in arrays if name not in g and name not in OPTIONAL]
    missing += [name for name in ("speed_max", "diagnostics") if name not in g]
    missing += [f"attribute {name}" for name in ATTRS if name not in g.attrs]
    missing += [] if "series/time" in f else ["/series/time"]
    if missing:
        raise damaged(f"the checkpoint lacks {', '.join(missing)}")
    # what the scene samples as it is built now: a scene file edited since the run (changed_scene
    # "file") may sample a series, or have a body, that the run never had
    unsampled = [f"/series/{name}" for name in sim.series_meta if name != "time" and f"series/{name}" not in f]
    if m.body_count:
        unsampled += [f"/bodies/{key}" for key in sim.bodies if f"bodies/{key}" not in f]
    if unsampled:
        raise ValueError(f"{f.filename}: the scene samples {', '.join(unsampled)}, which the run file does not hold: the scene is not "
                         "the one the run was made with (a scene file edited since? restart with changed_scene 'stored'), or the file "
                         "is damaged")
    for name, arr in arrays:
        if name not in g:
            continue
        have, want = tuple(g[name].shape), _shape_of(arr)
        if name == "counters":  # written when there were fewer counters: the others start at 0
            ok = len(have) == 1 and have[0] <= want[0]
        else:
            ok = have == want
        if not ok:
            raise damaged(f"checkpoint/{name} has the shape {have}, the case's {name} {want} (or the scene is not the one the run "
                          "was made with)")
    clock = {name: g[name][...] for name in ("time", "step", "dt", "particle_count")}
    if not (np.all(np.isfinite(clock["time"])) and np.all(np.isfinite(clock["dt"]))):
        raise damaged(f"its clock is not finite (time = {clock['time'].tolist()} s, dt = {clock['dt'].tolist()} s)")
    if not (0 <= int(clock["particle_count"][0]) <= m.capacity and int(clock["step"][0]) >= 0):
        raise damaged(f"particle_count = {int(clock['particle_count'][0])} (allowed 0..{m.capacity}) or step = "
                      f"{int(clock['step'][0])} (allowed >= 0) is out of range")


def read_checkpoint(sim, f):
    """Restore the checkpoint of the open run file f into sim (built from the same case), after
    :func:`check_checkpoint`."""
    check_checkpoint(sim, f)
    g = f["checkpoint"]
    m, s, solver = sim.model, sim.state, sim.solver
    for name in PARTICLE_MODEL:
        if name == "particle_member" and name not in g:  # written before batches: one simulation, member 0
            getattr(m, name).zero_()
            continue
        _set(getattr(m, name), g[name][...])
    for name in PARTICLE_STATE + CLOCK + BODY_STATE:
        if name == "escaped_mass" and name not in g:  # a checkpoint written before escapes were counted
            s.escaped_mass.zero_()
            continue
        values = g[name][...]
        if name == "counters" and len(values) < s.counters.shape[0]:  # written when there were fewer counters
            values = np.concatenate([values, np.zeros(s.counters.shape[0] - len(values), values.dtype)])
        _set(getattr(s, name), values)
    carried = {"speed_max": g["speed_max"][...], "steps_since_reorder": int(g.attrs["steps_since_reorder"]), "reorders": int(g.attrs["reorders"])}
    if "neighbor_list" in g:
        carried["neighbor_list"] = {name: g["neighbor_list"][name][...] for name in g["neighbor_list"]}
    solver.restore_carried_state(carried)
    sim.wall_time = float(g.attrs["wall_time_s"])
    sim.output_index = int(g.attrs["output_index"])
    for d in sim.diagnostics:
        if hasattr(d, "load_state"):
            d.load_state({k.split(".", 1)[1]: g["diagnostics"][k][...] for k in g["diagnostics"] if k.startswith(d.name + ".")})
    # the series sampled before the checkpoint
    sim.series = {"time": list(f["series/time"][...])}
    for name in list(sim.series_meta):
        if name != "time":
            sim.series[name] = [np.asarray(v) for v in f[f"series/{name}"][...]]
    if "bodies" in f:
        for key in sim.bodies:
            sim.bodies[key] = [np.asarray(v) for v in f[f"bodies/{key}"][...]]

"""Where the explicit pressure actually goes unstable, and what a larger step costs in accuracy.

The solver refuses courant_sound above SOUND_COURANT_BOUND (dt <= C d0 / c; the brief gives
0.1-0.25, and the bound was 0.25 until this study set it to 0.5). This study lifts that bound for itself only (``--bound``) and runs the validation
cases at several C, so that a larger step can be argued from measurements (issue 22, "time to
solution"):

- ``dam_break``: the quasi-2D dam break at the CI resolution (a/d0 = 20, 0.24 s): the front
  against Martin & Moyce (RMS relative error over 0.8 <= T <= 3.3), energy and speed;
- ``hydrostatic``: still water, 2 s: the probe means over 1.0-1.5 s and 1.5-2.0 s against
  rho g h, the largest water speed after settling, the free surface;
- ``bridge_small``: the small bridge scene (inflow, outflow, feeder, logs) for ``--bridge-duration``
  seconds: discharge, mass balance, log fates.

    python benchmarks/sound_courant.py --device cpu --courant 0.2 0.3 0.4 0.5 --json out/sound_courant.json

One JSON line per run (case, C, steps, wall seconds, whether the guard tripped, the case's errors).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import warp as wp

import warpmps
import warpmps.config
from warpmps.validation import dam_break_front_error, hydrostatic_error


def _run(case, device, C, dt_max=None, **kw):
    if dt_max is not None:
        kw["dt_max"] = dt_max
    sim = warpmps.Simulation(case, device=device, courant_sound=C, **kw)
    t0 = time.perf_counter()
    trip = sim.run(raise_on_trip=False)
    wall = time.perf_counter() - t0
    t = sim.series_array("time")
    out = {"case": case, "courant_sound": C, "particles": sim.particle_count, "steps": sim.steps, "t_end": float(t[-1]) if len(t) else 0.0,
           "dt_mean": float(t[-1]) / max(sim.steps, 1) if len(t) else 0.0, "wall_s": wall, "ms_per_step": 1e3 * wall / max(sim.steps, 1), "trip": str(trip) if trip else None, **kw}
    return sim, out


def dam_break(device, C):
    sim, out = _run("dam_break", device, C)
    if not out["trip"]:
        T, zs, ze, rel, rms = dam_break_front_error(sim.series_array("time"), sim.series_array("front_position"), sim.attrs["column_width"])
        out.update({"T": T.tolist(), "rel": rel.tolist(), "rms": float(rms)})
        out["max_speed"] = float(np.max(sim.series_array("max_speed")))
    return out


def hydrostatic(device, C, dt_max=None):
    sim, out = _run("hydrostatic", device, C, dt_max)
    if not out["trip"]:
        _, early, exact, rel_early = hydrostatic_error(sim, (1.0, 1.5))
        _, late, _, rel_late = hydrostatic_error(sim, (1.5, 2.0))
        t = sim.series_array("time")
        u = sim.series_array("max_speed")
        out.update({"rel_1.0_1.5": rel_early.tolist(), "rel_1.5_2.0": rel_late.tolist(),
                    "drift": (np.abs(late - early) / exact).tolist(),
                    "max_speed_after_settle": float(u[t > sim.case.scene.settle_time].max()),
                    "speed_bound": 0.05 * math.sqrt(9.81 * sim.attrs["still_water_depth"]),
                    "surface_error_d0": float((sim.series_array("free_surface_height")[-1] - sim.attrs["still_water_depth"]) / sim.model.d0)})
    return out


def bridge_small(device, C, duration, dt_max=None):
    sim, out = _run("bridge_small", device, C, dt_max, duration=duration)
    for name in ("mass_balance", "discharge", "froude", "level_upstream", "level_downstream", "particles_escaped", "deck_force"):
        if name in sim.series:
            a = np.asarray(sim.series[name], np.float64)
            if a.ndim == 1 and a.size:
                out[f"{name}_last"] = float(a[-1])
                out[f"{name}_absmax"] = float(np.abs(a).max())
    fates = list(sim.fates())  # before the first release: all "not released" (with a warning)
    out["fates"] = {f: fates.count(f) for f in set(fates)}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--courant", type=float, nargs="+", default=[0.2, 0.25, 0.3, 0.4, 0.5])
    ap.add_argument("--cases", nargs="+", default=["dam_break", "hydrostatic", "bridge_small"])
    ap.add_argument("--bridge-duration", type=float, default=1.0)
    ap.add_argument("--dt-max", type=float, default=None, help="dt_max (s) of bridge_small and hydrostatic (their default 1 ms caps dt above C = 0.28 and 0.99)")
    ap.add_argument("--bound", type=float, default=1.0, help="the bound on courant_sound for this study (the solver's: SOUND_COURANT_BOUND)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    warpmps.config.SOUND_COURANT_BOUND = a.bound  # this process only: the study looks past the solver's bound
    for C in a.courant:
        for case in a.cases:
            if case == "dam_break":
                row = dam_break(a.device, C)
            elif case == "hydrostatic":
                row = hydrostatic(a.device, C, a.dt_max)
            else:
                row = bridge_small(a.device, C, a.bridge_duration, a.dt_max)
            row.update({"device": a.device, "warp": wp.config.version,
                        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())})
            line = json.dumps(row)
            print(line, flush=True)
            if a.json:
                with open(a.json, "a") as f:
                    f.write(line + "\n")


if __name__ == "__main__":
    main()

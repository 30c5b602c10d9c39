"""The ``bridge`` case (the paper's scene, ~250k particles) for a simulated duration: wall time and
steps, with compilation excluded (every kernel module is loaded before the clock starts).

    python benchmarks/bridge_run.py --device cuda --duration 10 --out out/bridge
    python benchmarks/bridge_run.py --device cpu --case bridge_small --duration 0.5 --out out/bridge_small

Writes OUT/CASE.h5 (series, bodies and fates; no checkpoint, to keep it small), OUT/CASE.json
(wall time, steps, particles, card, Warp version, date) and prints a line per output interval.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import time

import numpy as np
import warp as wp

import warpmps
from warpmps.cli import parse_sets
from warpmps.kernels import channel_gauges, deck_force, reorder


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="bridge")
    ap.add_argument("--device", default=None)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--out", default="out/bridge")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--print-every", type=int, default=10, help="print every k-th output")
    ap.add_argument("--max-wall", type=float, default=None, help="stop (and write what was run) after this many wall seconds")
    args = ap.parse_args()
    overrides = parse_sets(args.set)
    case = warpmps.make_case(args.case, overrides, strings=True)
    os.makedirs(args.out, exist_ok=True)
    t_build = time.perf_counter()
    sim = warpmps.Simulation(case, device=args.device)
    t_build = time.perf_counter() - t_build
    dev = sim.device
    t0 = time.perf_counter()
    sim.solver.load_modules()
    for mod in (channel_gauges, deck_force, reorder):
        wp.load_module(mod, device=dev)
    t_compile = time.perf_counter() - t0
    duration = args.duration if args.duration is not None else case.run.duration
    start = time.perf_counter()
    count = [0]

    class OutOfTime(Exception):
        pass

    def on_output(s):
        if args.max_wall is not None and time.perf_counter() - start > args.max_wall:
            raise OutOfTime()
        count[0] += 1
        if count[0] % args.print_every == 0:
            i = len(s.series["time"]) - 1
            print(f"t={s.time:.2f} s wall={time.perf_counter() - start:.1f} s steps={s.steps} n={s.particle_count} "
                  f"up={s.series['level_upstream'][i]:.3f} down={s.series['level_downstream'][i]:.3f} Q={s.series['discharge'][i]:.2f} "
                  f"ratio={s.series['projected_area_ratio'][i]:.3f} logs={int(s.series['logs_in_range'][i])}", flush=True)

    try:
        trip = sim.run(duration, raise_on_trip=False, on_output=on_output)
    except OutOfTime:
        trip = None
        print(f"stopped at t = {sim.time:.3f} s: --max-wall {args.max_wall} s reached", flush=True)
    wp.synchronize_device(dev)
    wall = time.perf_counter() - start
    sim.write(os.path.join(args.out, f"{args.case}.h5"), checkpoint=False)
    row = {"case": args.case, "device": str(dev), "card": dev.name if dev.is_cuda else "cpu", "warp": wp.config.version,
           "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), "duration_s": sim.time,
           "wall_s": wall, "sim_wall_time_s": sim.wall_time, "build_s": t_build, "compile_s": t_compile, "steps": sim.steps,
           "particles_initial": sim.model.initial_count, "particles_final": sim.particle_count, "capacity": sim.model.capacity,
           "stopped": str(trip) if trip is not None else None, "fates": sim.fates(),
           "neighbor_fallback_steps": getattr(sim.solver, "neighbor_fallbacks", None)}
    if dev.is_cuda and wp.is_mempool_enabled(dev):
        row["gpu_mem_used_bytes"] = int(wp.get_mempool_used_mem_current(dev))
    with open(os.path.join(args.out, f"{args.case}.json"), "w") as f:
        json.dump(row, f, indent=1)
    print(json.dumps({k: v for k, v in row.items() if k != "fates"}))
    print("fates:", {f: int(np.sum(np.array(row["fates"]) == f)) for f in set(row["fates"] or [])})


if __name__ == "__main__":
    main()

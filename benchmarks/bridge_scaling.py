"""How the cost of the seed scene grows with resolution (issue 22): the ``bridge`` case at
d0 = 0.1, 0.07 and 0.05 m (about 0.25M, 0.7M and 2M particles) for 10 s of simulated time.

    python benchmarks/bridge_scaling.py --device cuda --json bridge_scaling.json
    python benchmarks/bridge_scaling.py --device cpu --case bridge_small --d0 0.1 --duration 0.2   # a smoke run

Each resolution runs in its own Python process (its memory is its own), from the scene's start
through ``Simulation.run`` as ``warpmps run`` does (samples at the case's output interval, no
files written). A row gives: particles at the start and the end, steps, wall time of the run
(the kernels were compiled or loaded before it, and that time is given apart), particle-steps/s
(the mean particle count times steps over the wall time), simulated seconds per wall second,
neighbour-list builds and steps with grid fallbacks, the device memory the run's arrays use
(CUDA: Warp's memory pool, current and high-water mark; CPU: the process's peak RSS) and what
the logs did (held, passed, on the roads).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CHILD = r"""
import json, resource, time
import numpy as np
import warp as wp
import warpmps
sim = warpmps.Simulation(CASE, device=DEVICE, d0=D0)
dev = sim.device
n0 = sim.particle_count
counts = []
sim.on_batch = lambda s, t_end: counts.append(s.particle_count)
t0 = time.perf_counter()
sim.run(DURATION, progress=False)
wp.synchronize_device(dev)
wall = time.perf_counter() - t0
n_mean = float(np.mean(counts)) if counts else float(n0)
row = {"case": CASE, "d0": D0, "device": str(dev), "card": dev.name if dev.is_cuda else "cpu", "warp": wp.config.version,
       "duration_s": DURATION, "simulated_s": sim.time, "particles_start": n0, "particles_end": sim.particle_count,
       "particles_mean": n_mean, "steps": sim.steps, "wall_s": wall, "compile_s": sim.compile_seconds,
       "particle_steps_per_s": n_mean * sim.steps / wall, "sim_s_per_wall_s": sim.time / wall,
       "ms_per_step": 1e3 * wall / max(sim.steps, 1), "neighbor_builds": sim.solver.neighbor_builds,
       "neighbor_fallback_steps": sim.solver.neighbor_fallbacks, "capacity": sim.model.capacity,
       "memory_estimate_bytes": sim.memory_estimate}
if dev.is_cuda and wp.is_mempool_enabled(dev):
    row["gpu_mem_current_bytes"] = wp.get_mempool_used_mem_current(dev)
    row["gpu_mem_high_bytes"] = wp.get_mempool_used_mem_high(dev)
else:
    row["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
fates = sim.fates()
if fates is not None:
    from collections import Counter
    row["fates"] = dict(Counter(fates))
print("RESULT " + json.dumps(row))
"""


def run_one(case, device, d0, duration):
    code = CHILD.replace("CASE", repr(case)).replace("DEVICE", repr(device)).replace("D0", repr(d0)).replace("DURATION", repr(duration))
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ))
    if out.returncode != 0:
        return {"case": case, "d0": d0, "device": device, "error": (out.stderr or out.stdout)[-2000:], "process_wall_s": time.perf_counter() - t0}
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("RESULT "))
    row = json.loads(line[len("RESULT "):])
    row["process_wall_s"] = time.perf_counter() - t0
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--case", default="bridge")
    ap.add_argument("--d0", type=float, nargs="+", default=[0.1, 0.07, 0.05])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    for d0 in args.d0:
        row = run_one(args.case, args.device, d0, args.duration)
        row["date"] = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.json:  # written after every row: a run cut short keeps what it measured
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()

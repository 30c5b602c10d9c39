"""Cold start: what a first run pays before its first step, with an empty Warp kernel cache and
then with the cache it left (issue 22).

    python benchmarks/cold_start.py --device cuda --case bridge --json cold_start.json
    python benchmarks/cold_start.py --device cpu --case bridge_small

Each phase runs in a fresh Python process (so nothing is loaded yet), with ``WARP_CACHE_PATH``
pointing at a new, empty directory for the cold phase and at the same directory again for the
warm one. Each process times: importing warpmps and initialising Warp, building the scene
(``Simulation(...)``, which compiles or loads the step's kernel modules: its own line says how
long), the first step (on CUDA: capturing the step's graphs, for a batch of 64 + 8 + 1 steps),
and then 20 more steps, synchronised. The modules compiled and the size of the cache are
reported too.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import warp as wp
import warpmps
from warpmps import runtime
runtime.init()
t_import = time.perf_counter() - t0
t0 = time.perf_counter()
sim = warpmps.Simulation(CASE, device=DEVICE)
t_build = time.perf_counter() - t0
dev = sim.device
sim.solver.buffers.time_end.fill_(1e9)
t0 = time.perf_counter()
sim.solver.simulate(1)
wp.synchronize_device(dev)
t_first = time.perf_counter() - t0
t0 = time.perf_counter()
sim.solver.simulate(73 if dev.is_cuda else 1)  # on CUDA: the 64- and 8-step graphs' capture
wp.synchronize_device(dev)
t_capture = time.perf_counter() - t0
t0 = time.perf_counter()
sim.solver.simulate(20)
wp.synchronize_device(dev)
t_steady = (time.perf_counter() - t0) / 20
print("RESULT " + json.dumps({"import_s": t_import, "build_s": t_build, "compile_s": sim.compile_seconds, "first_step_s": t_first, "capture_s": t_capture,
                             "steady_step_s": t_steady, "particles": sim.particle_count, "stages": len(sim.stages),
                             "modules": len({m.__name__ for st in sim.solver.stage_list for m in st.modules})}))
"""


def phase(case, device, cache):
    env = dict(os.environ, WARP_CACHE_PATH=cache)
    code = CHILD.replace("CASE", repr(case)).replace("DEVICE", repr(device))
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"the child process failed:\n{out.stdout}\n{out.stderr}")
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("RESULT "))
    row = json.loads(line[len("RESULT "):])
    row["process_wall_s"] = wall
    row["notices"] = [ln for ln in (out.stdout + out.stderr).splitlines() if ln.startswith("warpmps:")]
    size = 0
    for root, _, files in os.walk(cache):
        size += sum(os.path.getsize(os.path.join(root, f)) for f in files)
    row["cache_bytes"] = size
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--case", default="bridge_small")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    import warp as wp

    with tempfile.TemporaryDirectory(prefix="warpmps_cold_") as cache:
        rows = []
        for name in ("cold", "warm"):
            row = dict(phase=name, case=args.case, device=args.device, warp=wp.config.version, date=time.strftime("%Y-%m-%d"),
                       **phase(args.case, args.device, cache))
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()

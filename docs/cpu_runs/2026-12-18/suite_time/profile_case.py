"""Steps of a built-in case on the CPU after a warm-up, and its stage table: profile_case.py CASE WARMUP_S TIMED_S."""
import sys
import time

import warpmps

sys.path.insert(0, "benchmarks")
from throughput import stage_times
case = sys.argv[1]
sim = warpmps.Simulation(case, device="cpu")
sim.run(float(sys.argv[2]))
b0, f0, s0 = sim.solver.neighbor_builds, sim.solver.neighbor_fallbacks, sim.steps
t0 = time.perf_counter()
sim.run(float(sys.argv[3]))  # run(d) runs d more simulated seconds
dt = time.perf_counter() - t0
n = sim.steps - s0
print(case, sim.particle_count, "steps", n, "ms/step %.2f" % (1e3 * dt / n), "builds", sim.solver.neighbor_builds - b0, "fallbacks", sim.solver.neighbor_fallbacks - f0)
st = stage_times(sim, 10)
tot = sum(st.values())
for k, v in sorted(st.items(), key=lambda kv: -kv[1])[:12]:
    print(f"  {k:24s} {v:7.2f} ms {100*v/tot:5.1f} %")

"""Per-stage wall time inside a real CPU run (CPU launches are synchronous): stage_prof.py CASE T_WARM T_TIMED [key=val ...]"""
import sys, time, collections
import warpmps, os, warp as wp
if os.environ.get("OPT"): wp.config.optimization_level = int(os.environ["OPT"])
case, tw, tt = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
kw = dict(a.split("=", 1) for a in sys.argv[4:])
kw = {k: (float(v) if v.replace('.','',1).replace('e-','',1).isdigit() else v) for k, v in kw.items()}
sim = warpmps.Simulation(case, device="cpu", **kw)
sim.run(tw)
acc = collections.Counter()
for st in sim.solver._stages:
    f = st.run
    def wrap(f=f, name=st.name):
        t = time.perf_counter(); f(); acc[name] += time.perf_counter() - t
    st.run = wrap
b0, f0, s0 = sim.solver.neighbor_builds, sim.solver.neighbor_fallbacks, sim.steps
t0 = time.perf_counter(); sim.run(tt); wall = time.perf_counter() - t0
n = sim.steps - s0
print(case, sim.particle_count, "steps", n, "ms/step %.2f" % (1e3 * wall / n), "in stages %.2f" % (1e3 * sum(acc.values()) / n),
      "builds", sim.solver.neighbor_builds - b0, "fallbacks", sim.solver.neighbor_fallbacks - f0)
for k, v in acc.most_common(14):
    print(f"  {k:24s} {1e3*v/n:7.2f} ms")

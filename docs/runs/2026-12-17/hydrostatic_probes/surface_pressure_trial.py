"""The surface-pressure trial (docs/runs/2026-12-17/hydrostatic_probes/surface_pressure_trial.patch applied):
the hydrostatic case at its defaults (3 d0 sensors), with and without the term; probe means / (rho g h) - 1."""
import time
import warp, warpmps
from warpmps.validation import hydrostatic_error
print(f"# warp {warp.config.version}; CPU; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
for mode in ("extrapolated", "zero"):
    sim = warpmps.Simulation("hydrostatic", device="cpu", term_options={"surface_pressure": {"mode": mode}})
    sim.run()
    b, m = sim.solver.buffers, sim.model
    n = int(sim.state.particle_count.numpy()[0])
    kind, x = m.particle_kind.numpy()[:n], b.particle_x_star.numpy()[:n]
    p, nn = b.particle_p_new.numpy()[:n], b.particle_n_new.numpy()[:n]
    top = (kind == 0) & (nn < m.params.beta * m.n0) & (x[:, 2] > sim.attrs["still_water_depth"] - 1.5 * m.d0)
    print(f"surface_pressure = {mode!r}: stages {'surface_pressure' in sim.stages}; top-layer surface particles {top.sum()}, "
          f"their mean p at 2 s {p[top].mean():.1f} Pa (rho g d0/2 = {1000 * 9.81 * m.d0 / 2:.1f} Pa)")
    for w in ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0)):
        print(f"   {w[0]}-{w[1]} s:", " / ".join(f"{100 * v:+.1f} %" for v in hydrostatic_error(sim, w)[3]))

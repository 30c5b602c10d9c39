import warpmps, numpy as np
LOG = dict(d0=0.1, trunk_length=0.6, trunk_diameter=0.2, root_length=0.0, margin=0.2, side_margin=0.2, depth=0.4)
for sg in (0.5, 0.7):
    sim = warpmps.Simulation("floating_log", device="cpu", specific_gravity=sg, duration=2.5, **LOG)
    sim.run()
    t, f = sim.series_array("time"), sim.series_array("submerged_fraction")
    last = f[t >= t[-1] - 0.5]
    print(f"sg {sg}: tank {sim.attrs['tank_length']:.2f} x {sim.attrs['tank_width']:.2f} m, {sim.particle_count} particles, {sim.steps} steps, "
          f"{sim.wall_time:.1f} s; fraction at 1.5/2.0/2.5 s: {f[np.argmin(abs(t-1.5))]:.3f} {f[np.argmin(abs(t-2.0))]:.3f} {f[-1]:.3f}; "
          f"mean of the last 0.5 s {last.mean():.3f}, range {np.ptp(last):.3f}")

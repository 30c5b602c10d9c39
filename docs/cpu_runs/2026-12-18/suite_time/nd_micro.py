import time, numpy as np, warp as wp, warpmps
from warpmps.kernels.common import DUMMY, MPSParams, sees, weight
from warpmps.kernels.neighbors import NeighborList
from warpmps.terms.number_density import launch_number_density

@wp.kernel
def nd_plain(count: wp.array(dtype=wp.int32), kind: wp.array(dtype=wp.int32), body: wp.array(dtype=wp.int32),
             diameter: wp.array(dtype=float), volume: wp.array(dtype=float), x: wp.array(dtype=wp.vec3),
             ncount: wp.array(dtype=wp.int32), nindex: wp.array2d(dtype=wp.int32), re_ratio: float, radius: float,
             n_out: wp.array(dtype=float)):
    i = wp.tid()
    if i >= count[0]:
        return
    ki = kind[i]
    if ki == DUMMY:
        n_out[i] = 0.0
        return
    bi = body[i]
    xi = x[i]
    rei = re_ratio * diameter[i]
    vi = volume[i]
    s = float(0.0)
    for k in range(ncount[i]):
        j = nindex[k, i]
        rij = x[j] - xi
        r2 = wp.dot(rij, rij)
        if not (r2 < radius * radius) or j == i:
            continue
        if not sees(ki, kind[j], bi, body[j]):
            continue
        r = wp.sqrt(r2)
        s += volume[j] * weight(r, rei) + vi * weight(r, re_ratio * diameter[j])
    n_out[i] = s / (2.0 * vi)

for case in ["hydrostatic", "dam_break"]:
    sim = warpmps.Simulation(case, device="cpu")
    sim.run(0.02)
    m, s, b, sol = sim.model, sim.state, sim.solver.buffers, sim.solver
    x = b.particle_x_star
    out1 = wp.zeros(m.capacity, dtype=float, device="cpu"); out2 = wp.zeros_like(out1)
    sol.neighbors.ok.fill_(1)  # list valid
    # make the list current on x (positions = x_ref) so that both use it
    wp.copy(x, s.particle_x)
    args = lambda: [s.particle_count, m.particles.kind, m.particles.body, m.particles.diameter, m.particles.volume, x,
                    sol.neighbors.count, sol.neighbors.index, m.params.re_ratio, m.params.query_radius]
    for rep in range(2):
        t = time.perf_counter()
        for _ in range(20): launch_number_density(m, sol.grid, s.particle_count, x, out1, sol.neighbors, b.grid_slack_star)
        t1 = (time.perf_counter() - t) / 20
        t = time.perf_counter()
        for _ in range(20): wp.launch(nd_plain, m.capacity, args(), [out2], device="cpu")
        t2 = (time.perf_counter() - t) / 20
    a, c = out1.numpy(), out2.numpy()
    print(case, "framework %.3f ms  plain %.3f ms" % (1e3 * t1, 1e3 * t2), "max |diff|", np.abs(a - c).max(), "equal", np.array_equal(a, c))

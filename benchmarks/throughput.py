"""Throughput of the explicit-MPS step, in particle-steps per second, on a 3D dam-break block.

    python benchmarks/throughput.py --device cuda --particles 250000 1000000 --steps 200
    python benchmarks/throughput.py --device cpu --particles 5000 --steps 20

The block is the dam_break_3d case scaled so that the water holds about the asked number of
particles (walls are counted in the total too). Compilation and graph capture happen in a warm-up
that is not timed. A per-stage breakdown (each stage launched alone in a loop, synchronised) is
printed with --stages. Each row has the time to solution beside particle-steps/s: simulated seconds
per wall second, and the mean step as a sound-speed number dt c / d0 (issue 22: a larger stable
step counts as much as a faster one).

    python benchmarks/throughput.py --device cuda --case bridge --steps 200 --stages

times the ``bridge`` case at its full size instead (from its start; the logs are released later,
so this is the flow's cost). ``--label`` tags the rows, so that runs of two versions of the package
(e.g. PYTHONPATH pointing at an older checkout) can be told apart in one file.
"""

from __future__ import annotations

import argparse
import json
import time

import warp as wp

import warpmps


def build(n_fluid, device, cell_fraction=1.0, **overrides):
    # dam_break_3d: column a x W x 2a; with W = a the fluid holds 2 (a/d0)^3 particles
    d0 = 0.01
    na = max(4, round((n_fluid / 2.0) ** (1.0 / 3.0)))
    a = na * d0
    return warpmps.Simulation("dam_break_3d", device=device, d0=d0, column_width=a, width=a, reorder_interval=0,
                              grid_cell_fraction=cell_fraction, **overrides)


def stage_times(sim, reps):
    """Each stage of the step launched alone reps times, synchronised (ms per launch)."""
    dev = sim.device
    br = {}
    for st in sim.solver.stage_list:
        st.run()
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        for _ in range(reps):
            st.run()
        wp.synchronize_device(dev)
        br[st.name] = 1e3 * (time.perf_counter() - t0) / reps
    return br


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default=None)
    ap.add_argument("--particles", type=int, nargs="+", default=[250_000, 1_000_000])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--stages", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--case", default="dam_break_3d", choices=["dam_break_3d", "bridge", "bridge_small"])
    ap.add_argument("--label", default="")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a solver or scene parameter for every run")
    ap.add_argument("--flow", type=float, default=None, metavar="SECONDS",
                    help="instead of --steps from rest, time SECONDS of simulated flow after the warm-up "
                         "(the dam-break block collapsing: neighbour-list rebuilds and grid fallbacks as in a real run)")
    ap.add_argument("--cell-fraction", type=float, nargs="+", default=[1.0],
                    help="hash-grid cell size / query radius; several values compare them in one run")
    args = ap.parse_args()
    rows = []
    from warpmps.cli import parse_sets
    from warpmps.config import parse_value
    from warpmps.scenes import allowed_keys

    # each --set text parsed by its field's type (a bool from true/false, a tuple from 0,0,-9.81);
    # an unknown key is passed on, and make_case refuses it naming the allowed keys
    keys = {k: t for group in allowed_keys(args.case).values() for k, t in group.items()}
    overrides = {k: parse_value(k, v, keys[k]) if k in keys else v for k, v in parse_sets(args.set).items()}
    sizes = args.particles if args.case == "dam_break_3d" else [None]
    for n, frac in [(n, f) for n in sizes for f in args.cell_fraction]:
        if n is None:
            sim = warpmps.Simulation(args.case, device=args.device, grid_cell_fraction=frac, **overrides)
        else:
            sim = build(n, args.device, frac, **overrides)
        dev = sim.device
        sim.solver.buffers.time_end.fill_(1e9)
        sim.solver.simulate(64 + 8 + 1 if dev.is_cuda else 2)  # compile, capture the graphs
        wp.synchronize_device(dev)
        builds0, fallbacks0 = sim.solver.neighbor_builds, sim.solver.neighbor_fallbacks
        step0 = int(sim.state.step.numpy()[0])
        time0 = float(sim.state.time.numpy()[0])
        t0 = time.perf_counter()
        if args.flow:
            sim.solver.advance_to(float(sim.state.time.numpy()[0]) + args.flow)
        else:
            sim.solver.simulate(args.steps)
        wp.synchronize_device(dev)
        el = time.perf_counter() - t0
        sim.solver.check_guard()
        steps = int(sim.state.step.numpy()[0]) - step0
        simulated = float(sim.state.time.numpy()[0]) - time0
        total = sim.particle_count
        row = {"label": args.label, "case": args.case, "device": str(dev), "card": dev.name if dev.is_cuda else "cpu", "warp": wp.config.version, "particles": total,
               "fluid": sim.model.kind_count("fluid"), "steps": steps, "flow_s": args.flow, "seconds": el,
               "particle_steps_per_s": total * steps / el, "ms_per_step": 1e3 * el / steps,
               # time to solution: simulated seconds per wall second, and the mean step as a sound-speed number dt c / d0
               "simulated_s": simulated, "sim_s_per_wall_s": simulated / el,
               "dt_c_over_d0": simulated / steps * sim.model.sound_speed / sim.model.d0 if steps else None, "cell_fraction": frac, "set": args.set,
               "neighbor_builds": sim.solver.neighbor_builds - builds0, "neighbor_fallback_steps": sim.solver.neighbor_fallbacks - fallbacks0}
        if args.stages:
            row["stage_ms"] = stage_times(sim, max(5, args.steps // 10))
        if dev.is_cuda:
            row["gpu_mem_bytes_per_particle"] = wp.get_mempool_used_mem_current(dev) / total if wp.is_mempool_enabled(dev) else None
        rows.append(row)
        print(json.dumps(row), flush=True)
        del sim
    if args.json:  # appends to an existing file, so that several runs collect in one
        try:
            with open(args.json) as f:
                rows = json.load(f) + rows
        except (OSError, ValueError):
            pass
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()

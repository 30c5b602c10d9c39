"""Batched members against one after another, in one process on one device (issue 21).

    python benchmarks/batch_gpu.py --case bridge --members 32 --duration 10 --alone 2 --json out/batch.json
    python benchmarks/batch_gpu.py --case bridge_small --members 2 --duration 0.1 --alone 2 --device cpu --json /tmp/b.json

Runs members seeds 0..M-1 as one :class:`warpmps.batch.Batch` for ``duration`` model seconds, then
the first ``alone`` of them one after another (plain ``Simulation.run``), timing each, and writes
the JSON: build and run wall times, steps, particle-steps per second, the batch's time per member,
and the one-after-another time for all M members (measured per member on the first ``alone``,
times M: 32 bridge runs of 10 s one after another would not fit in one device call). Each member
alone and in the batch must take the same steps (the batch's clock is exact); the largest
position difference by particle id is reported (round-off, grown over the run). Kernels are
compiled before any timing (a short warm run of one member and of a batch of two).

``--max-wall S`` stops the batch after S wall seconds (at an output time) and records how far it
got (``batch_time_reached``, ``batch_cut``), so that a device call that would run out keeps a
measured rate: the batched time is then extrapolated linearly in simulated time (labelled, and
optimistic where particles are added over the run), and the members alone, which always run the
whole duration, are not compared position by position. ``--alone-first`` runs them before the
batch. The batch prints a line every simulated second.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def _positions(sim):
    order = np.argsort(sim.ids())
    return sim.ids()[order], sim.positions()[order]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default="bridge")
    p.add_argument("--members", type=int, default=32)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--alone", type=int, default=2, help="members also run alone, one after another (the first N seeds)")
    p.add_argument("--device", default="cuda")
    p.add_argument("--json", default=None)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a case override for every member")
    p.add_argument("--max-wall", type=float, default=None, help="stop the batch after this many wall seconds (at an output time)")
    p.add_argument("--alone-first", action="store_true", help="run the members alone before the batch (their times survive a cut call)")
    a = p.parse_args(argv)
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
    import warp as wp

    import warpmps
    from warpmps.batch import Batch

    over = {}
    for item in a.set:
        k, v = item.split("=", 1)
        over[k] = json.loads(v) if v[:1].isdigit() or v[:1] in "-[{" else v
    out = {"case": a.case, "members": a.members, "duration": a.duration, "device": a.device, "warp": wp.config.version,
           "date": time.strftime("%Y-%m-%d"), "overrides": over}
    if a.device.startswith("cuda"):
        out["card"] = wp.get_device(a.device).name

    def dump():
        if a.json:
            os.makedirs(os.path.dirname(os.path.abspath(a.json)), exist_ok=True)
            with open(a.json, "w") as f:
                json.dump(out, f, indent=1)

    # warm: compile every kernel of a member and of a batch
    t0 = time.perf_counter()
    warpmps.Simulation(a.case, device=a.device, seed=0, **over).run(0.01)
    Batch([warpmps.Simulation(a.case, device=a.device, seed=s, **over) for s in (0, 1)]).run(0.01)
    out["warm_s"] = time.perf_counter() - t0
    print(f"warm {out['warm_s']:.1f} s", flush=True)

    t0 = time.perf_counter()
    sims = [warpmps.Simulation(a.case, device=a.device, seed=s, **over) for s in range(a.members)]
    batch = Batch(sims)
    wp.synchronize_device(a.device)
    out["batch_build_s"] = time.perf_counter() - t0
    out["batch_capacity"] = batch.model.capacity
    out["batch_grid_dim"] = batch.model.solver_config.grid_dim
    print(f"batch of {a.members} built in {out['batch_build_s']:.1f} s ({batch.model.capacity} slots, grid {out['batch_grid_dim']}^3)", flush=True)
    class OutOfTime(Exception):
        pass

    start = [0.0]
    last_print = [0.0]

    def on_output(k, sim):  # after each member's sample (a tripped member has none: any member's counts)
        if sim.time - last_print[0] >= 1.0 - 1e-9:
            last_print[0] = sim.time
            print(f"batch t = {sim.time:.2f} s, wall {time.perf_counter() - start[0]:.1f} s", flush=True)
        if a.max_wall is not None and time.perf_counter() - start[0] > a.max_wall:
            raise OutOfTime()

    def run_batch():
        start[0] = time.perf_counter()
        try:
            trips = batch.run(a.duration, on_output=on_output)
        except OutOfTime:
            trips = list(batch.trips)
            out["batch_cut"] = True
            print(f"batch stopped at t = {batch.time:.3f} s: --max-wall {a.max_wall} s reached", flush=True)
        wp.synchronize_device(a.device)
        out["batch_run_s"] = time.perf_counter() - start[0]
        out["batch_time_reached"] = float(batch.time)
        out["batch_steps"] = batch.steps
        out["batch_trips"] = [None if t is None else str(t) for t in trips]
        parts = [s.particle_count for s in batch.members]
        out["batch_particles_end"] = parts
        out["batch_particle_steps_per_s"] = float(np.mean(parts)) * a.members * batch.steps / out["batch_run_s"]
        print(f"batch: {out['batch_run_s']:.1f} s for {a.members} members x {batch.time:.3g} s ({batch.steps} steps), "
              f"{out['batch_particle_steps_per_s']:.3g} particle-steps/s; tripped: {sum(t is not None for t in trips)}", flush=True)
        dump()

    if not a.alone_first:
        run_batch()

    alone, alone_x = [], []
    for s in range(min(a.alone, a.members)):
        t0 = time.perf_counter()
        sim = warpmps.Simulation(a.case, device=a.device, seed=s, **over)
        t1 = time.perf_counter()
        trip = sim.run(a.duration, raise_on_trip=False)
        wp.synchronize_device(a.device)
        t2 = time.perf_counter()
        entry = {"seed": s, "build_s": t1 - t0, "run_s": t2 - t1, "steps": sim.steps, "tripped": trip is not None,
                 "particle_steps_per_s": sim.particle_count * sim.steps / (t2 - t1)}
        alone.append(entry)
        alone_x.append(_positions(sim))  # (ids, positions) only: the member's arrays are freed before the batch runs
        del sim
        print(f"alone seed {s}: build {entry['build_s']:.1f} s, run {entry['run_s']:.1f} s, steps {entry['steps']}", flush=True)
        out["alone"] = alone
        dump()
    if a.alone_first:
        run_batch()
    complete = not out.get("batch_cut", False)
    for entry, (ids_a, x_a) in zip(alone, alone_x):  # the same member alone and in the batch (only when the batch ran the whole duration)
        member = batch.members[entry["seed"]]
        entry["batch_steps"] = member.steps
        if complete:
            ids_b, x_b = _positions(member)
            entry["same_particles"] = bool(np.array_equal(ids_a, ids_b))
            entry["max_dx_m"] = float(np.max(np.linalg.norm(x_a - x_b, axis=1))) if entry["same_particles"] else None
            print(f"seed {entry['seed']}: steps alone {entry['steps']}, in the batch {member.steps}; max |dx| {entry['max_dx_m']}", flush=True)
    dump()
    if alone:
        per = float(np.mean([e["build_s"] + e["run_s"] for e in alone]))
        out["one_after_another_s_estimate"] = per * a.members
        run_s = out["batch_run_s"]
        if not complete:  # extrapolated linearly from the simulated time the batch reached (labelled; optimistic
            # for a scene that gains particles, as the bridge does behind a jam)
            run_s *= a.duration / max(out["batch_time_reached"], 1e-12)
            out["batched_s_extrapolated_from_t"] = out["batch_time_reached"]
        out["batched_s"] = out["batch_build_s"] + run_s
        out["speedup"] = out["one_after_another_s_estimate"] / out["batched_s"]
        print(f"{a.members} members: one after another ~{out['one_after_another_s_estimate']:.0f} s ({per:.1f} s each, measured on "
              f"{len(alone)}), batched {out['batched_s']:.0f} s{'' if complete else ' (extrapolated)'}: {out['speedup']:.2f}x", flush=True)
    dump()

if __name__ == "__main__":
    main()

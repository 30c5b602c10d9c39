"""How far two runs that should agree up to round-off drift apart, on one device.

    python benchmarks/divergence.py --device cuda

For the dam break (d0 = 0.02 m, 0.02 s, then 0.02 s more) it compares a run with itself repeated
(determinism), with a run reordered by cell halfway, and with a run whose coordinates were
perturbed by one float32 round-off halfway, for the solver's default neighbour list, an every-step
list and no list. For ``bridge_small`` it runs 2.6 s with and without the list and prints the
largest fluid speed every 0.1 s, and any guard trip.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

import warpmps

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from support import perturb_by_roundoff  # noqa: E402


def dam_break(device, sets):
    sims = [warpmps.Simulation("dam_break", device=device, d0=0.02, reorder_interval=0, **sets) for _ in range(4)]
    for s in sims:
        s.run(0.02)
    a, a2, b, c = sims
    b.solver.reorder()
    perturb_by_roundoff(c)
    for s in sims:
        s.run(0.02)
    xs = [s.positions()[np.argsort(s.ids())] for s in sims]
    out = {}
    for name, x in zip(("repeat", "reorder", "roundoff"), xs[1:]):
        d = np.linalg.norm(x - xs[0], axis=1)
        out[name] = {"max": float(d.max()), "p99": float(np.quantile(d, 0.99)), "n_over_1e-4": int((d > 1e-4).sum())}
    out["steps"] = a.steps
    out["builds"] = [int(s.solver.neighbor_builds) for s in sims]
    out["fallbacks"] = [int(s.solver.neighbor_fallbacks) for s in sims]
    return out


def bridge_small(device, sets, until=2.6):
    sim = warpmps.Simulation("bridge_small", device=device, **sets)
    hist = []
    trip = None
    t = 0.0
    while t < until - 1e-9 and trip is None:
        trip = sim.run(0.1, raise_on_trip=False)
        t = sim.time
        v = sim.velocities("fluid")
        x = sim.positions("fluid")
        s = np.linalg.norm(v, axis=1)
        k = int(np.argmax(s))
        hist.append((round(t, 3), round(float(s[k]), 3), [round(float(c), 3) for c in x[k]], round(float(x[:, 2].max()), 3)))
    return {"trip": None if trip is None else str(trip)[:300], "history": hist, "steps": sim.steps}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default=None)
    ap.add_argument("--skip-bridge", action="store_true")
    args = ap.parse_args()
    variants = {"default": {}, "every_step": {"neighbor_rebuild": "every_step"}, "nolist": {"neighbor_list_size": 0}}
    for name, sets in variants.items():
        print(json.dumps({"case": "dam_break", "variant": name, **dam_break(args.device, sets)}), flush=True)
    if not args.skip_bridge:
        for name in ("default", "nolist"):
            print(json.dumps({"case": "bridge_small", "variant": name, **bridge_small(args.device, variants[name])}), flush=True)


if __name__ == "__main__":
    main()

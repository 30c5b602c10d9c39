"""Reordering check on one device: every per-particle array permuted with the ids, then the
first steps after a reordering compared with an unreordered twin, particle by particle (by id).

    python benchmarks/reorder_check.py --device cuda [--no-graphs]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import warpmps
from warpmps.cli import parse_sets
from warpmps.solver import Solver


def by_id(sim, arr):
    n = sim.particle_count
    a = arr.numpy()[:n].copy()
    return a[np.argsort(sim.model.particle_id.numpy()[:n])]


def fields(sim):
    m, s = sim.model, sim.state
    names = ["particle_kind", "particle_diameter", "particle_volume", "particle_density", "particle_body", "particle_rest"]
    out = {k: by_id(sim, getattr(m, k)) for k in names}
    out.update({k: by_id(sim, getattr(s, k)) for k in ["particle_x", "particle_v", "particle_p", "particle_n"]})
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default=None)
    ap.add_argument("--no-graphs", action="store_true")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--mode", default="pair", choices=["pair", "twin", "solo"],
                    help="pair: b reordered, stepped alternately with a; twin: neither reordered; "
                         "solo: a alone, then b alone (in turn, not interleaved)")
    ap.add_argument("--steps", type=int, default=12)
    args = ap.parse_args()
    if args.no_graphs:
        Solver.uses_graphs = property(lambda self: False)
    sets = parse_sets(args.set)  # text: make_case(strings=True) parses it by each field's type
    case = warpmps.make_case("dam_break", dict({"d0": 0.02, "reorder_interval": 0}, **sets), strings=True)
    a, b = (warpmps.Simulation(case, device=args.device) for _ in range(2))
    if args.mode == "solo":
        hist = {}
        for s in (a, b):
            s.run(0.02)
            if s is b:
                b.solver.reorder()
            hist[id(s)] = [fields(s)]
            for _ in range(args.steps):
                s.step(1)
                hist[id(s)].append(fields(s))
        pairs = list(zip(hist[id(a)], hist[id(b)]))
    else:
        for s in (a, b):
            s.run(0.02)
        if args.mode == "pair":
            b.solver.reorder()
        pairs = [(fields(a), fields(b))]
        for _ in range(args.steps):
            for s in (a, b):
                s.step(1)
            pairs.append((fields(a), fields(b)))
    fa, fb = pairs[0]
    print(json.dumps({"mode": args.mode, "after_reorder": {k: float(np.max(np.abs(fa[k].astype(np.float64) - fb[k].astype(np.float64)))) for k in fa}}))
    kind = fa["particle_kind"]
    for step, (fa, fb) in enumerate(pairs[1:], start=1):
        row = {"step": step}
        for k in ("particle_x", "particle_v", "particle_p", "particle_n"):
            d = np.abs(fa[k].astype(np.float64) - fb[k].astype(np.float64))
            d = d.max(axis=1) if d.ndim == 2 else d
            j = int(np.argmax(d))
            row[k] = [float(d[j]), j, int(kind[j]), int((d > 1e-3 * max(1e-12, float(np.abs(fa[k]).max()))).sum())]
        row["n_min_fluid"] = [float(fa["particle_n"][kind == 0].min()), float(fb["particle_n"][kind == 0].min())]
        print(json.dumps(row), flush=True)
    j = row["particle_x"][1]
    print(json.dumps({"worst_id": j, "x_a": fa["particle_x"][j].tolist(), "x_b": fb["particle_x"][j].tolist(),
                      "n_a": float(fa["particle_n"][j]), "n_b": float(fb["particle_n"][j]), "p_a": float(fa["particle_p"][j]), "p_b": float(fb["particle_p"][j])}))


if __name__ == "__main__":
    main()

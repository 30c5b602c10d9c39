"""Many bodies (issue 22): a raft of the paper's logs in flowing water against a deck, and what the
rigid stages cost of its step.

    python benchmarks/raft.py --device cuda --logs 2000 --compare 28 --json raft.json
    python benchmarks/raft.py --device cpu --logs 12 --compare 2 --width 4 --depth 1.5 --steps 3   # a smoke run

The scene (:class:`Raft`, built with the public Scene API): a flat, open tank ``length`` x
``width`` with water ``depth`` deep moving at ``velocity`` (m/s, +x) towards a deck, a slab across
the whole width at the water surface near the downstream wall; upstream of it, the logs
(:func:`warpmps.bodies.log_shape`, the paper's log at d0 = 0.1 m: 1.8 m trunk of 0.4 m, 0.6 m of
roots, specific gravity 0.7) lie along x in rows and columns, in ``layers`` layers from the
surface up, each log one particle clear of the next, with the water's velocity. The logs are
placed at the start (no feeder), so the rigid stages work on all of them from the first step.

Each run reports the step (graph replay on CUDA, ``--steps`` steps after a warm-up that compiles
and captures) and each stage launched alone (synchronised, ms per launch), the rigid stages'
share of the sum of stage times (contact_count, contact, friction, rigid_sum, rigid_update,
rigid_scatter, body_pressure), particle counts and memory. ``--compare K`` runs the same tank and water
with K logs in one layer, scaled up by (N / K)^(1/3) in every length (so the log particles are about as many,
in K bodies): if the per-body reductions (atomic adds into one body's sums) serialised, the few
big bodies' ``rigid_sum`` would cost much more than the many small bodies'. ``--replicas 1,auto``
runs each case with one address per body (R = 1, the code before) and with the partial sums
Model.body_sum_replicas chooses, in the same process.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass

import numpy as np

import warpmps
from throughput import stage_times  # benchmarks/throughput.py: each stage launched alone, synchronised
from warpmps.bodies import LogParams, log_params_of, log_shape
from warpmps.config import check_range

RIGID_STAGES = ("contact_count", "contact", "friction", "rigid_sum", "rigid_update", "rigid_scatter", "body_pressure")


@dataclass(frozen=True)
class RaftParams(LogParams):
    """A raft of logs against a deck (m, m/s).

    Attributes:
        d0 [m]: particle diameter.
        logs: number of logs in the raft.
        layers: layers of logs, from the water surface up.
        length [m]: tank length; None: long enough for the raft and 6 m of water beyond it.
        width [m]: tank width.
        depth [m]: water depth.
        velocity [m/s]: initial velocity of the water and the logs, along +x.
        deck_thickness [m]: thickness of the deck slab, centred on the water surface.
    """

    logs: int = 2000
    layers: int = 6
    length: float | None = None
    width: float = 16.0
    depth: float = 2.2
    velocity: float = 1.0
    deck_thickness: float = 0.4

    def __post_init__(self):
        super().__post_init__()
        check_range("logs", self.logs, 1, 100_000)
        check_range("layers", self.layers, 1, 20)
        check_range("width", self.width, 4 * self.d0, None)
        check_range("depth", self.depth, self.trunk_diameter + 4 * self.d0, None)
        check_range("velocity", self.velocity, 0.0, 5.0)
        check_range("deck_thickness", self.deck_thickness, 2 * self.d0, None)


def _layout(p, shape):
    """Log origins of the raft (rows along x, columns across y, layers up) and the raft's length."""
    d = p.d0
    lo, hi = shape.points.min(0) - 0.5 * d, shape.points.max(0) + 0.5 * d
    span = hi - lo
    pitch = span + d  # one particle clear of the next log
    cols = max(1, int((p.width - 2 * d) // pitch[1]))
    per_layer = int(math.ceil(p.logs / p.layers))
    rows = int(math.ceil(per_layer / cols))
    origins = []
    z0 = p.depth - 0.5 * (hi[2] - lo[2]) - lo[2]  # the bottom layer's axis at the surface
    for k in range(p.logs):
        layer, rest = divmod(k, rows * cols)
        row, col = divmod(rest, cols)
        origins.append((2 * d - lo[0] + row * pitch[0], d - lo[1] + col * pitch[1] + 0.5 * (p.width - cols * pitch[1]),
                        z0 + layer * pitch[2]))
    return np.asarray(origins), rows * pitch[0], span


class Raft(warpmps.Scene):
    name = "raft"
    description = "a raft of logs in flowing water against a deck (benchmark of the rigid stages)"
    Params = RaftParams
    run_defaults = {"duration": 1.0, "output_interval": 0.05}

    def reference_speed(self, p, solver):
        return max(p.velocity, math.sqrt(2 * 9.81 * p.depth))

    def build(self, b, p, solver):
        d = p.d0
        shape = log_shape(log_params_of(p), solver.rho0)
        origins, raft_len, span = _layout(p, shape)
        length = p.length if p.length is not None else raft_len + 6.0 + 2 * d
        nx, ny, nz = int(math.ceil(length / d)), int(math.ceil(p.width / d)), max(1, round(p.depth / d))
        lx, ly, h = nx * d, ny * d, nz * d
        top = h + (p.layers + 1) * (span[2] + d)
        deck_x = lx - 3.0
        b.add_solid(warpmps.geometry.Box((deck_x, 0.0, h - 0.5 * p.deck_thickness), (deck_x + 1.0, ly, h + 0.5 * p.deck_thickness)),
                    name="deck")
        b.add_fluid(warpmps.geometry.Box((0.0, 0.0, 0.0), (lx, ly, h)), velocity=(p.velocity, 0.0, 0.0))
        b.add_tank((0, 0, 0), (lx, ly, top))
        for k, o in enumerate(origins):
            b.add_body(shape, o, velocity=(p.velocity, 0.0, 0.0), name=f"log_{k:04d}")
        b.build_solids()
        b.remove_fluid_near(np.concatenate([shape.points + o for o in origins]), 0.9 * d)
        b.attrs.update({"logs": p.logs, "log_particles": len(shape.kinds), "tank_length": length, "deck_x": deck_x})


def measure(device, steps, reps, replicas="auto", **params):
    """One run; replicas: "auto" (Model.body_sum_replicas) or R, the partial sums per body forced
    (R = 1: every particle of a body adds into one address, the code before issue 22's change)."""
    import warp as wp

    import warpmps.model as model_module

    chosen = model_module.body_sum_replicas
    if replicas != "auto":
        model_module.body_sum_replicas = lambda n, cuda: int(replicas)
    t0 = time.perf_counter()
    try:
        sim = warpmps.Simulation(Raft(), device=device, **params)
    finally:
        model_module.body_sum_replicas = chosen
    build_s = time.perf_counter() - t0
    dev = sim.device
    sim.solver.buffers.time_end.fill_(1e9)
    sim.solver.simulate(64 + 8 + 1 if dev.is_cuda else 1)  # compile, capture
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    sim.solver.simulate(steps)
    wp.synchronize_device(dev)
    el = time.perf_counter() - t0
    sim.solver.check_guard()
    st = stage_times(sim, reps)
    total = sum(st.values())
    rigid = sum(v for k, v in st.items() if k in RIGID_STAGES)
    row = {"logs": sim.model.body_count, "log_particles": sim.model.kind_count("rigid") + sim.model.kind_count("small_rigid"),
           "particles": sim.particle_count, "fluid": sim.model.kind_count("fluid"), "device": str(dev),
           "card": dev.name if dev.is_cuda else "cpu", "warp": wp.config.version, "steps": steps, "ms_per_step": 1e3 * el / steps,
           "particle_steps_per_s": sim.particle_count * steps / el, "stage_ms": st, "rigid_stage_ms": rigid,
           "rigid_share_of_stage_sum": rigid / total if total else None, "build_s": build_s, "params": {k: v for k, v in params.items()},
           "body_particle_max": sim.model.body_particle_max, "body_sum_replicas": sim.model.body_sum_replicas, "replicas_asked": replicas,
           "tank_length": float(sim.attrs["tank_length"]), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    if dev.is_cuda and wp.is_mempool_enabled(dev):
        row["gpu_mem_bytes"] = wp.get_mempool_used_mem_current(dev)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--logs", type=int, default=2000)
    ap.add_argument("--compare", type=int, default=28, help="also run K bigger logs with about the same log particles (0: not)")
    ap.add_argument("--layers", type=int, default=6)
    ap.add_argument("--width", type=float, default=16.0)
    ap.add_argument("--depth", type=float, default=2.2)
    ap.add_argument("--d0", type=float, default=0.1)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--replicas", default="auto",
                    help="comma-separated: 'auto' and/or R, the per-body partial sums (1: one address a body, as before); each run for each")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    choices = [c if c == "auto" else int(c) for c in args.replicas.split(",")]
    runs = [dict(logs=args.logs, layers=args.layers, width=args.width, depth=args.depth, d0=args.d0)]
    if args.compare:
        f = (args.logs / args.compare) ** (1.0 / 3.0)
        lp = LogParams()
        runs.append(dict(logs=args.compare, layers=1, width=args.width, depth=args.depth, d0=args.d0, trunk_length=lp.trunk_length * f,
                         trunk_diameter=lp.trunk_diameter * f, root_length=lp.root_length * f))
    rows = []
    for k, params in enumerate(runs):
        if k:  # the comparison in the same tank (the same water)
            params["length"] = rows[0]["tank_length"]
        for rep in choices:
            row = measure(args.device, args.steps, args.reps, replicas=rep, **params)
            rows.append(row)
            print(json.dumps(row), flush=True)
            if args.json:
                with open(args.json, "w") as fh:
                    json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()

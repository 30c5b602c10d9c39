"""Walls under impact (issue 19): a 3D dam break in a closed tank with a box obstacle on its floor
(the geometry of Kleefsman et al. 2005 / SPHERIC test 2, snapped to the d0 lattice: tank 3.22 x 1 x
1 m, water column 1.228 x 1 x 0.55 m at the far end, obstacle 0.161 x 0.403 x 0.161 m), built
with the public Scene API (``add_tank`` with 1 wall + 2 dummy layers, ``add_solid``).

At every output time (0.02 s) it prints the water particles behind a wall (centre inside a wall or
dummy cell), those past the tank's inner faces or inside the obstacle box, the escapes so far and
the largest water speed; a JSON summary goes to --json.

    python benchmarks/wall_impact.py --d0 0.04 --duration 1.0 [--set wall_penetration=off]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--d0", type=float, default=0.04)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--set", action="append", default=[], help="solver setting name=value (e.g. wall_penetration=off)")
    ap.add_argument("--force", action="store_true",
                    help="also the water's force on the obstacle, at each output time (instant) and averaged over each output interval")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)

    import warpmps
    from warpmps.config import SolverConfig, parse_value
    from warpmps.geometry import Box
    from warpmps.scene import Scene
    from warpmps.state import COUNTERS

    d0 = a.d0
    fields = {f.name: f for f in dataclasses.fields(SolverConfig)}
    overrides = {}
    for item in a.set:
        k, v = item.split("=", 1)
        overrides[k] = parse_value(k, v, fields[k].type)

    def snap(v):
        return np.round(np.asarray(v, np.float64) / d0) * d0

    L, W, H = snap([3.22, 1.0, 1.0])
    CL, CH = snap([1.228, 0.55])
    olo, ohi = snap([0.6635, 0.295, 0.0]), snap([0.8245, 0.698, 0.161])

    @dataclasses.dataclass(frozen=True)
    class Params:
        d0: float = a.d0

    class WallImpact(Scene):
        name = "wall_impact"
        description = "3D dam break in a closed tank with a box obstacle"
        run_defaults = {"duration": a.duration, "output_interval": 0.02}
        solver_defaults = overrides

        def reference_speed(self, p, solver):
            return float(np.sqrt(2 * 9.81 * CH))

        def build(self, b, p, solver):
            b.add_fluid_block((L - CL, 0, 0), (L, W, CH))
            b.add_tank((0, 0, 0), (L, W, H), open_top=False)
            b.add_solid(Box(tuple(olo), tuple(ohi)), name="obstacle")
            if a.force:
                from warpmps.diagnostics import SolidForce

                b.add_diagnostic(*SolidForce("obstacle", name="force_obstacle_instant", parts=False).series())
                b.add_diagnostic(*SolidForce("obstacle", name="force_obstacle_interval", parts=False, average="interval").series())

    WallImpact.Params = Params
    sim = warpmps.Simulation(WallImpact(), device=a.device)
    kind = sim.model.particle_kind.numpy()
    bnd = (kind == 1) | (kind == 2)
    x_b = sim.state.particle_x.numpy()[bnd].astype(np.float64)

    def cell_key(x):  # the d0 lattice cell of x (every wall and dummy here sits at a cell centre)
        c = np.floor(x / d0).astype(np.int64) + 1024
        return (c[:, 0] * 4096 + c[:, 1]) * 4096 + c[:, 2]

    wall_cells = np.unique(cell_key(x_b))
    rows = []
    t0 = time.perf_counter()

    def sample(s):
        x = s.positions("fluid").astype(np.float64)
        inside = int(np.isin(cell_key(x), wall_cells).sum())
        past = int(np.any((x < 0) | (x > [L, W, H]), axis=1).sum())
        in_obstacle = int(np.all((x > olo) & (x < ohi), axis=1).sum())
        c = s.state.counters.numpy()
        row = dict(t=round(s.time, 6), steps=s.steps, behind_wall=inside, past_tank=past, in_obstacle=in_obstacle,
                   escaped=int(c[COUNTERS["escaped"]]), corrections=int(c[COUNTERS["wall_corrections"]]),
                   max_speed=float(np.linalg.norm(s.velocities("fluid"), axis=1).max()), wall_s=round(time.perf_counter() - t0, 1))
        if a.force:
            for name in ("force_obstacle_instant", "force_obstacle_interval"):
                row[name] = [float(v) for v in s.series[name][-1]]
        rows.append(row)
        print(json.dumps(row), flush=True)

    print(f"particles {sim.particle_count}, water {len(sim.positions('fluid'))}, stages {sim.stages}", flush=True)
    sim.run(on_output=sample, raise_on_trip=False)
    extra = {}
    if a.force:  # what each stage costs (launched alone, ms): the interval force's pass against the number density's
        from throughput import stage_times

        sim.solver.buffers.time_end.fill_(1.0e9)  # else the clock, at the output time, gives dt = 0 and the dt-weighted pass does nothing
        st = stage_times(sim, 3)
        extra = {"stage_ms": st, "step_ms_sum": sum(st.values())}
    summary = dict(d0=d0, settings=a.set, particles=sim.particle_count, stopped=str(sim.stopped) if sim.stopped else None, **extra,
                   worst_behind_wall=max(r["behind_wall"] for r in rows), worst_past_tank=max(r["past_tank"] for r in rows),
                   worst_in_obstacle=max(r["in_obstacle"] for r in rows), escaped=rows[-1]["escaped"],
                   max_speed=max(r["max_speed"] for r in rows), wall_s=rows[-1]["wall_s"], rows=rows)
    print("summary", json.dumps({k: v for k, v in summary.items() if k != "rows"}))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(summary, f, indent=1)


if __name__ == "__main__":
    main()

"""Record (or check) SHA-256 hashes of the CPU state after a few steps of each built-in case.

    python benchmarks/step_hashes.py --write tests/data/step_hashes.json   # record (this CPU's hashes)
    python benchmarks/step_hashes.py                                        # compare with the record

The guard for refactors of the step (issue 18): a change that must not alter results keeps every
hash; tests/test_step_hashes.py compares them. Each case runs at a small size for enough steps
to pass through every stage it has (bodies, contacts, emitters); the variants cover the other
options of the step (standard gradient without collisions, Tait with tension and no neighbour
list). Reordering (every 200 steps) is covered by its own tests.

The record holds the cases (overrides, steps, particles) once and the hashes per CPU signature
(``sha256``: {signature: {case: hash}}): Warp's CPU code, and so the last bits, depend on the
instruction set. ``--write`` adds or replaces this CPU's hashes; a CPU's hashes of the same cases
recorded earlier are kept (record every CPU on the same code, before a change).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys

import numpy as np

VARIANTS = {
    "dam_break_small": ({}, 60),
    "hydrostatic": ({"d0": 0.03}, 40),
    "dam_break_3d": ({"d0": 0.025}, 30),
    "floating_log": ({}, 30),
    "log_drop": ({}, 40),
    "log_drop:water": ({"medium": "water"}, 30),
    "friction_slide": ({}, 40),
    "bridge_small:feeder": ({"feeder_start": 0.0, "log_count": 2}, 30),
    "dam_break_small:standard": ({"pressure_gradient": "standard", "collision": "off"}, 40),
    "dam_break_small:tait": ({"eos": "tait", "allow_tension": True, "neighbor_list_size": 0}, 40),
}
"""name[:variant] -> (overrides, steps)."""


ISA_FLAGS = ("sse4_2", "avx", "avx2", "fma", "f16c", "avx512f", "avx512dq", "avx512bw", "avx512vl", "avx512_fp16", "amx_tile")
"""CPU features that change Warp's CPU code (it compiles with -march=native): hashes recorded on
one set hold only where the same set is present."""


def cpu_signature() -> str:
    """The machine's ISA features among ISA_FLAGS (Linux /proc/cpuinfo), e.g. "avx,avx2,fma"."""
    import platform

    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    except OSError:
        flags = []
    return platform.machine() + ":" + ",".join(fl for fl in ISA_FLAGS if fl in flags)


def state_digest(sim) -> str:
    n = sim.particle_count
    h = hashlib.sha256()
    s, m = sim.state, sim.model
    for a in (s.particle_x.numpy()[:n], s.particle_v.numpy()[:n], s.particle_p.numpy()[:n], s.particle_n.numpy()[:n],
              m.particle_id.numpy()[:n], s.body_q.numpy(), s.body_v.numpy(), s.body_w.numpy(), s.time.numpy(), s.step.numpy()):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def run_all(names=None, guard=None):
    """{case[:variant]: overrides, steps, particles, sha256}. guard(solver), when given, is a
    context manager around the steps yielding a list of findings, stored as "findings" (the tests'
    capture-safety check, tests/support/capture.py, shares these runs)."""
    import contextlib

    import warpmps

    out = {}
    for key, (over, steps) in VARIANTS.items():
        if names is not None and key not in names:
            continue
        sim = warpmps.Simulation(key.split(":")[0], device="cpu", **over)
        sim.solver.load_modules()
        with (guard(sim.solver) if guard is not None else contextlib.nullcontext([])) as findings:
            sim.step(steps)
        out[key] = {"overrides": over, "steps": steps, "particles": sim.particle_count, "sha256": state_digest(sim)}
        if guard is not None:
            out[key]["findings"] = list(findings)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", default=None, help="write the hashes to this JSON file")
    ap.add_argument("--check", default=os.path.join(os.path.dirname(__file__), "..", "tests", "data", "step_hashes.json"))
    args = ap.parse_args()
    got = run_all()
    sig = cpu_signature()
    if args.write:
        import warp as wp

        cases = {k: {f: v for f, v in r.items() if f != "sha256"} for k, r in got.items()}
        hashes = {sig: {k: r["sha256"] for k, r in got.items()}}
        if os.path.exists(args.write):
            with open(args.write) as f:
                old = json.load(f)
            if old.get("cases") == cases and old.get("warp") == wp.config.version:  # the same cases: keep the other CPUs' hashes
                hashes = {**old["sha256"], **hashes}
            else:
                print(f"{args.write}: its cases or Warp version differ; the other CPUs' hashes are dropped")
        with open(args.write, "w") as f:
            json.dump({"warp": wp.config.version, "cases": cases, "sha256": hashes}, f, indent=1, sort_keys=True)
            f.write("\n")
        print(f"wrote {len(got)} hashes of {sig} to {args.write} ({len(hashes)} CPUs recorded)")
        return 0
    with open(args.check) as f:
        record = json.load(f)
    if sig not in record["sha256"]:
        print(f"recorded on CPUs with {sorted(record['sha256'])}, this one has {sig}: not comparable bit for bit")
        return 2
    want = record["sha256"][sig]
    bad = [k for k in want if got.get(k, {}).get("sha256") != want[k]]
    for k in bad:
        print(f"{k}: {got.get(k, {}).get('sha256')} != recorded {want[k]}")
    print("all equal" if not bad else f"{len(bad)} of {len(want)} differ")
    return 1 if bad else 0

if __name__ == "__main__":
    sys.exit(main())

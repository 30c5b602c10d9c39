"""Markdown tables from a GPU call's output folder (what benchmarks/gpu_round3.sh wrote under $OUT).

    python benchmarks/gpu_summary.py DIR          # DIR: the call's files (files_at)

Prints, for what DIR holds: the card and Warp version (env.txt), the throughput rows of every
throughput*.json (label, case, particles, ms per step, particle-steps/s, simulated s per wall s,
list builds and fallback steps), the stage tables side by side per case, the bridge runs
(b22_run_*/*.json: wall time, steps, particles, fates), and the batch, raft, scaling and
cold-start JSONs as key lists. Reads only; the numbers are the files' own.
"""

from __future__ import annotations

import collections
import glob
import json
import os
import sys


def _rows(path):
    """Rows of a throughput JSON file: a list, or one JSON object per line."""
    with open(path) as f:
        text = f.read().strip()
    if not text:
        return []
    if text[0] == "[":
        return json.loads(text)
    return [json.loads(line) for line in text.splitlines() if line.strip().startswith("{")]


def throughput(paths):
    rows = [r for p in paths for r in _rows(p)]
    if not rows:
        return
    print("| label | case | particles | steps / flow s | ms per step | particle-steps/s | sim s per wall s | builds | fallback steps |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        span = f"{r['flow_s']} s" if r.get("flow_s") else str(r.get("steps"))
        case = r.get("case") + (" " + " ".join(r["set"]) if r.get("set") else "")
        print(f"| {r.get('label')} | {case} | {r.get('particles'):,} | {span} | {r.get('ms_per_step', 0):.3f} | "
              f"{r.get('particle_steps_per_s', 0):.3g} | {r.get('sim_s_per_wall_s', 0):.3g} | {r.get('neighbor_builds')} | "
              f"{r.get('neighbor_fallback_steps')} |")
    by_case = collections.defaultdict(list)
    for r in rows:
        if r.get("stage_ms"):
            by_case[(r["case"], r.get("particles"))].append(r)
    for (case, n), rs in by_case.items():
        labels = [r["label"] + (" " + " ".join(r["set"]) if r.get("set") else "") for r in rs]
        stages = list(dict.fromkeys(s for r in rs for s in r["stage_ms"]))
        print(f"\nStages of {case} ({n:,} particles), ms per step:\n")
        print("| stage | " + " | ".join(labels) + " |")
        print("|---|" + "---|" * len(rs))
        for s in stages:
            print(f"| {s} | " + " | ".join(f"{r['stage_ms'][s]:.3f}" if s in r["stage_ms"] else "-" for r in rs) + " |")
        print("| sum | " + " | ".join(f"{sum(r['stage_ms'].values()):.3f}" for r in rs) + " |")


def bridge_runs(paths):
    if not paths:
        return
    print("\n| run | wall s | sim s | steps | particles start / end | fates (passed, held, upstream, road) | stopped |")
    print("|---|---|---|---|---|---|---|")
    for p in paths:
        with open(p) as f:
            r = json.load(f)
        fates = collections.Counter(r.get("fates") or [])
        text = ", ".join(f"{k} {v}" for k, v in sorted(fates.items()))
        print(f"| {os.path.basename(os.path.dirname(p))} | {r['wall_s']:.1f} | {r['duration_s']:.3g} | {r['steps']} | "
              f"{r['particles_initial']:,} / {r['particles_final']:,} | {text} | {r.get('stopped')} |")


def keys(path):
    with open(path) as f:
        r = json.load(f)
    print(f"\n{os.path.basename(path)}:")
    for k, v in (r.items() if isinstance(r, dict) else enumerate(r)):
        text = json.dumps(v)
        print(f"  {k}: {text if len(text) < 300 else text[:300] + ' ...'}")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    top = argv[0] if argv else "out/gpu"
    env = os.path.join(top, "env.txt")
    if os.path.exists(env):
        print(open(env).read().strip(), "\n")
    runs = os.path.join(top, "runs.txt")
    if os.path.exists(runs):
        print(open(runs).read().strip(), "\n")
    throughput(sorted(glob.glob(os.path.join(top, "**", "*throughput*.json"), recursive=True)))
    bridge_runs(sorted(glob.glob(os.path.join(top, "b22_run_*", "*.json"))))
    for pattern in ("batch_*.json", "raft.json", "bridge_scaling.json", "cold_start.json", "peer_gpu.json"):
        for p in sorted(glob.glob(os.path.join(top, pattern))):
            keys(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())

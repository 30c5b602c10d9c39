#!/usr/bin/env bash
# Throughput of two versions of the package on one GPU in one session (issue 18's acceptance):
# the 1M dam-break block from rest (100 steps) and in flow (0.15 s), and the bridge case's stage
# table (200 steps), for the package in $BEFORE (an older checkout's root, run with its own
# benchmarks/throughput.py) and for this checkout. Rows go to $OUT/throughput.json, labelled.
#   BEFORE=.before OUT=out/gpu bash benchmarks/gpu_before_after.sh
#   VERSIONS="before=.before after=.after18 head=$PWD" OUT=out/gpu bash benchmarks/gpu_before_after.sh
set -u
OUT=${OUT:-out/gpu}
mkdir -p "$OUT"
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; python3 -c "import warp; print('warp', warp.config.version)"; date -u; } >> "$OUT/env.txt" 2>&1
run() {  # label root args...
  local label=$1 root=$2; shift 2
  PYTHONPATH=$root:${PYTHONPATH:-} timeout ${T_RUN:-170} python3 "$root/benchmarks/throughput.py" --device cuda --label "$label" --json "$OUT/throughput.json" "$@" >> "$OUT/throughput_$label.log" 2>&1
  echo "$label $* rc=$?" >> "$OUT/runs.txt"
}
# VERSIONS: label=root pairs (default: before=$BEFORE after=this checkout). The versions take turns at
# each measurement, so that a call cut short still holds before-and-after pairs of what it measured.
for what in "--particles 1000000 --steps 100 --stages" "--particles 1000000 --flow 0.15" "--case bridge --steps 200 --stages"; do
  for pair in ${VERSIONS:-before=${BEFORE:-.before} after=$PWD}; do
    part=${pair%%=*}
    root=${pair#*=}
    run "$part" "$root" $what
  done
done
cat "$OUT/runs.txt"
grep -h '^{' "$OUT"/throughput_*.log 2>/dev/null | python3 -c "import sys,json; [print(r.get('label'), r.get('case'), r.get('particles'), round(r.get('ms_per_step', 0), 3), '%.4g' % r.get('particle_steps_per_s', 0)) for r in map(json.loads, sys.stdin)]"

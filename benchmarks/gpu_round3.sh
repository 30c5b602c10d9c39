#!/usr/bin/env bash
# GPU measurements of issues 18, 21 and 22 on one machine, in phases that each fit one device call
# (logs and JSON under $OUT; run from the project root with Warp on PYTHONPATH):
#   PHASE=a18   issue 18: throughput before (.before) and after (.after18) the term refactor
#   PHASE=b22   issue 22: the bridge before this round (.before22) and now: stage table, 10 s runs
#   PHASE=tests the CUDA variants of the test suite, the CPU/CUDA agreement record, cold start
#   PHASE=ens   issue 21: members one after another against worker processes on one GPU
#   PHASE=batch issue 21: MEMBERS (32) members of CASE (bridge) batched against ALONE (1) of them alone (run first), DURATION (10) s;
#               the batch stops after BATCH_WALL (400) s and records how far it got
#   PHASE=sweep issue 21: the worked sweep, SEEDS (16) seeds at each of CLEARANCES (1.6,1.7,1.9; above the depth 1.5), batched (--batch auto)
#   PHASE=raft  issue 22: 2,000 logs against 28 big ones, one address a body (R = 1) against the partial sums
#   PHASE=peer  issue 22: PySPH's OpenCL backend against warpmps at the block's sizes (carry .peer too)
# PHASE may list several phases (run in that order, each appending to $OUT/runs.txt).
# Each command has its own timeout, so that a phase cut short keeps what it measured.
set -u
OUT=${OUT:-out/gpu}
mkdir -p "$OUT"
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; python3 -c "import warp; print('warp', warp.config.version)"; date -u; } >> "$OUT/env.txt" 2>&1
for phase in ${PHASE:-a18}; do  # PHASE may name several, run in turn: PHASE="a18 b22"
echo "phase $phase $(date -u +%T)" >> "$OUT/runs.txt"
case $phase in
  a18)
    VERSIONS="before=.before after=.after18" T_RUN=${T_RUN:-120} OUT=$OUT/a18 bash benchmarks/gpu_before_after.sh > "$OUT/a18.log" 2>&1
    ;;
  b22)
    # the two versions take turns (stage tables first, then the 10 s runs), so a call cut short keeps pairs
    for pair in before22=.before22 head=$PWD; do
      label=${pair%%=*}; root=${pair#*=}
      PYTHONPATH=$root:${PYTHONPATH:-} timeout 100 python3 "$root/benchmarks/throughput.py" --device cuda --case bridge --steps 200 --stages \
        --label "$label" --json "$OUT/b22_throughput.json" >> "$OUT/b22_$label.log" 2>&1
      echo "$label stages rc=$?" >> "$OUT/runs.txt"
    done
    for pair in before22=.before22 head=$PWD; do
      label=${pair%%=*}; root=${pair#*=}
      PYTHONPATH=$root:${PYTHONPATH:-} timeout 150 python3 "$root/benchmarks/bridge_run.py" --device cuda --duration ${T_BRIDGE:-10} \
        --out "$OUT/b22_run_$label" >> "$OUT/b22_$label.log" 2>&1
      echo "$label bridge_run rc=$?" >> "$OUT/runs.txt"
    done
    # time to solution: the same 10 s at courant_sound 0.4 (half the steps; docs/stability.md "How large a step")
    timeout 150 python3 benchmarks/bridge_run.py --device cuda --duration ${T_BRIDGE:-10} --set courant_sound=0.4 \
      --out "$OUT/b22_run_head_c04" >> "$OUT/b22_head_c04.log" 2>&1
    echo "head bridge_run courant_sound=0.4 rc=$?" >> "$OUT/runs.txt"
    # the interval-averaged deck force's stage (sum_deck_force) against the rest of the step
    timeout 100 python3 benchmarks/throughput.py --device cuda --case bridge --steps 200 --stages --set deck_force_average=interval \
      --label head_force_interval --json "$OUT/b22_throughput.json" >> "$OUT/b22_head.log" 2>&1
    echo "head force_interval stages rc=$?" >> "$OUT/runs.txt"
    ;;
  tests)
    timeout 240 python3 -m pytest -q -k cuda tests > "$OUT/pytest_cuda.log" 2>&1; echo "pytest rc=$?" >> "$OUT/runs.txt"
    timeout 120 python3 benchmarks/agreement.py --device cuda --out "$OUT/agreement_cuda.npz" > "$OUT/agreement.log" 2>&1; echo "agreement rc=$?" >> "$OUT/runs.txt"
    timeout 200 python3 benchmarks/cold_start.py --device cuda --case bridge --json "$OUT/cold_start.json" > "$OUT/cold_start.log" 2>&1
    echo "cold_start rc=$?" >> "$OUT/runs.txt"
    ;;
  scaling)
    timeout ${T_SCALING:-560} python3 benchmarks/bridge_scaling.py --device cuda --json "$OUT/bridge_scaling.json" > "$OUT/bridge_scaling.log" 2>&1
    echo "scaling rc=$?" >> "$OUT/runs.txt"
    ;;
  peer)
    { bash .peer/install.sh && . /tmp/peer_site/env.sh; } > "$OUT/peer_install.log" 2>&1; echo "peer install rc=$?" >> "$OUT/runs.txt"
    ls /etc/OpenCL/vendors/ >> "$OUT/peer_install.log" 2>&1
    timeout 500 python3 benchmarks/peer_pysph.py --engine both --backend opencl --device cuda --pysph-python python3 \
      --fluid 250000 1000000 --steps 200 --json "$OUT/peer_gpu.json" > "$OUT/peer_gpu.log" 2>&1
    echo "peer rc=$?" >> "$OUT/runs.txt"
    ;;
  batch)
    timeout ${T_BATCH:-560} python3 benchmarks/batch_gpu.py --case ${CASE:-bridge} --members ${MEMBERS:-32} --duration ${DURATION:-10} \
      --alone ${ALONE:-1} --alone-first --max-wall ${BATCH_WALL:-400} --json "$OUT/batch_${MEMBERS:-32}.json" > "$OUT/batch_${MEMBERS:-32}.log" 2>&1
    echo "batch rc=$?" >> "$OUT/runs.txt"
    ;;
  sweep)
    timeout ${T_SWEEP:-580} python3 -m warpmps sweep bridge --seeds ${SEEDS:-16} --set deck_clearance=${CLEARANCES:-1.6,1.7,1.9} --set jitter_yaw=10 \
      --duration ${DURATION:-10} --out "$OUT/sweep" --device cuda --scheduler serial --batch auto --plot > "$OUT/sweep.log" 2>&1
    echo "sweep rc=$?" >> "$OUT/runs.txt"
    ;;
  raft)
    timeout ${T_RAFT:-560} python3 benchmarks/raft.py --device cuda --logs 2000 --compare 28 --replicas 1,auto --steps 100 \
      --json "$OUT/raft.json" > "$OUT/raft.log" 2>&1
    echo "raft rc=$?" >> "$OUT/runs.txt"
    ;;
  ens)
    timeout 560 python3 benchmarks/ensemble_gpu.py --case bridge --members 4 --duration 5 --workers 2,4 --out "$OUT/ens" > "$OUT/ens.log" 2>&1
    echo "ens rc=$?" >> "$OUT/runs.txt"
    ;;
esac
done
cat "$OUT/runs.txt" 2>/dev/null

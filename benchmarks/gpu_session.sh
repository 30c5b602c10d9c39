#!/usr/bin/env bash
# One GPU session in phases (each fits one 10-minute device call); results go under $OUT.
#   PHASE=agree   the CPU/CUDA agreement runs recorded for tests/test_solver.py (benchmarks/agreement.py)
#   PHASE=tests   the test suite's CUDA variants (pytest -k cuda)
#   PHASE=bridge  the bridge case, 10 s simulated (benchmarks/bridge_run.py)
#   PHASE=bench   throughput 0.25M-16M (benchmarks/throughput.py) and the finer dam-break runs
#   PHASE=compare throughput of this checkout against an older package in $BASELINE (PYTHONPATH), on
#                 the dam-break block ($SIZES) and the bridge case, with stage breakdowns, in one file
#   PHASE=one     what one call can hold, most important first: throughput at 1M and the bridge
#                 10 s run (this checkout), the agreement recording, the CUDA tests of the solver and physics, then the
#                 baseline ($BASELINE), every-step-list and no-list throughput, and the bridge's
#                 stage breakdown
#   PHASE=two     the second call after PHASE=one: the agreement recording, throughput at 0.25M, 4M
#                 and 16M, and the CUDA tests of the other test files
#   PHASE=final   one call on the finished code: every CUDA test, the bridge 10 s run, throughput at
#                 1M (100 steps from rest and 0.15 s of flow), the hydrostatic CI case's probes and the
#                 dam break at a/d0 = 40
#   PHASE=hydro   the hydrostatic case over resolutions ($HYDRO_D0) and sound Courant numbers ($HYDRO_CS):
#                 how much its probes depend on the round-off path
# Run from the project root with warp importable.
set -u
OUT=${OUT:-out/gpu}
PHASE=${PHASE:-tests}
mkdir -p "$OUT"
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; python3 -c "import warp; print('warp', warp.config.version)"; date -u; } >> "$OUT/env.txt" 2>&1
case "$PHASE" in
agree)
  timeout ${T_AGREE:-120} python3 benchmarks/agreement.py --device cuda --out "$OUT/agreement_cuda.npz" > "$OUT/agree.log" 2>&1
  tail -2 "$OUT/agree.log"
  ;;
tests)
  timeout ${T_TESTS:-420} python3 -m pytest -q -ra --durations=15 -k "cuda" ${TESTS:-tests} > "$OUT/pytest_cuda.log" 2>&1
  echo "rc=$?" >> "$OUT/pytest_cuda.log"
  tail -25 "$OUT/pytest_cuda.log"
  ;;
bridge)
  timeout ${T_BRIDGE:-540} python3 benchmarks/bridge_run.py --device cuda --duration ${DURATION:-10} --max-wall ${MAX_WALL:-480} --out "$OUT/bridge" > "$OUT/bridge.log" 2>&1
  echo "rc=$?" >> "$OUT/bridge.log"
  tail -8 "$OUT/bridge.log" | cut -c1-600
  ;;
bench)
  timeout ${T_BENCH:-300} python3 benchmarks/throughput.py --device cuda --particles ${SIZES:-250000 1000000 4000000 16000000} --steps 100 --stages --cell-fraction ${CELL_FRACTIONS:-1.0 0.5} --json "$OUT/throughput.json" > "$OUT/throughput.log" 2>&1
  tail -4 "$OUT/throughput.log" | cut -c1-300
  timeout ${T_VAL:-200} python3 benchmarks/validation_runs.py --device cuda --dam-break 20 40 80 --out "$OUT/val" > "$OUT/val.log" 2>&1
  tail -3 "$OUT/val.log" | cut -c1-400
  ;;
compare)
  for frac in ${CELL_FRACTIONS:-1.0 0.5}; do
    [ -n "${BASELINE:-}" ] && PYTHONPATH=$BASELINE:${PYTHONPATH:-} timeout ${T_BENCH:-200} python3 benchmarks/throughput.py --device cuda --label baseline --particles ${SIZES:-1000000} --steps 100 --stages --cell-fraction $frac --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
    timeout ${T_BENCH:-200} python3 benchmarks/throughput.py --device cuda --label new --particles ${SIZES:-1000000} --steps 100 --stages --cell-fraction $frac --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
    timeout ${T_BENCH:-200} python3 benchmarks/throughput.py --device cuda --label new_nolist --set neighbor_list_size=0 --particles ${SIZES:-1000000} --steps 100 --stages --cell-fraction $frac --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
    [ -n "${BASELINE:-}" ] && PYTHONPATH=$BASELINE:${PYTHONPATH:-} timeout ${T_BENCH:-200} python3 benchmarks/throughput.py --device cuda --label baseline --case bridge --steps 200 --stages --cell-fraction $frac --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
    timeout ${T_BENCH:-200} python3 benchmarks/throughput.py --device cuda --label new --case bridge --steps 200 --stages --cell-fraction $frac --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
  done
  grep '^{' "$OUT/throughput.log" | python3 -c "import sys,json; [print(r['label'], r['case'], r['particles'], r['cell_fraction'], round(r['ms_per_step'],3), '%.3g' % r['particle_steps_per_s']) for r in map(json.loads, sys.stdin)]"
  ;;
one)
  tp() { timeout "$1" python3 benchmarks/throughput.py --device cuda --steps 100 --stages --json "$OUT/throughput.json" "${@:2}" >> "$OUT/throughput.log" 2>&1; }
  tp 120 --label new --particles 1000000
  timeout ${T_BRIDGE:-130} python3 benchmarks/bridge_run.py --device cuda --duration 10 --max-wall ${MAX_WALL:-100} --print-every 40 --out "$OUT/bridge" > "$OUT/bridge.log" 2>&1
  tail -3 "$OUT/bridge.log" | cut -c1-400
  timeout ${T_AGREE:-60} python3 benchmarks/agreement.py --device cuda --out "$OUT/agreement_cuda.npz" > "$OUT/agree.log" 2>&1
  tail -1 "$OUT/agree.log"
  timeout ${T_TESTS:-200} python3 -m pytest -q -ra -x -k cuda tests/test_solver.py tests/test_physics.py > "$OUT/pytest_cuda.log" 2>&1
  tail -4 "$OUT/pytest_cuda.log"
  [ -n "${BASELINE:-}" ] && PYTHONPATH=$BASELINE:${PYTHONPATH:-} tp 100 --label baseline --particles 1000000
  tp 60 --label new_every_step --set neighbor_rebuild=every_step --particles 1000000
  tp 60 --label new_nolist --set neighbor_list_size=0 --particles 1000000
  tp 60 --label new --case bridge --steps 200
  grep '^{' "$OUT/throughput.log" | python3 -c "import sys,json; [print(r['label'], r['case'], r['particles'], round(r['ms_per_step'],3), '%.3g' % r['particle_steps_per_s']) for r in map(json.loads, sys.stdin)]"
  ;;
two)
  timeout ${T_AGREE:-120} python3 benchmarks/agreement.py --device cuda --out "$OUT/agreement_cuda.npz" > "$OUT/agree.log" 2>&1
  tail -2 "$OUT/agree.log"
  timeout ${T_BENCH:-240} python3 benchmarks/throughput.py --device cuda --label new --particles ${SIZES:-250000 4000000 16000000} --steps 100 --stages --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
  grep '^{' "$OUT/throughput.log" | python3 -c "import sys,json; [print(r['label'], r['case'], r['particles'], round(r['ms_per_step'],3), '%.3g' % r['particle_steps_per_s']) for r in map(json.loads, sys.stdin)]"
  timeout ${T_TESTS:-200} python3 -m pytest -q -ra -k cuda --ignore=tests/test_solver.py --ignore=tests/test_physics.py tests > "$OUT/pytest_cuda_rest.log" 2>&1
  tail -4 "$OUT/pytest_cuda_rest.log"
  ;;
final)
  timeout ${T_TESTS:-300} python3 -m pytest -q -ra --durations=10 -k cuda tests > "$OUT/pytest_cuda.log" 2>&1
  echo "rc=$?" >> "$OUT/pytest_cuda.log"
  tail -6 "$OUT/pytest_cuda.log"
  timeout ${T_BRIDGE:-130} python3 benchmarks/bridge_run.py --device cuda --duration 10 --max-wall ${MAX_WALL:-100} --print-every 40 --out "$OUT/bridge" > "$OUT/bridge.log" 2>&1
  tail -3 "$OUT/bridge.log" | cut -c1-400
  timeout 60 python3 benchmarks/throughput.py --device cuda --label final --particles 1000000 --steps 100 --stages --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
  timeout 60 python3 benchmarks/throughput.py --device cuda --label final_flow --particles 1000000 --flow 0.15 --json "$OUT/throughput.json" >> "$OUT/throughput.log" 2>&1
  grep '^{' "$OUT/throughput.log" | python3 -c "import sys,json; [print(r['label'], r['case'], r['particles'], round(r['ms_per_step'],3), '%.3g' % r['particle_steps_per_s']) for r in map(json.loads, sys.stdin)]"
  if [ "${VAL:-1}" = 1 ]; then  # VAL=0 leaves the validation runs out when device time is short
    timeout 90 python3 benchmarks/validation_runs.py --device cuda --hydrostatic 0.02 --out "$OUT/val" > "$OUT/val.log" 2>&1
    timeout ${T_VAL:-150} python3 benchmarks/validation_runs.py --device cuda --dam-break 40 --out "$OUT/val" >> "$OUT/val.log" 2>&1
    tail -4 "$OUT/val.log" | cut -c1-400
  fi
  ;;
hydro)
  for d0 in ${HYDRO_D0:-0.025 0.02 0.0167 0.0125}; do for cs in ${HYDRO_CS:-0.19 0.2 0.21}; do
    timeout ${T_HYDRO:-120} python3 benchmarks/validation_runs.py --device cuda --hydrostatic $d0 --set courant_sound=$cs ${HYDRO_SET:-} --out "$OUT/val" > /dev/null 2>> "$OUT/val.err"
  done; done
  python3 -c "import json; [print(r['d0'], r.get('courant_sound'), r.get('rel'), r.get('max_speed_last_0.4s'), r['wall_s']) for r in map(json.loads, open('$OUT/val/runs.jsonl'))]"
  ;;
esac

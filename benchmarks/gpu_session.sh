#!/usr/bin/env bash
# One GPU session in phases (each fits one 10-minute device call); results go under $OUT.
#   PHASE=agree   the CPU/CUDA agreement runs recorded for tests/test_solver.py (benchmarks/agreement.py)
#   PHASE=tests   the test suite's CUDA variants (pytest -k cuda)
#   PHASE=bridge  the bridge case, 10 s simulated (benchmarks/bridge_run.py)
#   PHASE=bench   throughput 0.25M-16M (benchmarks/throughput.py) and the finer dam-break runs
# Run from the project root with warp importable.
set -u
OUT=${OUT:-out/gpu}
PHASE=${PHASE:-tests}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader > "$OUT/card.txt" 2>&1
python3 -c "import warp; print(warp.config.version)" > "$OUT/warp_version.txt" 2>&1
date -u > "$OUT/date_$PHASE.txt"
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
esac

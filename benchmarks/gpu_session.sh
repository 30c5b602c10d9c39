#!/usr/bin/env bash
# One GPU session: the test suite on CUDA, validation runs at finer resolutions, throughput.
# Run from the project root with warp importable; results go under $OUT (default ./out/gpu).
set -u
OUT=${OUT:-out/gpu}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader > "$OUT/card.txt" 2>&1
python3 -c "import warp; print(warp.config.version)" > "$OUT/warp_version.txt" 2>&1
date -u > "$OUT/date.txt"
timeout ${T_TESTS:-240} python3 -m pytest -q -ra tests/test_solver.py tests/test_kernels.py tests/test_rigid_kernels.py tests/test_bodies.py -k "cuda" > "$OUT/pytest_cuda.log" 2>&1
echo "rc=$?" >> "$OUT/pytest_cuda.log"
tail -3 "$OUT/pytest_cuda.log"
timeout ${T_BENCH:-120} python3 benchmarks/throughput.py --device cuda --particles 250000 1000000 --steps 100 --stages --json "$OUT/throughput.json" > "$OUT/throughput.log" 2>&1
tail -2 "$OUT/throughput.log"
timeout ${T_VAL:-200} python3 benchmarks/validation_runs.py --device cuda --dam-break 20 40 80 --out "$OUT/val" > "$OUT/val.log" 2>&1
tail -3 "$OUT/val.log" | cut -c1-400
if [ "${HYDRO:-0}" = 1 ]; then
for g in standard symmetric conservative; do for re in 2.1 3.1; do for tau in 0.02 0.005; do
  timeout 60 python3 benchmarks/validation_runs.py --device cuda --hydrostatic 0.02 --set pressure_gradient=$g --set re_ratio=$re \
    --set damping_tau=$tau --set length=0.3 --set width=0.3 --set artificial_viscosity=0.1 --out "$OUT/val" >> "$OUT/hydro.log" 2>&1
done; done; done
fi
grep -c -s '"case": "hydrostatic"' "$OUT/val/runs.jsonl"

#!/usr/bin/env bash
# CPU measurements for issue 16 (2-core development machine, nothing else running)
cd /tmp/meas && . /work/main/.venv/bin/activate
t() { local s=$(date +%s.%N); "$@" > "log_$1_$2.txt" 2>&1; local e=$(date +%s.%N); echo "$* : $(echo "$e - $s" | bc) s"; }
lscpu | grep -E "Model name|^CPU\(s\)" > machine.txt; nproc >> machine.txt; python -c "import warp; print('warp', warp.config.version)" >> machine.txt 2>/dev/null
{ s=$(date +%s.%N); warpmps --help > /dev/null; e=$(date +%s.%N); echo "warpmps --help : $(echo "$e - $s" | bc) s"; }
{ s=$(date +%s.%N); warpmps cases dam_break > /dev/null; e=$(date +%s.%N); echo "warpmps cases dam_break : $(echo "$e - $s" | bc) s"; }
rm -rf cold_cache; export WARP_CACHE_PATH=/tmp/meas/cold_cache
{ s=$(date +%s.%N); warpmps run --out cold > log_cold.txt 2>&1; e=$(date +%s.%N); echo "warpmps run (cold kernel cache) : $(echo "$e - $s" | bc) s"; }
{ s=$(date +%s.%N); warpmps run --out warm > log_warm.txt 2>&1; e=$(date +%s.%N); echo "warpmps run (warm cache) : $(echo "$e - $s" | bc) s"; }
unset WARP_CACHE_PATH
{ s=$(date +%s.%N); warpmps run --out warm2 --quiet > log_warm2.txt 2>&1; e=$(date +%s.%N); echo "warpmps run --quiet (warm cache) : $(echo "$e - $s" | bc) s"; }
{ s=$(date +%s.%N); warpmps run bridge_small --out bs > log_bs.txt 2>&1; e=$(date +%s.%N); echo "warpmps run bridge_small : $(echo "$e - $s" | bc) s"; }
{ s=$(date +%s.%N); warpmps run dam_break --out db > log_db.txt 2>&1; e=$(date +%s.%N); echo "warpmps run dam_break : $(echo "$e - $s" | bc) s"; }
{ s=$(date +%s.%N); python -c "import warpmps; s=warpmps.Simulation('floating_log', device='cpu'); s.run(); print(s.series_array('submerged_fraction')[-1], s.wall_time)" > log_fl.txt 2>&1; e=$(date +%s.%N); echo "floating_log sim.run() (2.5 s) : $(echo "$e - $s" | bc) s"; }
cd /work/main && python -m pytest -q tests/test_readme.py -p no:cacheprovider --durations=0 > /tmp/meas/log_readme.txt 2>&1; grep "call" /tmp/meas/log_readme.txt

#!/bin/bash
# Env-throughput table of every task (parallel compile warm-up, then timed) and the CLIP rows.
#   DEADLINE=560 bash bench/gpu_suite_env_clip.sh
T0=$(date +%s)
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"
: "${DEADLINE:?set DEADLINE (seconds)}"
el() { echo $(( $(date +%s) - T0 )); }
left() { echo $(( DEADLINE - $(el) )); }
pack() { tar czf "$OUT/resultsB.tgz" results logs 2>/dev/null; }
mkdir -p logs results
source bench/gpu_env.sh > logs/setupB.log 2>&1
export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
echo "setup done at $(el) s"; nvidia-smi --query-gpu=name --format=csv,noheader
for t in push_cube stack_cube peg_insertion open_drawer anymal_reach; do
  XLA_PYTHON_CLIENT_PREALLOCATE=false timeout 240 python bench/env_throughput.py --compile-only \
    --tasks $t --out results/warm_env_$t > logs/warm_env_$t.log 2>&1 &
done
wait; echo "env warm-up done at $(el) s"; tail -3 logs/warm_env_*.log; pack
timeout $(( $(left) - 120 )) python bench/env_throughput.py --out results/env_all > logs/env_all.log 2>&1
echo "rc=$? env_all done at $(el) s"; tail -25 logs/env_all.log; pack
B=$(( $(left) - 30 ))
if [ "$B" -gt 60 ]; then
  timeout $(( $(left) - 5 )) python bench/clip_throughput.py --time-budget $B \
    --out results/clip_all > logs/clip_all.log 2>&1
  echo "rc=$? clip done at $(el) s"; tail -40 logs/clip_all.log
fi
pack; echo "end at $(el) s"

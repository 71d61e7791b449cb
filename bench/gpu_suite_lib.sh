# Shared by bench/gpu_suite.sh and bench/gpu_suite_env_clip.sh (source it; PACK names the
# archive under $OUT): the deadline clock, result packing, host setup and the renderer cells.
T0=$(date +%s)
OUT=${OUT:-gpu_out}; mkdir -p "$OUT"
: "${DEADLINE:?set DEADLINE (seconds)}"
el() { echo $(( $(date +%s) - T0 )); }
left() { echo $(( DEADLINE - $(el) )); }
pack() { tar czf "$OUT/${PACK:?}" results logs 2>/dev/null; }
mkdir -p logs results
source bench/gpu_env.sh > "logs/setup_${PACK%.tgz}.log" 2>&1
export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
W="env XLA_PYTHON_CLIENT_PREALLOCATE=false"  # warm-ups share the card
# the renderer cells README still lacks (128/64 px x 256/4096 envs, every scene)
RENDER_CELLS=(--full-grid --resolutions 128 64 --envs 256 4096 --no-extra)
warm_render() {  # warm_render TIMEOUT_S: one background compile-only process per scene
  for s in push_cube stack_cube peg_insertion open_drawer anymal_reach primitives; do
    $W nice -n 10 timeout "$1" python bench/render_throughput.py --compile-only --scenes $s \
      "${RENDER_CELLS[@]}" --out results/warm_render_$s > logs/warm_render_$s.log 2>&1 &
  done
}

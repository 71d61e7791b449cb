#!/bin/bash
# All remaining GPU benchmark rows in one ~10-minute run on a bare GPU host: compile warm-ups in
# parallel (stage 1, one process per scene / task / variant into JAX_COMPILATION_CACHE_DIR),
# then the timed runs alone on the card (stage 2), packing results/ and logs/ into
# $OUT/results.tgz every 30 s. Knobs: DEADLINE (s, required), NOPPO / NOORACLE / NOENV=1 drop
# parts, STAGE2 (s left when stage 2 starts regardless). Example:
#   DEADLINE=570 bash bench/gpu_suite.sh
PACK=results.tgz
export PUSH_VARIANTS="base;sim_dt=0.016666666666666666,solver_iterations=6;sim_dt=0.016666666666666666;sim_dt=0.016666666666666666,solver_iterations=8;sim_dt=0.0125"
source bench/gpu_suite_lib.sh
cat logs/setup_results.log
echo "setup done at $(el) s"

# ---- stage 1: warm-ups in parallel (no preallocation, so they share the card) ----
P_PPO=0
if [ -z "$NOPPO" ]; then
$W timeout $(( $(left) - 20 )) python bench/train_throughput.py --rows zero25 \
  --skip-oracle --out results/warm_ppo > logs/warm_ppo.log 2>&1 &
P_PPO=$!
$W timeout $(( $(left) - 20 )) python bench/train_throughput.py --rows dense \
  --skip-oracle --out results/warm_ppo_dense > logs/warm_ppo_dense.log 2>&1 &
fi
GROUPS_="dense dense+oracle"; [ -n "$NOORACLE" ] && GROUPS_=""
for g in $GROUPS_; do
  $W timeout $(( $(left) - 15 )) python bench/train_throughput.py --skip-throughput \
    --oracle-groups "$g" --out results/train > "logs/oracle_$g.log" 2>&1 &
done
warm_render 300
[ -z "$NOENV" ] && $W nice -n 10 timeout 300 python bench/env_throughput.py --compile-only --tasks push_cube --envs 4096 \
  --variants "$PUSH_VARIANTS" --out results/warm_env_push > logs/warm_env_push.log 2>&1 &
VS_=("" "sim_dt=0.016666666666666666,solver_iterations=6" "sim_dt=0.016666666666666666,solver_iterations=8"); [ -n "$NOENV" ] && VS_=()
for v in "${VS_[@]}"; do
  $W nice -n 5 timeout 400 python bench/oracle_success.py --tasks push_cube --set "$v" \
    --out "results/oracle_push_${v:-base}" > "logs/oracle_push_${v:-base}.log" 2>&1 &
done
sleep 5; nvidia-smi --query-gpu=memory.used --format=csv,noheader
# wait for the PPO warm-up (the longest compile), packing every 30 s
while [ "$P_PPO" != 0 ] && kill -0 $P_PPO 2>/dev/null && [ "$(left)" -gt ${STAGE2:-290} ]; do sleep 30; pack; echo "t=$(el) s"; nvidia-smi --query-gpu=memory.used,utilization.gpu --format=csv,noheader; done
[ "$P_PPO" != 0 ] && { echo "ppo warm done at $(el) s"; tail -n 5 logs/warm_ppo.log; }
# the timed runs want the card alone: wait for the remaining warm-ups (bounded)
while [ -n "$(jobs -rp)" ] && [ "$(left)" -gt ${STAGE2:-290} ]; do sleep 10; done
echo "stage 1 done at $(el) s; still running: $(jobs -rp | wc -l)"
pack

# ---- stage 2: timed runs, in priority order ----
step() {  # step NAME MIN_SECONDS CMD...
  local name=$1 need=$2; shift 2
  if [ "$(left)" -lt "$need" ]; then echo "skip $name (left $(left) s)"; return; fi
  echo "== $name at $(el) s"
  timeout $(( $(left) - 5 )) "$@" > "logs/$name.log" 2>&1; echo "rc=$? $name done at $(el) s"
  tail -n 15 "logs/$name.log"; pack
}
step render_cells 60 python bench/render_throughput.py "${RENDER_CELLS[@]}" --time-budget 120 \
  --out results/render_cells
[ -z "$NOPPO" ] && step ppo_timed 90 python bench/train_throughput.py --rows dense,zero25 --skip-oracle \
  --out results/train
[ -z "$NOENV" ] && step env_push 30 python bench/env_throughput.py --tasks push_cube --envs 4096 \
  --variants "$PUSH_VARIANTS" --out results/env_push
[ -z "$NOPPO" ] && step ppo_zero25_noshadows 300 python bench/train_throughput.py --rows zero25 \
  --no-shadows --skip-oracle --out results/train_noshadows
CB="--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
[ -z "$NOENV" ] && step env_push_cbwhile 45 env XLA_FLAGS="$CB" python bench/env_throughput.py --tasks push_cube \
  --envs 4096 --skip-cpu --variants "base;sim_dt=0.016666666666666666,solver_iterations=6" \
  --out results/env_push_cbwhile
wait
# plot the oracle comparison from whatever finished
python bench/train_throughput.py --skip-throughput --oracle-groups "" --out results/train \
  > logs/oracle_plot.log 2>&1; tail -n 5 logs/oracle_plot.log
pack; echo "end at $(el) s"; ls -la "$OUT"

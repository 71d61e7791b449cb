#!/bin/bash
# Env-throughput table of every task (parallel compile warm-up, then timed) and the CLIP rows.
#   DEADLINE=560 bash bench/gpu_suite_env_clip.sh
# Knobs for a short run: RENDER=1 adds the renderer cells gpu_suite.sh times (128/64 px x
# 256/4096 envs, timed first); PUSHVAR="base;k=v,..." adds variants of task $VARTASK
# (default push_cube; e.g. VARTASK=peg_insertion PUSHVAR="base;sim_dt=0.01") at 4096 envs
# (timed before the table); NOCLIP=1 drops the CLIP rows; WARM (s, default 240) bounds each
# compile warm-up.
PACK=resultsB.tgz
source bench/gpu_suite_lib.sh
echo "setup done at $(el) s"; nvidia-smi --query-gpu=name --format=csv,noheader
[ -n "$RENDER" ] && warm_render ${WARM:-240}
[ -n "$PUSHVAR" ] && $W timeout ${WARM:-240} python bench/env_throughput.py --compile-only --tasks ${VARTASK:-push_cube} \
  --envs 4096 --variants "$PUSHVAR" --out results/warm_env_push > logs/warm_env_push.log 2>&1 &
for t in push_cube stack_cube peg_insertion open_drawer anymal_reach; do
  $W timeout ${WARM:-240} python bench/env_throughput.py --compile-only \
    --tasks $t --out results/warm_env_$t > logs/warm_env_$t.log 2>&1 &
done
wait; echo "warm-up done at $(el) s"; tail -n 3 logs/warm_*.log; pack
if [ -n "$RENDER" ]; then
  RB=$(( $(left) * 2 / 5 )); [ "$RB" -gt 170 ] && RB=170  # the rest is for the env rows
  timeout $RB python bench/render_throughput.py "${RENDER_CELLS[@]}" --time-budget $(( RB - 25 )) \
    --out results/render_cells > logs/render_cells.log 2>&1
  echo "rc=$? render_cells done at $(el) s"; tail -n 30 logs/render_cells.log; pack
fi
if [ -n "$PUSHVAR" ]; then
  timeout $(( $(left) / 4 )) python bench/env_throughput.py --tasks ${VARTASK:-push_cube} --envs 4096 \
    --variants "$PUSHVAR" --out results/env_push > logs/env_push.log 2>&1
  echo "rc=$? env_push done at $(el) s"; tail -n 10 logs/env_push.log; pack
fi
R=120; [ -n "$NOCLIP" ] && R=5  # time kept back for the CLIP rows
timeout $(( $(left) - R )) python bench/env_throughput.py --out results/env_all > logs/env_all.log 2>&1
echo "rc=$? env_all done at $(el) s"; tail -n 25 logs/env_all.log; pack
B=$(( $(left) - 30 ))
if [ "$B" -gt 60 ] && [ -z "$NOCLIP" ]; then
  timeout $(( $(left) - 5 )) python bench/clip_throughput.py --time-budget $B \
    --out results/clip_all > logs/clip_all.log 2>&1
  echo "rc=$? clip done at $(el) s"; tail -n 40 logs/clip_all.log
fi
pack; echo "end at $(el) s"

# One GPU call for the learning benchmark (bench/learning.py): the jobs of a plan file run as
# parallel processes on one card (compilation is CPU-bound and overlaps), each writing its
# finished runs at once; results and logs are packed into $OUT/learning.tgz every 30 s.
#   PLAN=bench/plans/diagnosis.txt DEADLINE=560 bash bench/gpu_learning.sh
# A plan line is "NAME ARGS..." (bench/learning.py arguments); '#' starts a comment.
# With one job the runs' timings are exclusive; with several they are marked shared.
PACK=learning.tgz
source bench/gpu_suite_lib.sh
: "${PLAN:?set PLAN to a plan file}"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
njobs=$(grep -cv '^\s*\(#\|$\)' "$PLAN")
shared=""; [ "$njobs" -gt 1 ] && shared="--shared-gpu"
while read -r name args; do
  case "$name" in ''|'#'*) continue;; esac
  # shellcheck disable=SC2086  # args is a list of flags
  timeout $(( $(left) - 20 )) python bench/learning.py $args $shared --out results/learning \
    > "logs/learning_$name.log" 2>&1 &
done < "$PLAN"
( while sleep 30; do pack; done ) & packer=$!
wait $(jobs -p | grep -v "^$packer$")
kill $packer 2>/dev/null
python bench/learning.py --summarize --out results/learning > logs/learning_summary.log 2>&1
pack
tail -n 3 logs/learning_*.log
cat results/learning/table.md 2>/dev/null
echo "elapsed $(el) s"

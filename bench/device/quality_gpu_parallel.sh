#!/usr/bin/env bash
# The quality bench (issue 14) as $1 parts at once on one GPU: one refinement batch of an
# object-size (2 methods x 16 attempts) is latency-bound (500 sequential mjx.steps), so parts
# running side by side fill the GPU and the host's cores. Part 0 starts alone and the others
# follow once it has finished its first object-size: by then its compiles are in JAX's
# persistent cache (/tmp/jaxcache), so the others load them instead of compiling the same
# programs side by side (four cold compiles at once took ~300 s). Each part allocates GPU memory
# as it needs it and gets 1/$1 of the cores (validation workers); the others as in
# quality_gpu.sh (resume from .devdata/records_partOFFSET.json, all stop at $BENCH_TIMEOUT s from
# the start). Records and logs come back as one archive, $OUT/quality_parts.tar.gz (a call
# returns at most 8 files), part 0's log beside it, and the compile cache as
# $OUT/jaxcache.tar.gz (carry it back as .devdata/jaxcache.tar.gz: prepare_objects.sh loads it).
# Usage on the device: bash bench/device/quality_gpu_parallel.sh PARTS [extra quality.py args]
# (later args win: e.g. --methods admm fixed_contact rho_inf rho_0 rho_1e2 rho_1e4 no_annealing
# no_init --attempts 4 for Table I/IV, with RECORDS=table so that its saved and resumed
# files, table_partK.json, do not mix with the quality run's records_partK.json).
# $BENCH picks the bench (default bench/quality.py; bench/type_aware.py takes the same split and
# records arguments) and $BENCH_ARGS its leading arguments (default "--methods admm
# fixed_contact --attempts 16"), e.g. paper Table III on the shared objects:
#   BENCH=bench/type_aware.py BENCH_ARGS="--attempts 16" RECORDS=type_aware ... 8
set -uo pipefail
parts=$1; shift
t0=$(date +%s)
source bench/device/prepare_objects.sh || exit 1
export XLA_PYTHON_CLIENT_PREALLOCATE=false
workers=$(( $(nproc) / parts )); [ "$workers" -ge 1 ] || workers=1
deadline=$(( t0 + ${BENCH_TIMEOUT:-560} ))
start_part() {
  local left=$(( deadline - $(date +%s) ))
  [ "$left" -gt 10 ] || return 0
  # shellcheck disable=SC2086  # BENCH_ARGS splits into its words
  timeout "$left" python3 -u "${BENCH:-bench/quality.py}" --data /tmp/data \
    ${BENCH_ARGS:---methods admm fixed_contact --attempts 16} --stride "$parts" --offset "$1" \
    --label "part$1" --save-records "$OUT/${RECORDS:-records}_part$1.json" \
    --resume ".devdata/${RECORDS:-records}_part$1.json" --set "validate.workers=$workers" "${@:2}" \
    > "$OUT/quality_part$1.log" 2>&1 &
}
start_part 0 "$@"
first=$!
while kill -0 "$first" 2>/dev/null && ! grep -qs "object-sizes, " "$OUT/quality_part0.log"; do
  sleep 2
done
echo "part 0's first object-size after $(( $(date +%s) - t0 )) s; starting the others"
for off in $(seq 1 $((parts - 1))); do start_part "$off" "$@"; done
wait
nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader
(cd "$OUT" && tar czf quality_parts.tar.gz "${RECORDS:-records}"_part*.json quality_part*.log \
  && cp quality_part0.log part0.log && rm -f "${RECORDS:-records}"_part*.json quality_part*.log)
tar czf "$OUT/jaxcache.tar.gz" -C /tmp/jaxcache . && du -h "$OUT/jaxcache.tar.gz"
echo "done after $(( $(date +%s) - t0 )) s"
exit 0

#!/usr/bin/env bash
# The quality bench (issue 14) on chosen objects only: one part per argument (comma-separated
# object names), the parts side by side on one GPU as in quality_gpu_parallel.sh (1/parts of
# the GPU memory and of the cores each), ADMM and fixed contact, 16 attempts; more config
# overrides in $SETS (e.g. SETS="objects.sizes=[0.17,0.2]"). Records and logs under
# $OUT (records_obj<i>.json, quality_obj<i>.log); each part stops at $BENCH_TIMEOUT s.
# Usage on the device: bash bench/device/quality_objects_gpu.sh OBJ,OBJ OBJ,OBJ ...
set -uo pipefail
source bench/device/prepare_objects.sh || exit 1
parts=$#
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $parts, 3))")
workers=$(( $(nproc) / parts )); [ "$workers" -ge 1 ] || workers=1
i=0
for objs in "$@"; do
  # shellcheck disable=SC2086
  timeout "${BENCH_TIMEOUT:-560}" python3 -u bench/quality.py --data /tmp/data \
    --methods admm fixed_contact --attempts 16 --objects "$objs" --label "obj$i" \
    --save-records "$OUT/records_obj$i.json" --set "validate.workers=$workers" ${SETS:-} \
    > "$OUT/quality_obj$i.log" 2>&1 &
  i=$((i + 1))
done
wait
nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader
exit 0

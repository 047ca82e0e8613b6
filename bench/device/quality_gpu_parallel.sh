#!/usr/bin/env bash
# The quality bench (issue 14) as $1 parts at once on one GPU: one refinement batch of an
# object-size (2 methods x 16 attempts) is latency-bound (500 sequential mjx.steps), so parts
# running side by side fill the GPU and the host's cores. Each part gets 1/$1 of the GPU memory
# and of the cores (validation workers), logs and records under $OUT; the others as in
# quality_gpu.sh (resume from .devdata/records_partOFFSET.json, stop at $BENCH_TIMEOUT s).
# Usage on the device: bash bench/device/quality_gpu_parallel.sh PARTS [extra quality.py args]
set -uo pipefail
parts=$1; shift
source bench/device/prepare_objects.sh || exit 1
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $parts, 3))")
workers=$(( $(nproc) / parts )); [ "$workers" -ge 1 ] || workers=1
for off in $(seq 0 $((parts - 1))); do
  timeout "${BENCH_TIMEOUT:-560}" python3 -u bench/quality.py --data /tmp/data \
    --methods admm fixed_contact --attempts 16 --stride "$parts" --offset "$off" \
    --label "part$off" --save-records "$OUT/records_part$off.json" \
    --resume ".devdata/records_part$off.json" --set "validate.workers=$workers" "$@" \
    > "$OUT/quality_part$off.log" 2>&1 &
done
wait
nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader
exit 0

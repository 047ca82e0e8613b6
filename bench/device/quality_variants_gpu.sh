#!/usr/bin/env bash
# A/B of whole settings on one GPU: bench/quality.py (admm and fixed_contact from the same
# initialisations, $ATTEMPTS attempts, 16 by default) once per argument "LABEL|KEY=VALUE ...",
# the parts side by side (1/parts of the GPU memory and of the cores each), on the shared
# objects of split $SPLIT (bench/splits.py; tuned by default: settings are chosen there).
# Records and logs under $OUT (records_<label>.json, quality_<label>.log); a part carried back
# as .devdata/records_<label>.json resumes. Each part stops at $BENCH_TIMEOUT s (540).
# Usage on the device: bash bench/device/quality_variants_gpu.sh "caps|" "boxes|scene.mjx_box_pairs=16"
set -uo pipefail
source bench/device/prepare_objects.sh || exit 1
python3 bench/splits.py --data /tmp/data --split "${SPLIT:-tuned}" --out /tmp/split.txt || exit 1
parts=$#
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $parts, 3))")
workers=$(( $(nproc) / parts )); [ "$workers" -ge 1 ] || workers=1
for v in "$@"; do
  label=${v%%|*}; sets=${v#*|}
  # shellcheck disable=SC2086
  timeout -s INT "${BENCH_TIMEOUT:-540}" python3 -u bench/quality.py --data /tmp/data \
    --methods admm fixed_contact --attempts "${ATTEMPTS:-16}" --label "$label" \
    --save-records "$OUT/records_$label.json" --resume ".devdata/records_$label.json" \
    --set run.objects=/tmp/split.txt "validate.workers=$workers" $sets \
    > "$OUT/quality_$label.log" 2>&1 &
done
wait
for v in "$@"; do tail -n 4 "$OUT/quality_${v%%|*}.log"; done
nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader
exit 0

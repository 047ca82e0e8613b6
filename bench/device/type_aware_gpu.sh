#!/usr/bin/env bash
# One device call of the type-aware bench (issue 19, paper Table III): every Shadow type on the
# shared objects, ADMM and fixed_contact from the same initialisations. Wheels from .whl,
# objects from .devdata/objects.tar.xz (see run_head.sh), split by --stride $1 --offset $2;
# records after every object-size (a cut-off part keeps what it finished; carried back as
# .devdata/type_aware_partOFFSET.json it is resumed). Merge the parts here with
#   python bench/type_aware.py --merge type_aware_part0.json type_aware_part1.json ...
# Usage on the device: bash bench/device/type_aware_gpu.sh STRIDE OFFSET [extra args]
# (or all parts in one call, side by side: BENCH=bench/type_aware.py BENCH_ARGS="--attempts 16"
# RECORDS=type_aware bash bench/device/quality_gpu_parallel.sh 8)
set -uo pipefail
stride=$1; off=$2; shift 2
source bench/device/prepare_objects.sh || exit 1
timeout "${BENCH_TIMEOUT:-560}" python3 -u bench/type_aware.py --data /tmp/data --attempts 16 \
  --stride "$stride" --offset "$off" --label "part$off" \
  --save-records "$OUT/type_aware_part$off.json" --resume ".devdata/type_aware_part$off.json" \
  "$@" 2>&1 | tee "$OUT/type_aware_part$off.log"
cp bench/results/type_aware.json "$OUT/type_aware_result_part$off.json" 2>/dev/null
exit 0

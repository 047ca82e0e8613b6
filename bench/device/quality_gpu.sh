#!/usr/bin/env bash
# One device call of the quality bench (issue 14): wheels from .whl, objects from
# .devdata/objects.tar.xz (the shared data, packed because ../shared does not travel), the run
# split by --stride $1 --offset $2, logs and records under $OUT; the bench is stopped at $BENCH_TIMEOUT s (560)
# (records are saved after every object-size, so a cut-off part keeps what it finished).
# A part cut off earlier is finished: with .devdata/records_partOFFSET.json (the records that came
# back, carried) only its missing object-sizes run. Compiles go to JAX's persistent cache in
# /tmp/jaxcache, which a warm machine keeps for the next call.
# Usage on the device: bash bench/device/quality_gpu.sh STRIDE OFFSET [extra quality.py args]
set -uo pipefail
stride=$1; off=$2; shift 2
source bench/device/prepare_objects.sh || exit 1
timeout "${BENCH_TIMEOUT:-560}" python3 -u bench/quality.py --data /tmp/data --methods admm fixed_contact --attempts 16 \
  --stride "$stride" --offset "$off" --label "part$off" --save-records "$OUT/records_part$off.json" \
  --resume ".devdata/records_part$off.json" \
  "$@" 2>&1 | tee "$OUT/quality_part$off.log"
cp bench/results/quality.json "$OUT/quality_part$off.json" 2>/dev/null
exit 0

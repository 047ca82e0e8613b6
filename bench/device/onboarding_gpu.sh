#!/usr/bin/env bash
# Issue 20's speed figures in one device call: bench/onboarding.py on the hands onboarded here
# (prepare_hands.sh), refined candidates/s at B = 4,096 of each against the built-in Allegro
# (compiled side by side, timed in turn), then the MJX step rate at $WORLDS worlds (default
# 4096; 0 skips it). Log and onboarding.json under $OUT. The LEAP GSR is a quality run:
#   RECORDS=leap bash bench/device/run_head.sh bash -c 'source bench/device/prepare_objects.sh &&
#     source bench/device/prepare_hands.sh && bash bench/device/quality_gpu_parallel.sh 8
#     --methods admm --attempts 8 --set run.hand=/tmp/onboard/leap_hand/leap_hand.yaml'
# Usage on the device: bash bench/device/onboarding_gpu.sh
set -uo pipefail
source bench/device/prepare_objects.sh || exit 1
source bench/device/prepare_hands.sh || exit 1
export XLA_PYTHON_CLIENT_PREALLOCATE=false   # the hands' children share the GPU
timeout "${BENCH_TIMEOUT:-540}" python3 -u bench/onboarding.py --data /tmp/data \
  --specs /tmp/onboard --refine-batch 4096 --worlds "${WORLDS:-4096}" > "$OUT/onboarding.log" 2>&1
cp bench/results/onboarding.json "$OUT/" 2>/dev/null
tail -40 "$OUT/onboarding.log"
exit 0

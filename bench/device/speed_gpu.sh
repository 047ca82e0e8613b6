#!/usr/bin/env bash
# Issue 16's speed figures in one device call, same commit: bench/throughput.py at the default
# collision (the exact broadphase of mjx_collision; with the 16-core CPU-MuJoCo baseline), then
# bench/admm.py with the broadphase off (every hand-piece pair, mjx.step itself) at the same B,
# figures under gpu.uncut.*. Logs and both result JSONs under $OUT; each bench is stopped at
# its share of $BENCH_TIMEOUT (s, 540). $THROUGHPUT_ARGS go to throughput.py (default
# "--batches 4096"), $ADMM_ARGS to admm.py (default "--batches 4096 --repeats 1"). SOLVER_AB=1
# adds the optimisation scene's solver-budget A/B (scene.opt_solver_iterations=10,
# scene.opt_ls_iterations=8, figures under gpu.ls8.*) at the same B, with the shares 45/25/25.
# Usage on the device: [SOLVER_AB=1] bash bench/device/speed_gpu.sh
set -uo pipefail
source bench/device/prepare_objects.sh || exit 1
total=${BENCH_TIMEOUT:-540}
share_tp=55; share_admm=40
[ -n "${SOLVER_AB:-}" ] && share_tp=45 && share_admm=25
timeout $((total * share_tp / 100)) python3 -u bench/throughput.py ${THROUGHPUT_ARGS:---batches 4096} \
  > "$OUT/throughput.log" 2>&1
cp bench/results/throughput.json "$OUT/" 2>/dev/null
timeout $((total * share_admm / 100)) python3 -u bench/admm.py ${ADMM_ARGS:---batches 4096 --repeats 1} \
  --label uncut --set scene.mjx_sphere_pairs=0 scene.mjx_box_pairs=0 > "$OUT/admm_uncut.log" 2>&1
if [ -n "${SOLVER_AB:-}" ]; then
  timeout $((total * share_admm / 100)) python3 -u bench/admm.py ${ADMM_ARGS:---batches 4096 --repeats 1} \
    --label ls8 --set scene.opt_solver_iterations=10 scene.opt_ls_iterations=8 > "$OUT/admm_ls8.log" 2>&1
fi
cp bench/results/admm.json "$OUT/" 2>/dev/null
tail -5 "$OUT"/throughput.log "$OUT"/admm_*.log
exit 0

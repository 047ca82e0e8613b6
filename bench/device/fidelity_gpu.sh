#!/usr/bin/env bash
# The main job at its defaults on the shared objects of split $SPLIT (untouched, tuned or all:
# bench/splits.py), for judging in DexGraspBench afterwards (bench/replay.py, on any CPU
# machine). One device call runs until $BENCH_TIMEOUT s (540), then packs what it finished:
# $OUT/run_$SPLIT.tar.gz (the run folder: object-size files, manifest, config) and
# $OUT/jaxcache.tar.gz (the compile cache). A later call carried with those two in .devdata/
# resumes the same run (finished object-sizes are adopted, never redone) without compiling
# again. Extra config overrides in "$@".
# Usage on the device: SPLIT=tuned bash bench/device/fidelity_gpu.sh
set -uo pipefail
source bench/device/prepare_objects.sh || exit 1
split=${SPLIT:-all}
mkdir -p /tmp/fid
[ -f ".devdata/run_$split.tar.gz" ] && tar xzf ".devdata/run_$split.tar.gz" -C /tmp/fid
python3 bench/splits.py --data /tmp/data --split "$split" --out /tmp/fid/objects.txt || exit 1
timeout -s INT "${BENCH_TIMEOUT:-540}" python3 -u -m mjx_graspadmm.run \
  run.objects=/tmp/fid/objects.txt "run.output=/tmp/fid/run_$split" run.render=0 \
  run.progress=false "$@" > "$OUT/fidelity_$split.log" 2>&1
echo "run exit $?"
tail -n 25 "$OUT/fidelity_$split.log"
tar czf "$OUT/run_$split.tar.gz" -C /tmp/fid --exclude="run_$split/render" "run_$split"
tar czf "$OUT/jaxcache.tar.gz" -C /tmp/jaxcache .
ls -la "$OUT"
exit 0

#!/usr/bin/env bash
# The main job at its defaults on the 43 shared objects (untouched split first, then tuned), for
# judging in DexGraspBench afterwards (bench/replay.py, on any CPU machine). One device call
# runs until $BENCH_TIMEOUT s (540), then packs what it finished: $OUT/run.tar.gz (the run
# folder: object-size files, manifest, config) and $OUT/objcache.tar.gz (the preprocessed
# objects). A later call carried with .devdata/run.tar.gz and .devdata/objcache.tar.gz resumes
# the same run (finished object-sizes are adopted, never redone). Extra config overrides in "$@".
# Usage on the device: bash bench/device/fidelity_gpu.sh init.attempts=16
set -uo pipefail
source bench/device/prepare_objects.sh || exit 1
mkdir -p "$HOME/.cache/mjx_graspadmm" /tmp/fid
[ -f .devdata/objcache.tar.gz ] && tar xzf .devdata/objcache.tar.gz -C "$HOME/.cache/mjx_graspadmm"
[ -f .devdata/run.tar.gz ] && tar xzf .devdata/run.tar.gz -C /tmp/fid
python3 bench/splits.py --data /tmp/data --split all --out /tmp/fid/objects.txt || exit 1
timeout -s INT "${BENCH_TIMEOUT:-540}" python3 -u -m mjx_graspadmm.run \
  run.objects=/tmp/fid/objects.txt run.output=/tmp/fid/run run.render=0 run.progress=false "$@" \
  > "$OUT/fidelity_run.log" 2>&1
echo "run exit $?"
tail -n 25 "$OUT/fidelity_run.log"
tar czf "$OUT/run.tar.gz" -C /tmp/fid --exclude=run/render run
tar czf "$OUT/objcache.tar.gz" -C "$HOME/.cache/mjx_graspadmm" .
ls -la "$OUT"
exit 0

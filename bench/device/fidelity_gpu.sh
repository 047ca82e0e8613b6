#!/usr/bin/env bash
# The main job at its defaults on the shared objects of split $SPLIT (untouched, tuned or all:
# bench/splits.py), for judging in DexGraspBench afterwards (bench/replay.py, on any CPU
# machine). One device call runs until $BENCH_TIMEOUT s (540), then packs what it finished, the
# run folder (object-size files, manifest, config), as $OUT/run_$SPLIT.tar.gz.part-aa, -ab, ...
# (15 MB pieces: 16 MiB is the most one returned file may hold; `cat` them back together). A
# later call carried with run_$SPLIT.tar.gz in .devdata/ resumes the same run (finished
# object-sizes are adopted, never redone). Extra config overrides in "$@".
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
tar czf - -C /tmp/fid --exclude="run_$split/render" "run_$split" \
  | split -b 15000000 - "$OUT/run_$split.tar.gz.part-"
ls -la "$OUT"
exit 0

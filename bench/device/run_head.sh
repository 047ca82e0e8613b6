#!/usr/bin/env bash
# Runs "$@" on the device in a clean tree of the committed HEAD, so the working tree here can
# change while a call is out. Before the call, here (all three are git-ignored):
#   bash ../shared/tools/device_wheels.sh manifold3d          # wheels -> .whl/
#   mkdir -p .devdata && (cd ../shared/data && tar cJf "$OLDPWD/.devdata/objects.tar.xz" objects)
#   git archive --add-virtual-file=COMMIT:"$(git rev-parse HEAD)" -o .devdata/head.tar HEAD
# (COMMIT: the commit the results JSON records, bench/common.commit)
# then call the device with carry [".whl", ".devdata"] and, for example,
#   BENCH_TIMEOUT=560 bash bench/device/run_head.sh bash bench/device/quality_gpu.sh 3 0
set -uo pipefail
rm -rf /tmp/head && mkdir -p /tmp/head && tar xf .devdata/head.tar -C /tmp/head || exit 1
ln -s "$PWD/.whl" /tmp/head/.whl; ln -s "$PWD/.devdata" /tmp/head/.devdata
cd /tmp/head && "$@"

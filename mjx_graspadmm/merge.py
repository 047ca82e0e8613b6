"""``python -m mjx_graspadmm.merge RUN_DIR``: join the per-process shards of a multi-host run
(``RUN_DIR/shard-<i>-of-<n>/``) into one ``manifest.json`` and one ``stats.json`` / ``stats.md``
(see :mod:`mjx_graspadmm.distributed`). Exit status 2 when the shards are missing or do not
belong to one run."""

from __future__ import annotations

import argparse
import sys

from mjx_graspadmm.distributed import merge


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjx_graspadmm.merge",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    args = ap.parse_args(argv)
    try:
        m = merge(args.run_dir)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"merged {len(m['shards'])} shards: {m['units']['done']}/{m['units']['total']} "
          f"object-sizes done; {args.run_dir}/manifest.json, stats.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())

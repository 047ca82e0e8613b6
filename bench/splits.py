"""The fixed object splits of the 43 shared objects: ``untouched`` (14, never tuned on, only
reported) and ``tuned`` (the other 29, where every tuning choice is measured).

    python bench/splits.py --data ../shared/data --split untouched --out objs.txt

writes the split's object folders, absolute, one per line: a list ``run.objects`` takes
(untouched first with ``--split all``, so a run cut short has finished the report split first).
The lists are ``bench/split_untouched.txt`` and ``bench/split_tuned.txt``, drawn once with
``random.Random(20261225).sample(sorted(objects), 14)``.
"""

from __future__ import annotations

import argparse
import functools
from pathlib import Path

HERE = Path(__file__).resolve().parent
SPLITS = ("untouched", "tuned")


def split_names(split: str) -> list[str]:
    """``<dataset>/<object>`` names of a split ("untouched", "tuned" or "all")."""
    if split == "all":
        return split_names("untouched") + split_names("tuned")
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}: one of {SPLITS + ('all',)}")
    lines = (HERE / f"split_{split}.txt").read_text().splitlines()
    return [ln.strip() for ln in lines if ln.strip() and not ln.startswith("#")]


@functools.lru_cache(maxsize=1)
def _split_by_object() -> dict:
    return {n.split("/")[-1]: s for s in SPLITS for n in split_names(s)}


def split_of_object(name: str) -> str:
    """The split of an object by its name (its folder's, as a run names it), "" if in neither."""
    return _split_by_object().get(name, "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(HERE.parents[1] / "shared" / "data"))
    ap.add_argument("--split", default="all", choices=SPLITS + ("all",))
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    root = Path(a.data).resolve() / "objects"
    paths = [root / n for n in split_names(a.split)]
    missing = [str(p) for p in paths if not p.is_dir()]
    if missing:
        raise SystemExit(f"objects not found under {root}: {missing}")
    Path(a.out).write_text("".join(f"{p}\n" for p in paths))
    print(f"{len(paths)} objects -> {a.out}")


if __name__ == "__main__":
    main()

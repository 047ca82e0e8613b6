"""The paper's Table III: type-aware synthesis with the Shadow hand, GraspADMM against Dexonomy's
fixed-contact refinement from the same initialisations, per taxonomy category.

Every built-in Shadow type (``scenes/templates/shadow_right/``, or ``--templates`` a folder such
as Dexonomy's annotations) gets ``--hypotheses`` initial hypotheses and ``--attempts`` attempts
per object-size (``init.selection = per_template``, ``init.attempts`` = attempts x types);
each object-size is initialised once
and both methods refine their own copy in one batch (``bench/quality.py``'s machinery), then
the CPU validation (six disturbances) judges them. Template bootstrapping is off here: both
methods must start from the same candidates, and a library grown from one method's grasps
would not be the other's.

Writes ``bench/results/type_aware.json``: ``<backend>.by_category.<cat>.<method>.{gsr,osr,cln,
div,attempts,successes}`` (``<cat>``: power, intermediate, precision), ``<backend>.by_type``,
``<backend>.ratio_gsr.<cat>`` (ADMM GSR / fixed_contact GSR) and prints the table beside the
paper's.

    python bench/type_aware.py [--data ../shared/data] [--attempts 16] [--stride S --offset O]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import quality  # noqa: E402
from bench.common import write_results  # noqa: E402

# Paper Table III (Shadow hand, 50 DexGraspNet + 50 Objaverse objects, 100 attempts per
# object-template pair): GSR / OSR / CLN per category, GraspADMM ("admm") and Dexonomy.
PAPER = {
    "power": {"admm": (62.8, 96.2, 12.3), "fixed_contact": (32.9, 88.7, 9.3)},
    "intermediate": {"admm": (54.6, 96.1, 7.4), "fixed_contact": (29.9, 89.0, 6.4)},
    "precision": {"admm": (59.2, 99.1, 5.5), "fixed_contact": (37.5, 95.2, 4.7)},
}
CATEGORIES = tuple(PAPER)
METHODS = ("admm", "fixed_contact")


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    quality.add_common(ap)
    ap.set_defaults(attempts=16)
    ap.add_argument("--hypotheses", type=int, default=1024,
                    help="initial hypotheses per type (Dexonomy: 1,024 points x 8 rotations)")
    ap.add_argument("--sizes", default="",
                    help="object sizes (m), comma-separated; default one, the hand spec's "
                         "demo_size (Shadow 0.06: its types were designed around 1-10 cm "
                         "objects), as 19 types x 16 attempts already make 304 attempts per "
                         "object-size and method")
    ap.add_argument("--hand", default="shadow_right")
    ap.add_argument("--templates", default="",
                    help="run.templates (default: every built-in type of the hand)")
    ap.add_argument("--save-records", default="", metavar="JSON")
    ap.add_argument("--resume", default="", metavar="JSON")
    ap.add_argument("--merge", nargs="+", default=[], metavar="JSON")
    args = ap.parse_args(argv)
    args.methods = list(METHODS)
    return args


def type_count(args) -> int:
    from mjx_graspadmm.assets.hands import load_hand
    from mjx_graspadmm.assets.templates import run_templates
    return len(run_templates(load_hand(args.hand), args.templates))


def configure(args) -> None:
    """Turn the per-type attempts into the quality bench's config overrides."""
    types = type_count(args)
    if not args.sizes:
        from mjx_graspadmm.assets.hands import load_hand
        args.sizes = str(load_hand(args.hand).demo_size)
    args.set = [f"run.hand={args.hand}", f"run.templates={args.templates}",
                "init.selection=per_template", "templates.bootstrap=false",
                f"init.hypotheses={args.hypotheses}", f"objects.sizes=[{args.sizes}]",
                *args.set, f"init.attempts={args.attempts * types}"]
    args.attempts_per_type, args.types = args.attempts, types
    args.attempts = args.attempts * types


def by_group(records: dict, key: str) -> dict:
    """{group: {method: figures}} over the records' ``key`` ("category" or "template")."""
    from mjx_graspadmm import metrics
    out: dict = defaultdict(dict)
    for n, recs in records.items():
        groups = defaultdict(list)
        for r in recs:
            groups[str(r.get(key, ""))].append(r)
        for g, rs in sorted(groups.items()):
            s = metrics.summarize(rs)
            out[g][n] = {"gsr": s["GSR"], "osr": s["OSR"], "cln": s["CLN"], "div": s["Div"],
                         "cdc": s["CDC_mm"], "pd": s["PD_mm"], "attempts": s["attempts"],
                         "successes": s["successes"]}
    return dict(out)


def table(cats: dict) -> str:
    def f(x):
        return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.1f}"
    lines = ["| category | method | GSR (%) | OSR (%) | CLN | Div (%) | attempts | paper GSR "
             "| paper OSR | paper CLN |", "| --- " * 10 + "|"]
    for c in CATEGORIES:
        for n in METHODS:
            m = cats.get(c, {}).get(n)
            p = PAPER[c][n]
            if m is None:
                continue
            lines.append(f"| {c} | {n} | {f(m['gsr'])} | {f(m['osr'])} | {f(m['cln'])} "
                         f"| {f(m['div'])} | {m['attempts']} | {p[0]} | {p[1]} | {p[2]} |")
    return "\n".join(lines) + "\n"


def ratios(cats: dict) -> dict:
    out = {}
    for c in CATEGORIES:
        a, b = (cats.get(c, {}).get(n, {}).get("gsr") for n in METHODS)
        out[c] = a / b if a is not None and b else float("nan")
    return out


def main(argv=None):
    args = parse_args(argv)
    if args.merge:
        run = quality.merged_run(args.merge)
    else:
        configure(args)
        run = quality.fresh_run(args)
    cats = by_group(run.records, "category")
    types = by_group(run.records, "template")
    print(table(cats))
    r = ratios(cats)
    print("ADMM / fixed_contact GSR:", {c: round(v, 2) for c, v in r.items()})
    prefix = run.backend + (f".{args.label}" if args.label else "")
    figures = {f"{prefix}.by_category": cats, f"{prefix}.by_type": types,
               f"{prefix}.ratio_gsr": r, f"{prefix}.setting": run.setting,
               f"{prefix}.wall_s": run.wall}
    print("wrote", write_results("type_aware", prefix, figures, run.backend,
                                 measured_on=run.hardware))
    Path(__file__).with_name("results").joinpath(
        f"type_aware_table_{prefix.replace('.', '_')}.md").write_text(table(cats))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Paper Fig. 4: GSR and OSR of GraspADMM and the fixed-contact baseline at low friction.

Tangential friction mu in {0.5, 0.4, 0.3, 0.2, 0.1}, torsional friction 0, in the GPU filter, the
CPU QP filter and the six-disturbance test. The ADMM loop's own friction (``quality.loop_mu`` =
0.1) is already at the low end, so the refinement itself is the same at every mu; every
(method, mu) pair still refines its own copy of the same initialisations, in one batch per
object-size (bench/quality.py's machinery). Writes bench/results/low_friction.json
(``<backend>.by_mu.<mu>.<method>.{gsr,osr}``) and bench/results/low_friction.png.

    python bench/low_friction.py [--data ../shared/data] [--attempts 4] [--quick]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import quality  # noqa: E402
from bench.common import RESULTS_DIR, write_results  # noqa: E402

FRICTIONS = (0.5, 0.4, 0.3, 0.2, 0.1)
PAPER_NOTE = "paper Fig. 4 (DexGraspNet objects): ADMM stays above the baseline at every mu"


def plot(by_mu: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mus = sorted(by_mu, key=float, reverse=True)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, key, label in ((axes[0], "gsr", "GSR (%)"), (axes[1], "osr", "OSR (%)")):
        for method, style in (("admm", "o-"), ("fixed_contact", "s--")):
            ax.plot([float(m) for m in mus], [by_mu[m][method][key] for m in mus], style,
                    label={"admm": "GraspADMM", "fixed_contact": "fixed contact"}[method])
        ax.set_xlabel("tangential friction mu (torsional 0)")
        ax.set_ylabel(label)
        ax.invert_xaxis()
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    quality.add_common(ap)
    ap.add_argument("--frictions", type=float, nargs="+", default=list(FRICTIONS))
    args = ap.parse_args(argv)
    import jax

    backend = jax.default_backend()
    from mjx_graspadmm import methods

    # (method, friction) per refined group; labelled "method@friction" in the tables.
    runs = [(m, mu) for mu in args.frictions for m in ("admm", "fixed_contact")]
    names = [f"{m}@{mu}" for m, mu in runs]
    pipe, objs = quality.setup(args, len(names))
    records, seconds, wall = quality.run_methods(
        pipe, objs, names, [methods.load(m, pipe.cfg) for m, _ in runs], [mu for _, mu in runs],
        inits=[methods.REGISTRY[m].init for m, _ in runs], log=lambda s: print(s, flush=True))
    figs = quality.figures_from(records, seconds)
    print(quality.table(figs))
    by_mu = {}
    for (m, mu), n in zip(runs, names):
        f = figs[n]
        by_mu.setdefault(str(mu), {})[m] = {"gsr": f["gsr"], "osr": f["osr"],
                                            "attempts": f["attempts"]}
    prefix = f"{backend}.quick" if args.quick else backend
    prefix += f".{args.label}" if args.label else ""
    tag = prefix.split(".", 1)[1].replace(".", "_") if "." in prefix else ""
    png = RESULTS_DIR / f"low_friction{'_' + tag if tag else ''}.png"
    plot(by_mu, png)
    figures = {f"{prefix}.by_mu": by_mu, f"{prefix}.wall_s": wall,
               f"{prefix}.setting": {"objects": [o.name for o in objs],
                                     "sizes": list(pipe.cfg.objects.sizes),
                                     "attempts": pipe.cfg.init.attempts}}
    print("wrote", write_results("low_friction", prefix, figures, backend), png)


if __name__ == "__main__":
    main()

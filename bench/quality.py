"""The paper's Table I and Table IV: GraspADMM against Dexonomy's fixed-contact refinement and
the ablations, from the same initialisations, on real objects.

Per object-size: one Dexonomy-style initialisation (``attempts`` candidates), then every method
refines its own copy of those candidates -- all methods in ONE batch of one compiled program
(the mode is a per-candidate traced parameter, see ``admm.AdmmParams``) -- and the survivors of
the GPU filter are validated on the CPU (six-disturbance test). ``no_init`` gets the same
candidates turned about the object's centre by random rotations (``init.random_hand_poses``).

Speed per method: its share of the refinement time (candidates / batch, the batch runs the
longest mode's iteration count) plus its own validation time; the initialisation time is shared
by every method and added to each.

Writes ``bench/results/quality.json``: ``<backend>.admm_minus_baseline_gsr`` and per method
``<backend>.methods.<name>.{gsr,osr,cdc,cln,pd,div,attempts_per_s,successes_per_s}``, and prints
the table (our numbers and the paper's).

    python bench/quality.py [--data ../shared/data] [--attempts 8] [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench.common import PAPER_TEMPLATES, hardware, write_results  # noqa: E402

# The paper's numbers (Allegro, fingertip templates, 5,697 DexGraspNet objects x 6 sizes;
# Table I of the paper) -- a different object set, shown for orientation only.
PAPER = {
    "admm": {"GSR": 74.6, "OSR": 97.2, "CDC_mm": 0.17, "PD_mm": 0.0, "Div": 25.7},
    "fixed_contact": {"GSR": 60.5, "OSR": 96.5, "CDC_mm": 0.21, "PD_mm": 0.0, "Div": 34.2},
    "rho_inf": {"GSR": 62.6}, "rho_0": {"GSR": 17.8, "PD_mm": 4.95}, "rho_1e2": {"GSR": 73.5},
    "rho_1e4": {"GSR": 59.3}, "no_init": {"GSR": 27.2},
}

QUICK = ["objects.sizes=[0.1]", "init.hypotheses=512", "init.surface_points=128",
         "init.attempts=4"]


def _concat(trees):
    import jax
    return jax.tree_util.tree_map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *trees)


def with_filter_friction(params, frictions):
    """``params`` with each method's GPU-filter friction (unchanged without ``frictions``)."""
    import jax.numpy as jnp

    return params if frictions is None else [
        dataclasses.replace(p, filter_mu=jnp.float32(mu)) for p, mu in zip(params, frictions)]


def validation_configs(cfg, frictions, methods):
    """One validation config per method: ``cfg``, or with that method's friction (tangential;
    torsional 0) in the scene and the CPU filter."""
    return [cfg] * methods if frictions is None else [dataclasses.replace(
        cfg, scene=dataclasses.replace(cfg.scene, friction=mu, torsional_friction=0.0),
        quality=dataclasses.replace(cfg.quality, filter_mu=mu, filter_mu_t=0.0))
        for mu in frictions]


def method_candidates(scaled, cands, inits, seed):
    """Every method's copy of ``cands`` in one batch, method after method ("random": turned
    about the object's centre by random rotations)."""
    import jax
    import jax.numpy as jnp

    from mjx_graspadmm import init

    parts = []
    for kind in inits:
        if kind == "random":
            parts.append(jax.tree_util.tree_map(np.asarray, init.random_hand_poses(
                scaled.tensors.to_jax(), cands,
                jnp.asarray(scaled.center_of_mass, jnp.float32),
                jax.random.PRNGKey(seed + 1))))
        else:
            parts.append(cands)
    return _concat(parts)


def refine_unit(pipe, u, inits, refine_methods, methods):
    """Initialise object-size ``u`` once and refine every method's copy in one batch:
    (seed, scaled object, batch, result, errors, seconds charged to each method)."""
    from mjx_graspadmm import dataset as ds

    t0 = time.time()
    seed = ds.unit_seed(pipe.cfg.run.seed, u.obj.content_hash, u.size)
    scaled = u.obj.asset.scaled(u.size)
    cands = pipe.initialise(scaled, seed)
    t_init = time.time() - t0
    big = method_candidates(scaled, cands, inits, seed)
    t0 = time.time()
    res, errors = pipe.refine(scaled, big, refine_methods)
    # the initialisation is shared by every method, the refinement split evenly
    return seed, scaled, big, res, errors, t_init + (time.time() - t0) / methods


def validate_methods(pipe, u, seed, scaled, big, res, errors, t_shared, names, val_cfgs,
                     records, seconds):
    """Validate each method's slice of the batch; appends to ``records`` and adds to
    ``seconds`` (its validation time plus ``t_shared``) per method."""
    import jax

    from mjx_graspadmm import schema

    A = pipe.cfg.init.attempts
    for i, n in enumerate(names):
        sl = slice(i * A, (i + 1) * A)
        part = jax.tree_util.tree_map(lambda x: x[sl], res)
        cands = jax.tree_util.tree_map(lambda x: x[sl], big)
        t0 = time.time()
        v = pipe.validate(scaled, part, errors[sl], cfg=val_cfgs[i])
        seconds[n] += time.time() - t0 + t_shared
        arrays = pipe.unit_arrays(u, seed, scaled, cands, part, errors[sl], v)
        records[n].extend(schema.unit_records(arrays))


def run_methods(pipe, objects, names, params, frictions=None, inits=None, log=print,
                on_unit=None, previous=None):
    """Refine and validate every method on every object-size of ``objects`` (ObjectEntry list).

    ``names`` label the methods; ``params`` (one AdmmParams per method); ``inits`` (per method
    "sampled" or "random"; default: ``mjx_graspadmm.methods.REGISTRY``'s); ``frictions``
    (optional, per method):
    validation friction (tangential; torsional 0) and GPU/CPU filter friction of that method.
    ``on_unit(records, seconds, wall)`` is called after each object-size (e.g. to save progress).
    ``previous``: (records, seconds) of a cut-off run of the same setting; its object-sizes are
    kept and not run again.
    Returns ``(records per method, seconds per method, wall seconds)``.
    """
    from mjx_graspadmm import methods
    from mjx_graspadmm.admm import AdmmParams, Refiner
    from mjx_graspadmm.run_state import Unit

    cfg = pipe.cfg
    A, M = cfg.init.attempts, len(names)
    inits = inits or [methods.ALL[n].init for n in names]
    stacked = AdmmParams.stack(with_filter_friction(params, frictions), [A] * M)
    refiner = Refiner(pipe.hand, cfg)
    def refine_methods(scaled, batch, required, sharding=None):  # the refiner protocol
        return refiner.refine(scaled, batch, required, stacked, sharding=sharding)
    val_cfgs = validation_configs(cfg, frictions, M)
    old_records, old_seconds = previous or ({}, {})
    records = {n: list(old_records.get(n, [])) for n in names}
    seconds = {n: float(old_seconds.get(n, 0.0)) for n in names}
    done_units = {(r["object"], float(r["size"])) for r in records[names[0]]}
    units = [Unit(o, float(s)) for o in objects if o.ok for s in cfg.objects.sizes
             if (o.name, float(s)) not in done_units]
    t_wall = time.time()

    def validate(u, *refined):
        validate_methods(pipe, u, *refined, names, val_cfgs, records, seconds)
        done = sum(len(r) for r in records.values()) // M
        log(f"{u.obj.name} size {u.size}: " + ", ".join(
            f"{n} {sum(r['passed'] for r in records[n][-A:])}/{A}" for n in names)
            + f"  ({done // A}/{len(units) + len(done_units)} object-sizes, "
            f"{time.time() - t_wall:.0f} s)")
        if on_unit is not None:
            on_unit(records, seconds, time.time() - t_wall)

    with ThreadPoolExecutor(1) as pool:   # validation of unit i overlaps refinement of i+1
        pending = None
        for u in units:
            refined = refine_unit(pipe, u, inits, refine_methods, M)
            if pending is not None:
                pending.result()
            pending = pool.submit(validate, u, *refined)
        if pending is not None:
            pending.result()
    return records, seconds, time.time() - t_wall


def object_set(obj) -> str:
    """The shared data set an object came from (its source path names ycb / contactdb /
    dexgraspnet), else "other"."""
    for src in getattr(obj, "sources", ()):
        parts = Path(str(src)).parts
        for name in ("ycb", "contactdb", "dexgraspnet"):
            if name in parts:
                return name
    return "other"


def stage_label(rec) -> str:
    """First failing stage of an attempt, the GPU filter split into its causes (the first
    set bit, in the order of ``gpu_filter.GPU_CAUSES``) and the disturbance test by direction."""
    from mjx_graspadmm.gpu_filter import GPU_CAUSES

    st = rec["stage"]
    if st == "gpu_filter":
        cause = [name for bit, name in GPU_CAUSES.items() if rec.get("gpu_cause", 0) & bit]
        return "gpu_filter:" + (cause[0] if cause else "unknown")
    if st == "disturbance" and rec.get("direction"):
        return f"disturbance:{rec['direction']}"
    return st


def funnel(records, sets: dict) -> dict:
    """Attempts per first failing stage, overall, per object set and per size, plus the
    attempts whose initialisation passed no filter (refined anyway, as Dexonomy does) and the
    GPU-filter causes counted with every bit (a candidate may fail several)."""
    from mjx_graspadmm.gpu_filter import GPU_CAUSES

    out = {"all": Counter(), "by_set": {}, "by_size": {}, "init_invalid": 0,
           "gpu_filter_any_cause": Counter()}
    for r in records:
        lab = stage_label(r)
        out["all"][lab] += 1
        out["by_set"].setdefault(sets.get(r["object"], "other"), Counter())[lab] += 1
        out["by_size"].setdefault(f"{r['size']:g}", Counter())[lab] += 1
        out["init_invalid"] += int(not r.get("init_valid", True))
        if r["stage"] == "gpu_filter":
            for bit, name in GPU_CAUSES.items():
                if r.get("gpu_cause", 0) & bit:
                    out["gpu_filter_any_cause"][name] += 1

    def plain(c):
        return dict(sorted(c.items()))
    return {"all": plain(out["all"]), "by_set": {k: plain(v) for k, v in out["by_set"].items()},
            "by_size": {k: plain(v) for k, v in sorted(out["by_size"].items())},
            "init_invalid": out["init_invalid"],
            "gpu_filter_any_cause": plain(out["gpu_filter_any_cause"])}


def funnel_table(methods: dict) -> str:
    """Markdown funnel: one row per stage label, one column per method (attempts)."""
    labels = sorted({lab for m in methods.values() for lab in m["funnel"]["all"]},
                    key=lambda x: (x != "ok", x))
    lines = ["| first failing stage | " + " | ".join(methods) + " |",
             "| --- " * (len(methods) + 1) + "|"]
    for lab in labels:
        lines.append(f"| {lab} | " + " | ".join(str(m["funnel"]["all"].get(lab, 0))
                                                  for m in methods.values()) + " |")
    lines.append("| (initialisation: no filter passed) | " + " | ".join(
        str(m["funnel"]["init_invalid"]) for m in methods.values()) + " |")
    return "\n".join(lines) + "\n"


def figures_from(records, seconds, sets=None):
    from mjx_graspadmm import metrics

    out = {}
    for n, recs in records.items():
        s = metrics.summarize(recs, seconds[n] or None)
        out[n] = {"gsr": s["GSR"], "osr": s["OSR"], "cdc": s["CDC_mm"], "cln": s["CLN"],
                  "pd": s["PD_mm"], "pd_self": s["PD_self_mm"], "div": s["Div"],
                  "attempts": s["attempts"], "successes": s["successes"],
                  "attempts_per_s": s.get("attempts_per_s", float("nan")),
                  "successes_per_s": s.get("successes_per_s", float("nan")),
                  "stages": dict(Counter(r["stage"] for r in recs)),
                  "funnel": funnel(recs, sets or {})}
    return out


def table(methods: dict, paper: dict | None = None) -> str:
    def f(x, nd=1):
        return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) \
            else f"{x:.{nd}f}"
    lines = ["| method | GSR (%) | OSR (%) | CDC (mm) | CLN | PD (mm) | Div (%) | attempts/s "
             "| successes/s | paper GSR | paper OSR | paper CDC | paper PD | paper Div |",
             "| --- " * 14 + "|"]
    for n, m in methods.items():
        p = (paper or {}).get(n.split("@")[0], {})
        lines.append(f"| {n} | {f(m['gsr'])} | {f(m['osr'])} | {f(m['cdc'], 2)} | {f(m['cln'])} "
                     f"| {f(m['pd'], 2)} | {f(m['div'])} | {f(m['attempts_per_s'], 2)} "
                     f"| {f(m['successes_per_s'], 3)} | {f(p.get('GSR'))} | {f(p.get('OSR'))} "
                     f"| {f(p.get('CDC_mm'), 2)} | {f(p.get('PD_mm'), 2)} | {f(p.get('Div'))} |")
    return "\n".join(lines) + "\n"


def setup(args, methods: int, extra=()):
    """(pipeline, objects) for the bench arguments (config overrides applied)."""
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline

    over = [f"run.templates={PAPER_TEMPLATES}", "run.progress=false", "run.scale=full",
            "run.output=/tmp/mjx_graspadmm_bench"]
    if args.quick:
        over += QUICK
    else:
        over.append(f"init.attempts={args.attempts}")
    objects = "builtin" if args.quick else str(Path(args.data) / "objects")
    over += [f"run.objects={objects}", *extra, *args.set]
    cfg = load_config(None, over)
    # every method's copy of an object-size's candidates goes into one batch
    cfg = load_config(None, over + [f"admm.batch_size={cfg.init.attempts * methods}"])
    pipe = Pipeline(cfg)
    objs = pipe.load_objects()
    if args.quick:
        objs = [o for o in objs if o.name in ("builtin_cylinder", "builtin_mug")]
    objs = objs[args.offset::args.stride]
    if args.limit:
        objs = objs[:args.limit]
    if args.objects:
        wanted = args.objects.split(",")
        missing = sorted(set(wanted) - {o.name for o in objs})
        if missing:
            raise SystemExit(f"--objects: not among the loaded objects: {', '.join(missing)}")
        objs = [o for o in objs if o.name in wanted]
    return pipe, objs


def add_common(ap):
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--attempts", type=int, default=8, help="attempts per object-size")
    ap.add_argument("--stride", type=int, default=1,
                    help="every S-th object of the sorted list (spread a subset over the sets)")
    ap.add_argument("--offset", type=int, default=0,
                    help="start the stride at this object (split a run: --stride 2 --offset 0/1)")
    ap.add_argument("--limit", type=int, default=0, help="first N objects only (0 = all)")
    ap.add_argument("--objects", default="", help="comma-separated object names only (after "
                    "--stride/--offset/--limit)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: built-in cylinder and mug, size 0.1, 4 attempts")
    ap.add_argument("--set", nargs="*", action="extend", default=[], metavar="KEY=VALUE",
                    help="config overrides (repeatable)")
    ap.add_argument("--label", default="", help="figures under <backend>[.quick].<label>.*")


@dataclasses.dataclass
class Run:
    """What the figures are made of: a fresh run's or the merged split runs' records."""
    backend: str
    setting: dict
    records: dict
    seconds: dict
    wall: float
    sets: dict
    hardware: str | None      # of merged runs (measured elsewhere); None: this machine


def parse_args(argv=None):
    from mjx_graspadmm.methods import ALL, REGISTRY

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common(ap)
    ap.add_argument("--methods", nargs="+", default=list(REGISTRY),
                    choices=list(ALL))
    ap.add_argument("--save-records", default="", metavar="JSON",
                    help="also write every attempt's record (merge split runs with --merge)")
    ap.add_argument("--resume", default="", metavar="JSON",
                    help="records of a cut-off run (--save-records) of the same setting: keep "
                         "its object-sizes and run only the rest")
    ap.add_argument("--merge", nargs="+", default=[], metavar="JSON",
                    help="no run: figures from the records of split runs (--save-records)")
    return ap.parse_args(argv)


def merged_run(paths) -> Run:
    """The split runs' record files (--save-records) as one run."""
    parts = [json.loads(Path(p).read_text()) for p in paths]
    backend, setting = parts[0]["backend"], dict(parts[0]["setting"])
    setting["objects"] = [o for p in parts for o in p["setting"]["objects"]]
    records = {n: [r for p in parts for r in p["records"][n]] for n in parts[0]["records"]}
    seconds = {n: sum(p["seconds"][n] for p in parts) for n in records}
    wall = sum(p["wall_s"] for p in parts)
    sets = {k: v for p in parts for k, v in p["sets"].items()}
    return Run(backend, setting, records, seconds, wall, sets, parts[0].get("hardware"))


def records_saver(path, backend, setting, sets, first_method):
    """``on_unit`` callback writing the records so far to ``path`` (atomic)."""
    def save(records, seconds, wall):  # after every object-size: a cut-off run keeps them
        done = sorted({r["object"] for r in records[first_method]})
        tmp = Path(path + ".tmp")
        tmp.write_text(json.dumps(
            {"backend": backend, "setting": {**setting, "objects": done},
             "records": records, "seconds": seconds, "wall_s": wall, "sets": sets,
             "hardware": hardware(backend)}))
        tmp.replace(path)
    return save


def fresh_run(args) -> Run:
    """Refine and validate the methods on this machine."""
    import jax

    backend = jax.default_backend()
    pipe, objs = setup(args, len(args.methods))
    cfg = pipe.cfg
    print(f"{len(objs)} objects x {len(cfg.objects.sizes)} sizes x {cfg.init.attempts} "
          f"attempts, methods {args.methods}", flush=True)
    sets = {o.name: object_set(o) for o in objs}
    setting = {"objects": [o.name for o in objs], "sizes": list(cfg.objects.sizes),
               "attempts": cfg.init.attempts, "hypotheses": cfg.init.hypotheses}
    save = records_saver(args.save_records, backend, setting, sets, args.methods[0])
    from mjx_graspadmm import methods

    previous, wall0 = None, 0.0
    if args.resume and Path(args.resume).exists():
        old = json.loads(Path(args.resume).read_text())
        previous, wall0 = (old["records"], old["seconds"]), float(old["wall_s"])
        print(f"resuming: {len(old['records'][args.methods[0]]) // cfg.init.attempts} "
              f"object-sizes from {args.resume}", flush=True)
    records, seconds, wall = run_methods(pipe, objs, args.methods,
                                         [methods.load(n, cfg) for n in args.methods],
                                         log=lambda s: print(s, flush=True),
                                         on_unit=(lambda r, s, w: save(r, s, w + wall0))
                                         if args.save_records else None,
                                         previous=previous)
    return Run(backend, setting, records, seconds, wall + wall0, sets, None)


def write_figures(args, run: Run, methods: dict):
    """Merge the figures into bench/results/quality.json and write the tables as
    bench/results/quality_table_<prefix>.md."""
    prefix = f"{run.backend}.quick" if args.quick else run.backend
    prefix += f".{args.label}" if args.label else ""
    figures = {f"{prefix}.methods": methods, f"{prefix}.wall_s": run.wall,
               f"{prefix}.setting": run.setting}
    if "admm" in methods and "fixed_contact" in methods:
        figures[f"{prefix}.admm_minus_baseline_gsr"] = (methods["admm"]["gsr"]
                                                        - methods["fixed_contact"]["gsr"])
    print("wrote", write_results("quality", prefix, figures, run.backend,
                                 measured_on=run.hardware))
    Path(__file__).with_name("results").joinpath(
        f"quality_table_{prefix.replace('.', '_')}.md").write_text(
            table(methods, PAPER) + "\n" + funnel_table(methods))


def main(argv=None):
    args = parse_args(argv)
    run = merged_run(args.merge) if args.merge else fresh_run(args)
    methods = figures_from(run.records, run.seconds, run.sets)
    print(table(methods, PAPER))
    print(funnel_table(methods))
    write_figures(args, run, methods)


if __name__ == "__main__":
    main()

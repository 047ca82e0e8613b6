"""Multi-host scale-out: one pipeline process per host, a disjoint slice of the objects each.

Within a host the candidate axis is sharded over the local devices (``pipeline.make_mesh``);
across hosts nothing is exchanged while grasps are made: process ``i`` of ``n`` takes the
objects ``objects[i::n]`` of the (sorted, deterministic) object list and writes a complete
dataset of its own to ``<run.output>/shard-<i>-of-<n>/`` (manifest, per-object files, stats,
its own checkpoint, so each shard resumes on its own). ``python -m mjx_graspadmm.merge
<run.output>`` then writes one ``manifest.json`` (every shard's objects, file paths relative
to ``<run.output>``) and one ``stats.json`` / ``stats.md`` over all grasps.

``jax.distributed.initialize`` is called when ``run.coordinator`` = "host:port" is set, so that
the JAX processes know each other (device ids, the coordinator service) as on any multi-host JAX
job; without a coordinator the shards are independent jobs (a batch scheduler's array job, or
one machine after another), which the merge joins the same way. ``run.num_processes`` /
``run.process_id`` fall back to ``JAX_NUM_PROCESSES`` / ``JAX_PROCESS_ID``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from mjx_graspadmm.config import Config, ConfigError

SHARD_GLOB = "shard-*-of-*"


def resolve(cfg: Config) -> Config:
    """``cfg`` with run.num_processes / run.process_id filled in (env fallbacks) and checked."""
    r = cfg.run
    n = r.num_processes if r.num_processes > 0 else int(os.environ.get("JAX_NUM_PROCESSES", 1))
    pid = r.process_id if r.process_id >= 0 else int(os.environ.get("JAX_PROCESS_ID", 0))
    if n < 1:
        raise ConfigError(f"run.num_processes must be >= 1, got {n}")
    if not 0 <= pid < n:
        raise ConfigError(f"run.process_id must be in [0, {n}), got {pid}")
    return dataclasses.replace(cfg, run=dataclasses.replace(r, num_processes=n, process_id=pid))


def initialize(cfg: Config) -> None:
    """Start (or join) the JAX distributed runtime when run.coordinator is set."""
    r = cfg.run
    if not r.coordinator:
        return
    import jax

    jax.distributed.initialize(coordinator_address=r.coordinator,
                               num_processes=r.num_processes, process_id=r.process_id)


def shard_slice(items, cfg: Config):
    """This process's share: ``items[process_id::num_processes]`` (disjoint, deterministic)."""
    return list(items)[cfg.run.process_id::cfg.run.num_processes]


def shard_output(cfg: Config) -> Path:
    out = Path(cfg.run.output)
    n, i = cfg.run.num_processes, cfg.run.process_id
    return out if n <= 1 else out / f"shard-{i:03d}-of-{n:03d}"


def _shard_manifests(root: Path) -> tuple[list, dict]:
    """([(shard folder, manifest)], the shards' common result config without run.process_id);
    raises as :func:`merge` says."""
    from mjx_graspadmm import dataset as ds

    shards = sorted(p for p in root.glob(SHARD_GLOB) if p.is_dir())
    if not shards:
        raise FileNotFoundError(f"{root}: no {SHARD_GLOB} folders to merge")
    manifests = []
    for s in shards:
        m = ds.read_manifest(s)
        if m is None:
            raise ValueError(f"{s}: no readable manifest.json (shard not started?)")
        manifests.append((s, m))
    n = {int(s.name.split("-of-")[1]) for s, _ in manifests}
    if len(n) != 1 or len(manifests) != n.pop():
        raise ValueError(f"{root}: shards {[s.name for s, _ in manifests]} do not form one "
                         "complete set")
    base = {k: v for k, v in manifests[0][1]["result_config"].items() if k != "run.process_id"}
    for s, m in manifests[1:]:
        other = {k: v for k, v in m["result_config"].items() if k != "run.process_id"}
        if other != base:
            diff = sorted(k for k in set(base) | set(other) if base.get(k) != other.get(k))
            raise ValueError(f"{s}: another run's shard ({', '.join(diff)} differ)")
    return manifests, base


def merge(run_dir: str | os.PathLike) -> dict:
    """Join the shards of ``run_dir`` into one manifest and one stats table; returns the
    merged manifest. Raises FileNotFoundError (no shard) or ValueError (shards of different
    runs, a missing shard)."""
    from mjx_graspadmm import dataset as ds
    from mjx_graspadmm import metrics, schema

    root = Path(run_dir)
    manifests, base = _shard_manifests(root)
    objects, records, elapsed = [], [], 0.0
    for s, m in manifests:
        rel = s.relative_to(root)
        for o in m["objects"]:
            o = dict(o, shard=str(rel))
            o["sizes"] = {t: (dict(v, file=str(rel / v["file"])) if "file" in v else v)
                          for t, v in o.get("sizes", {}).items()}
            objects.append(o)
            for v in o["sizes"].values():
                if v.get("status") == "done":
                    records.extend(schema.unit_records(ds.load_unit(root / v["file"])))
        elapsed = max(elapsed, float(m.get("elapsed_s", 0.0)))
    objects.sort(key=lambda o: o["name"])
    stats = metrics.summarize_by(records, elapsed) if records else {"all": {}}
    stats["elapsed_s"] = elapsed
    stats["shards"] = len(manifests)
    first = manifests[0][1]
    name = f"GraspADMM ({first['hand']['name']}), {len(manifests)} shards"
    md = [f"## {name}\n\n", metrics.markdown_table({name: stats["all"]})]
    if records:
        for key in ("object", "size", "template"):
            md.append(f"\n### by {key}\n\n")
            md.append(metrics.markdown_table(stats[f"by_{key}"]))
    merged = {k: v for k, v in first.items() if k not in ("objects", "units", "files")}
    merged.update(
        shards=[str(s.relative_to(root)) for s, _ in manifests], objects=objects,
        units={k: sum(m["units"][k] for _, m in manifests) for k in ("total", "done", "failed")},
        elapsed_s=elapsed, num_processes=len(manifests),
        files={"stats_json": "stats.json", "stats_md": "stats.md"})
    merged["result_config"] = base
    ds.write_json_atomic(root / "stats.json", stats)
    ds.write_text_atomic(root / "stats.md", "".join(md))
    ds.write_json_atomic(root / "manifest.json", merged)
    return merged

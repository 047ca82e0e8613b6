"""What a run says about itself: ``manifest.json`` (versions, hand, seed, config, every object
and object-size with its status) and ``stats.json`` / ``stats.md`` (the metrics, overall and by
object, size, template (grasp type) and template category, and the failures)."""

from __future__ import annotations

from mjx_graspadmm import dataset as ds
from mjx_graspadmm import metrics
from mjx_graspadmm.config import Config, to_dict
from mjx_graspadmm.run_config import config_fingerprint, versions


def _object_entry(o, units, state) -> dict:
    """One object's manifest entry: its status and that of each of its sizes."""
    e = {"name": o.name, "sources": list(o.sources), "content_hash": o.content_hash}
    if o.asset is not None:  # original = normalised * norm_scale + norm_center (exports)
        e.update(norm_center=[float(x) for x in o.asset.norm_center],
                 norm_scale=float(o.asset.norm_scale))
    if not o.ok:
        e.update(status="failed", reason=o.reason, sizes={})
        return e
    sizes = {}
    for u in units:
        if u.obj is not o:
            continue
        tag = ds.size_tag(u.size)
        if u.key in state.done:
            sizes[tag] = {"status": "done", "file": u.relpath, **state.done[u.key]}
        elif u.key in state.failed:
            sizes[tag] = {"status": "failed", "reason": state.failed[u.key]}
        else:
            sizes[tag] = {"status": "pending", "file": u.relpath}
    st = {s["status"] for s in sizes.values()}
    e.update(status="failed" if st == {"failed"} else "done" if st == {"done"} else
             "partial" if "failed" in st and "pending" not in st else "pending",
             sizes=sizes)
    return e


def manifest(cfg: Config, hand, templates, profile: str, backend: str, devices: int,
             objects, units, state, files: dict, library: dict | None = None) -> dict:
    """The manifest of a run: ``objects`` (``run_state.ObjectEntry``), ``units``
    (``run_state.Unit``), ``state`` (``run_state.RunState``), ``files``: extra files written,
    ``library``: the template library per type (``TemplateLibrary.summary``)."""
    fp, rel = config_fingerprint(cfg)
    return {
        "format": ds.FORMAT, "versions": versions(), "seed": cfg.run.seed,
        "profile": profile, "config": to_dict(cfg), "config_hash": fp,
        "result_config": rel, "backend": backend, "devices": devices,
        "hand": {"name": hand.name, "mjcf": str(hand.mjcf_path), "spec": str(hand.spec_path),
                 "mjcf_sha256": ds.file_sha256(hand.mjcf_path),
                 "spec_sha256": ds.file_sha256(hand.spec_path),
                 "root_body": hand.root_body, "joint_names": list(hand.joint_names),
                 "body_names": list(hand.body_names),
                 "groups": {g: list(b) for g, b in hand.groups.items()}},
        "templates": list(templates.names),
        "template_categories": dict(zip(templates.names, templates.categories)),
        "template_library": library or {},
        "qpos_layout": "[x, y, z, qw, qx, qy, qz, joints in hand.joint_names order]; "
                       "object frame = world (object at the origin, identity pose)",
        "objects": [_object_entry(o, units, state) for o in objects],
        "units": {"total": len(units), "done": len(state.done), "failed": len(state.failed)},
        "elapsed_s": state.elapsed(),
        "files": files,
    }


def write_stats(out, title: str, profile: str, records, objects, failed_units: dict,
                elapsed: float) -> tuple[dict, str]:
    """Write ``stats.json`` and ``stats.md`` below ``out`` from the per-attempt ``records``
    (``schema.unit_records``); returns (stats, the overall markdown table)."""
    stats = metrics.summarize_by(records, elapsed) if records else {"all": {}}
    stats["failures"] = {
        "objects": {o.name: o.reason for o in objects if not o.ok},
        "object_sizes": dict(failed_units)}
    stats["elapsed_s"] = elapsed
    stats["profile"] = profile
    table = metrics.markdown_table({title: stats["all"]})
    md = [f"## {title}\n\n", f"profile: {profile}\n\n", table]
    if records:
        for key in metrics.BREAKDOWNS:
            md.append(f"\n### by {key}\n\n")
            md.append(metrics.markdown_table(stats[f"by_{key}"]))
    if stats["failures"]["objects"] or stats["failures"]["object_sizes"]:
        md.append("\n### failures\n\n")
        for k, r in {**stats["failures"]["objects"],
                     **stats["failures"]["object_sizes"]}.items():
            md.append(f"- `{k}`: {r}\n")
    ds.write_json_atomic(out / "stats.json", stats)
    ds.write_text_atomic(out / "stats.md", "".join(md))
    return stats, table

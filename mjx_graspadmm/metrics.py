"""The GraspADMM paper's metrics (its Sec. IV-A): GSR, OSR, CDC, CLN, PD, Div and speed.

Inputs are per-attempt records (plain dicts, e.g. from :func:`mjx_graspadmm.schema.unit_records`)
with keys

``object``, ``size`` (float, m), ``template`` (str, the grasp type), ``category`` (str, its
taxonomy category; optional), ``passed`` (bool), ``group_distances``
(group -> smallest non-negative hand-object distance, m, for the groups in contact),
``contact_links`` (list of hand bodies within 2 mm), ``ho_penetration_m``, ``hh_penetration_m``,
``root_pos`` (3), ``root_quat`` (4, wxyz), ``joints`` (nj).

Conventions: GSR = successes / attempts (all inputs, %); OSR = fraction of (object, size) pairs
with >= 1 success (%); CDC, CLN and PD are averaged over the successful grasps (PD: the mean of
each grasp's maximum penetration, mm); Div = first PCA eigenvalue / sum of eigenvalues (%) over
the successful grasps' [wrist translation, wrist axis-angle, joints] (100 when all poses are
identical or fewer than 2 succeed: no diversity); speed = attempts / s and successes / s over the
given wall time.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence

import numpy as np

from mjx_graspadmm.rotations import axis_angle_np


def cdc(group_distances: Mapping[str, float]) -> float:
    """Contact-distance consistency (m): max - min over the fingers in contact (0 if < 2)."""
    d = [max(0.0, float(v)) for v in group_distances.values()]
    return float(max(d) - min(d)) if len(d) >= 2 else 0.0


def cln(contact_links: Iterable[str]) -> int:
    """Number of distinct hand links within 2 mm of the object."""
    return len(set(contact_links))


def diversity(root_pos, root_quat, joints) -> float:
    """Div (%): first eigenvalue / sum of eigenvalues of the pose covariance (lower = more
    diverse); 100 when there is no variance (identical poses) or fewer than two poses."""
    root_pos = np.asarray(root_pos, np.float64).reshape(-1, 3)
    n = len(root_pos)
    if n < 2:
        return 100.0
    x = np.concatenate([root_pos, axis_angle_np(np.asarray(root_quat).reshape(n, 4)),
                        np.asarray(joints, np.float64).reshape(n, -1)], 1)
    ev = np.linalg.eigvalsh(np.cov(x, rowvar=False))
    ev = np.clip(ev, 0.0, None)
    total = ev.sum()
    if total <= 1e-18:
        return 100.0
    return float(100.0 * ev[-1] / total)


def _nanmean(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.mean(xs)) if xs else float("nan")


def summarize(records: Sequence[Mapping], elapsed_s: Optional[float] = None) -> dict:
    """All metrics over ``records`` (see module docstring); values in %, mm, links, 1/s."""
    n = len(records)
    ok = [r for r in records if r["passed"]]
    pairs = defaultdict(bool)
    for r in records:
        pairs[(r["object"], round(float(r["size"]), 6))] |= bool(r["passed"])
    out = {
        "attempts": n,
        "successes": len(ok),
        "GSR": 100.0 * len(ok) / n if n else float("nan"),
        "OSR": 100.0 * sum(pairs.values()) / len(pairs) if pairs else float("nan"),
        "CDC_mm": _nanmean([1e3 * cdc(r.get("group_distances", {})) for r in ok]),
        "CLN": _nanmean([float(cln(r.get("contact_links", []))) for r in ok]),
        "PD_mm": _nanmean([1e3 * float(r.get("ho_penetration_m", float("nan"))) for r in ok]),
        "PD_self_mm": _nanmean([1e3 * float(r.get("hh_penetration_m", float("nan")))
                                for r in ok]),
    }
    posed = [r for r in ok if r.get("root_pos") is not None]
    out["Div"] = (diversity([r["root_pos"] for r in posed], [r["root_quat"] for r in posed],
                            [r["joints"] for r in posed]) if posed else float("nan"))
    if elapsed_s:
        out["attempts_per_s"] = n / elapsed_s
        out["successes_per_s"] = len(ok) / elapsed_s
    return out


BREAKDOWNS = ("object", "size", "template", "category")


def summarize_by(records: Sequence[Mapping], elapsed_s: Optional[float] = None) -> dict:
    """Metrics in aggregate and per :data:`BREAKDOWNS` key: object, size, template (the grasp
    type) and template category (speed only in aggregate)."""
    out = {"all": summarize(records, elapsed_s)}
    for key in BREAKDOWNS:
        groups = defaultdict(list)
        for r in records:
            groups[str(r.get(key, ""))].append(r)
        out[f"by_{key}"] = {k: summarize(v) for k, v in sorted(groups.items())}
    return out


def _fmt(x, nd=1):
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def markdown_table(rows: Mapping[str, Mapping]) -> str:
    """Table I layout: method/group | GSR | OSR | CDC | CLN | PD | Div | speed."""
    lines = ["| method | GSR (%) | OSR (%) | CDC (mm) | CLN | PD (mm) | PD self (mm) | Div (%) "
             "| attempts/s | successes/s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, m in rows.items():
        lines.append(
            f"| {name} | {_fmt(m.get('GSR'))} | {_fmt(m.get('OSR'))} | {_fmt(m.get('CDC_mm'), 2)} "
            f"| {_fmt(m.get('CLN'))} | {_fmt(m.get('PD_mm'), 2)} | {_fmt(m.get('PD_self_mm'), 2)} "
            f"| {_fmt(m.get('Div'))} | {_fmt(m.get('attempts_per_s'), 2)} "
            f"| {_fmt(m.get('successes_per_s'), 2)} |")
    return "\n".join(lines) + "\n"


def write_report(records: Sequence[Mapping], out_dir: str | Path, name: str = "method",
                 elapsed_s: Optional[float] = None) -> dict:
    """Write ``metrics.json`` and ``metrics.md`` (aggregate row + per :data:`BREAKDOWNS` key)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarize_by(records, elapsed_s)
    (out_dir / "metrics.json").write_text(json.dumps(summary, indent=2, default=float))
    md = [f"## {name}\n", markdown_table({name: summary["all"]})]
    for key in BREAKDOWNS:
        md.append(f"\n### by {key}\n")
        md.append(markdown_table(summary[f"by_{key}"]))
    (out_dir / "metrics.md").write_text("".join(md))
    return summary

"""The metrics (GSR, OSR, CDC, CLN, PD, Div as the GraspADMM paper defines them) on hand-made cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjx_graspadmm import metrics, rotations


def test_cdc_and_cln():
    assert metrics.cdc({"ff": 1e-4, "th": 3e-4}) == pytest.approx(2e-4)
    assert metrics.cdc({"ff": 1e-4}) == 0.0  # fewer than two fingers
    assert metrics.cdc({"ff": -1e-4, "th": 2e-4}) == pytest.approx(2e-4)  # clipped at 0
    assert metrics.cln(["ff_tip", "th_tip", "ff_tip"]) == 2


def test_diversity():
    q = np.tile([1.0, 0, 0, 0], (5, 1))
    assert metrics.diversity(np.zeros((5, 3)), q, np.zeros((5, 4))) == 100.0
    # Variation along a single coordinate only: one non-zero eigenvalue.
    pos = np.zeros((5, 3)); pos[:, 0] = np.arange(5)
    assert metrics.diversity(pos, q, np.zeros((5, 4))) == pytest.approx(100.0)
    # Isotropic variation over d = 3 + 3 + 4 dimensions tends to 100 / d.
    rng = np.random.default_rng(0)
    n = 20000
    aa = rng.normal(0, 0.1, (n, 3))
    ang = np.linalg.norm(aa, axis=1, keepdims=True)
    quat = np.concatenate([np.cos(ang / 2), np.sin(ang / 2) * aa / ang], 1)
    div = metrics.diversity(rng.normal(0, 0.1, (n, 3)), quat, rng.normal(0, 0.1, (n, 4)))
    assert div == pytest.approx(10.0, abs=1.0)
    assert np.allclose(rotations.axis_angle_np(quat[:3]), aa[:3], atol=1e-9)


def _rec(obj, size, passed, gd=None, links=(), pd=0.0, x=0.0):
    return {"object": obj, "size": size, "template": "pinch", "passed": passed,
            "group_distances": gd or {}, "contact_links": list(links), "ho_penetration_m": pd,
            "hh_penetration_m": 0.0, "root_pos": [x, 0, 0], "root_quat": [1, 0, 0, 0],
            "joints": [0.0, 0.0]}


def test_summary_and_report(tmp_path):
    recs = [_rec("a", 0.05, True, {"ff": 1e-4, "th": 3e-4}, ["ff_tip", "th_tip"], 1e-3, 0.0),
            _rec("a", 0.05, False),
            _rec("a", 0.08, False),
            _rec("b", 0.05, True, {"ff": 0.0, "th": 0.0}, ["ff_tip", "th_tip", "palm"], 0.0, 1.0)]
    s = metrics.summarize(recs, elapsed_s=2.0)
    assert s["GSR"] == pytest.approx(50.0)
    assert s["OSR"] == pytest.approx(100 * 2 / 3)
    assert s["CDC_mm"] == pytest.approx(0.1)  # mean of 0.2 and 0.0 over successes
    assert s["CLN"] == pytest.approx(2.5)
    assert s["PD_mm"] == pytest.approx(0.5)
    assert s["Div"] == pytest.approx(100.0)  # the successes differ along one axis only
    assert s["attempts_per_s"] == 2.0 and s["successes_per_s"] == 1.0
    out = metrics.write_report(recs, tmp_path, name="test", elapsed_s=2.0)
    assert out["by_object"]["a"]["GSR"] == pytest.approx(100 / 3)
    assert json.loads((tmp_path / "metrics.json").read_text())["all"]["successes"] == 2
    md = (tmp_path / "metrics.md").read_text()
    assert "| test | 50.0 | 66.7 | 0.10 |" in md


def test_type_aware_breakdown_by_template_and_category(tmp_path):
    """Stats per grasp type (template) and per taxonomy category: 2 power types and 1
    precision type, 5 attempts -> power GSR 2/3, precision 1/2, per-type GSR exact."""
    recs = [_rec("a", 0.05, p, x=float(i)) for i, p in enumerate([True, True, False, True, False])]
    kinds = [("1_Large_Diameter", "power"), ("2_Small_Diameter", "power"),
             ("2_Small_Diameter", "power"), ("24_Tip_Pinch", "precision"),
             ("24_Tip_Pinch", "precision")]
    for r, (t, c) in zip(recs, kinds):
        r.update(template=t, category=c)
    out = metrics.write_report(recs, tmp_path, name="typed")
    assert {k: v["GSR"] for k, v in out["by_category"].items()} == pytest.approx(
        {"power": 200 / 3, "precision": 50.0})
    assert {k: v["attempts"] for k, v in out["by_template"].items()} == {
        "1_Large_Diameter": 1, "2_Small_Diameter": 2, "24_Tip_Pinch": 2}
    assert "### by category" in (tmp_path / "metrics.md").read_text()

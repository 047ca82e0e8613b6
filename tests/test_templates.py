"""Grasp templates: the project's Allegro set, the Dexonomy loader, and named errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import yaml

from mjx_graspadmm.assets.hands import load_hand
from mjx_graspadmm.assets.templates import (TemplateError, load_dexonomy_templates,
                                            load_template, load_templates, stack_templates)


@pytest.fixture(scope="module")
def hand():
    return load_hand("allegro_right")


def worst_self_contact(model, data, joints) -> float:
    """Smallest contact distance (m; negative = penetration, 0 when none) of the hand at
    ``joints`` (``model`` with its geom margins as the caller set them)."""
    data.qpos[:] = joints
    mujoco.mj_forward(model, data)
    return min([data.contact[i].dist for i in range(data.ncon)], default=0.0)


def _contact_world(hand, model, data, t):
    data.qpos[:] = t.joints
    mujoco.mj_kinematics(model, data)
    pts, nrm = [], []
    for b, p, n in zip(t.contact_bodies, t.contact_points, t.contact_normals):
        R = data.body(b).xmat.reshape(3, 3)
        pts.append(data.body(b).xpos + R @ p)
        nrm.append(R @ n)
    return np.array(pts), np.array(nrm)


def test_builtin_allegro_templates(hand):
    ts = load_templates(hand)
    names = {t.name for t in ts}
    # Type-unaware fingertip grasps: 2, 3, 4 fingers x small / mid / large, plus a power grasp.
    assert {f"fingertip_{k}_{s}" for k in (2, 3, 4) for s in ("small", "mid", "large")} <= names
    assert any(t.category == "power" and "palm" in t.required_groups for t in ts)
    model = hand.model()
    model.geom_margin[:] = 0.0
    data = mujoco.MjData(model)
    for t in ts:
        # Every template pose is free of hand self-penetration.
        assert worst_self_contact(model, data, t.joints) > -1e-4, t.name
    for t in ts:
        if not t.name.startswith("fingertip"):
            continue
        # Pads oppose the thumb: the thumb pad's normal and the fingers' mean pad normal are
        # opposed (cos < -0.5, i.e. within 60° of anti-parallel), and the thumb pad faces the fingers (cos > 0.7).
        p, n = _contact_world(hand, model, data, t)
        finger_normal = n[:-1].mean(axis=0)
        assert n[-1] @ finger_normal / np.linalg.norm(finger_normal) < -0.5, t.name
        to_fingers = p[:-1].mean(axis=0) - p[-1]
        assert n[-1] @ to_fingers / np.linalg.norm(to_fingers) > 0.7, t.name
    # Apertures grow small < mid < large (thumb pad to the fingers' mean pad).
    for k in (2, 3, 4):
        gap = []
        for s in ("small", "mid", "large"):
            t = next(t for t in ts if t.name == f"fingertip_{k}_{s}")
            p, _ = _contact_world(hand, model, data, t)
            gap.append(np.linalg.norm(p[:-1].mean(axis=0) - p[-1]))
        assert gap[0] < gap[1] < gap[2], (k, gap)


def test_paper_profile_is_the_4_fingertip_templates(hand):
    """The quality benches' template profile (``bench.common.PAPER_TEMPLATES``) selects the 5
    built-in 4-finger fingertip templates (small ... xxlarge) and nothing else; each needs the
    index, middle, ring and thumb tips, like Dexonomy's Allegro fingertip templates (the paper's
    setting; with the 2- and 3-finger ones too the CPU subset measured 53.6 % against 60.4 %)."""
    from bench.common import PAPER_TEMPLATES

    ts = load_templates(hand, names=PAPER_TEMPLATES.split(","))
    assert sorted(t.name for t in ts) == sorted(
        f"fingertip_4_{s}" for s in ("small", "mid", "large", "xlarge", "xxlarge"))
    for t in ts:
        assert sorted(t.required_groups) == ["ff", "mf", "rf", "th"], t.name
        assert t.num_contacts == 4, t.name


def test_stack_pads_and_masks(hand):
    ts = load_templates(hand)
    s = stack_templates(ts, hand)
    m = max(t.num_contacts for t in ts)
    assert s.points.shape == (len(ts), m, 3) and s.mask.sum() == sum(t.num_contacts for t in ts)
    assert s.joints.shape == (len(ts), 16)
    two = s.names.index("fingertip_2_mid")
    assert s.required[two].sum() == 2  # ff and th
    assert np.all(s.points[~s.mask] == 0)


def test_dexonomy_loader_reads_all_allegro_templates(hand, shared_data):
    folder = shared_data / "templates" / "dexonomy" / "allegro"
    n_files = len(list((folder / "raw_anno").glob("*.yaml")))
    ts = load_dexonomy_templates(folder, hand)
    assert len(ts) == n_files == 11
    by_name = {t.name: t for t in ts}
    assert by_name["dexonomy_fingertip_mid"].category == "fingertip"
    assert by_name["dexonomy_1_Large_Diameter"].category == "power"
    assert "palm" in by_name["dexonomy_1_Large_Diameter"].required_groups
    # 10_Power_Disk: 6 keypoint contacts + 1 explicit thumb contact + 3 palm points.
    assert by_name["dexonomy_10_Power_Disk"].num_contacts == 10
    assert stack_templates(ts, hand).mask.shape[1] == 13  # 18_Extension_Type has the most


def _write(tmp_path, **doc):
    base = {"name": "t", "category": "fingertip", "joints": [0.3] * 12 + [0.9, 0.3, 0.3, 0.3],
            "contacts": [{"candidate": "ff_tip_pad"}, {"candidate": "th_tip_pad"}]}
    base.update(doc)
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(base))
    return p


@pytest.mark.parametrize("doc, field", [
    ({"joints": [0.0] * 15}, "joints"),
    ({"joints": [3.0] * 16}, "joints"),
    ({"category": "magic"}, "category"),
    ({"contacts": [{"candidate": "ff_nail"}]}, r"contacts\[0\]"),
    ({"contacts": [{"body": "ff_tip", "point": [0, 0], "normal": [1, 0, 0]}]},
     r"contacts\[0\]\.point"),
    ({"required_groups": ["rf"]}, "required_groups"),
    ({"colour": "red"}, "colour"),
])
def test_template_errors_name_file_and_field(tmp_path, hand, doc, field):
    with pytest.raises(TemplateError, match=rf"t\.yaml: {field}"):
        load_template(_write(tmp_path, **doc), hand)

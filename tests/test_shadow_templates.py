"""The project's Shadow hand templates (scenes/templates/shadow_right/, made by
scenes/templates/design_shadow.py, one per Feix GRASP-taxonomy type) and Dexonomy's Shadow
annotations through the same loader."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from mjx_graspadmm.assets.hands import load_hand
from mjx_graspadmm.assets.templates import (FEIX_CATEGORIES, TEMPLATES_DIR, load_templates,
                                            stack_templates)
from tests.test_templates import _contact_world, worst_self_contact

# Every contact normal of a template points within this angle of the centre fitted to its
# contacts (a sphere's centre, or a cylinder's axis). The designs' worst is 25.5° (5_Light_Tool:
# proximal and middle phalanges round a 2.5 cm handle), then 15.9° (20_Writing_Tripod) and
# 15.2° (2_Small_Diameter); their design fit errors are <= 5.7 mm.
MAX_NORMAL_ANGLE_DEG = 30.0
# |J1 - J2| of the tendon-coupled joints (the designs tie them exactly).
MAX_COUPLED_GAP = 0.1
# Hand self-penetration allowed at a template pose (CPU MuJoCo, no margin).
MAX_SELF_PENETRATION = 5e-4


@pytest.fixture(scope="module")
def hand():
    return load_hand("shadow_right")


@pytest.fixture(scope="module")
def templates(hand):
    return load_templates(hand)


def _world_contacts(model, data, t):
    return _contact_world(None, model, data, t)   # the Allegro tests' helper, hand-agnostic


def _nearest_point(p, n, proj=np.eye(3)):
    """The point nearest every line p_i + t n_i (within the subspace ``proj``), pulled weakly
    towards the contacts' mean where the lines leave it free (two opposed contacts)."""
    A = sum(proj - np.outer(v, v) for v in n)
    b = sum((proj - np.outer(v, v)) @ x for x, v in zip(p, n))
    eps = 1e-6 * np.trace(A)
    return np.linalg.solve(A + eps * np.eye(3), b + eps * p.mean(0))


def _angles(n, to_centre):
    to_centre = to_centre / np.linalg.norm(to_centre, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(n * to_centre, axis=1), -1, 1)))


def normal_angles(p, n):
    """Per contact, the angle (deg) between its normal and the direction to the fitted centre:
    the best of a sphere (common centre) and a cylinder (an axis across the normals, the
    direction taken perpendicular to it)."""
    best = _angles(n, _nearest_point(p, n) - p)
    _, vecs = np.linalg.eigh(n.T @ n)
    # Axis candidates: the plane of directions the normals cross least, every 2 degrees.
    for a in np.radians(np.arange(0, 180, 2)):
        u = np.cos(a) * vecs[:, 0] + np.sin(a) * vecs[:, 1]
        P = np.eye(3) - np.outer(u, u)
        n_in = n @ P
        n_in /= np.maximum(np.linalg.norm(n_in, axis=1, keepdims=True), 1e-12)
        c = _nearest_point(p @ P, n_in, P)
        a = _angles(n, (c - p) @ P)
        if a.max() < best.max():
            best = a
    return best


def test_shadow_templates_cover_the_three_categories(hand, templates):
    assert load_templates(hand, folder=TEMPLATES_DIR / "shadow_right")  # the default folder
    names = [t.name for t in templates]
    assert len(names) == len(set(names)) >= 12
    for t in templates:
        m = re.fullmatch(r"(\d+)_[A-Z][A-Za-z0-9]*(_[A-Za-z0-9]+)*", t.name)
        assert m, t.name  # <feix number>_<Type_Name>
        assert t.category == FEIX_CATEGORIES[int(m.group(1))], t.name
        assert (TEMPLATES_DIR / "shadow_right" / "pictures" / f"{t.name}.png").is_file(), t.name
    for cat in ("power", "intermediate", "precision"):
        assert sum(t.category == cat for t in templates) >= 3, cat
    # Power types wrap the palm; every type requires exactly the groups it touches.
    for t in templates:
        touched = {hand.group_of_body(b) for b in t.contact_bodies}
        assert set(t.required_groups) == touched, t.name
        if t.category == "power":
            assert "palm" in t.required_groups, t.name
    s = stack_templates(templates, hand)
    assert s.joints.shape == (len(templates), 22) and s.categories == tuple(
        t.category for t in templates)


def test_shadow_template_joints_in_limits_and_coupled(hand, templates):
    lo, hi = hand.joint_ranges[:, 0], hand.joint_ranges[:, 1]
    assert hand.actuation.couplings
    for t in templates:
        assert np.all(t.joints >= lo) and np.all(t.joints <= hi), t.name
        for a, b in hand.actuation.couplings:
            assert abs(t.joints[a] - t.joints[b]) <= MAX_COUPLED_GAP, (t.name, a, b)


def test_shadow_template_normals_point_at_a_centre(hand, templates):
    model = hand.model()
    data = mujoco.MjData(model)
    for t in templates:
        p, n = _world_contacts(model, data, t)
        angles = normal_angles(p, n)
        assert angles.max() <= MAX_NORMAL_ANGLE_DEG, (t.name, np.round(angles, 1))


def test_shadow_template_poses_free_of_self_penetration(hand, templates):
    model = hand.model()
    model.geom_margin[:] = 0.0
    data = mujoco.MjData(model)
    for t in templates:
        worst = worst_self_contact(model, data, t.joints)
        assert worst > -MAX_SELF_PENETRATION, (t.name, worst)


def test_dexonomy_shadow_annotations_load_through_run_templates(hand, shared_data):
    """``run.templates=<folder with raw_anno/>`` (load_templates) reads every Dexonomy Shadow
    type; Feix numbers give the categories (18_Extensior_Type is Dexonomy's spelling)."""
    folder = shared_data / "templates" / "dexonomy" / "shadow"
    n_files = len(list((folder / "raw_anno").glob("*.yaml")))
    ts = load_templates(hand, folder=folder)
    assert len(ts) == n_files >= 33
    cat = {t.name: t.category for t in ts}
    assert cat["dexonomy_1_Large_Diameter"] == cat["dexonomy_18_Extensior_Type"] == "power"
    assert cat["dexonomy_16_Lateral"] == cat["dexonomy_23_Adduction_Grip"] == "intermediate"
    assert cat["dexonomy_14_Tripod"] == cat["dexonomy_24_Tip_Pinch"] == "precision"
    assert cat["dexonomy_fingertip_large"] == "fingertip"
    feix = [t for t in ts if t.name.split("_")[1].isdigit()]
    assert len(feix) == 33
    assert sorted({t.category for t in feix}) == ["intermediate", "power", "precision"]
    assert stack_templates(ts, hand).mask.shape[0] == n_files


def test_render_hand_pose_draws_the_pose_and_its_contacts(hand, templates, tmp_path):
    """The template pictures' renderer (matplotlib, no OpenGL): a px x px RGB picture, not
    blank, with the green contact markers on it."""
    import matplotlib.image

    from mjx_graspadmm.render import render_hand_pose

    t = templates[0]
    model = hand.model()
    p, _ = _world_contacts(model, mujoco.MjData(model), t)
    path = render_hand_pose(hand, t.joints, tmp_path / "t.png", p, px=120)
    img = matplotlib.image.imread(path)[..., :3]
    assert img.shape == (120, 120, 3) and img.std() > 0.05
    green = (img[..., 1] > 0.6) & (img[..., 0] < 0.4) & (img[..., 2] < 0.4)
    assert green.sum() > 3


@pytest.mark.parametrize("hand_name, templates, selection, count", [
    ("shadow_right", "", "per_category", 19), ("allegro_right", "fingertip_4", "pooled", 5)])
def test_auto_templates_and_selection_follow_the_hand(hand_name, templates, selection, count,
                                                      tmp_path):
    """run.templates=auto is the hand spec's `templates` (Shadow: all 19 types, type-aware, so
    init.selection=auto gives each category, then each type, its share; Allegro: the paper's 4-fingertip ones,
    pooled), and the saved config names what ran."""
    from mjx_graspadmm.assets.procedural import builtin_object
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline
    cfg = load_config(None, [f"run.hand={hand_name}", f"run.output={tmp_path / 'run'}",
                             "templates.bootstrap=false"])
    assert cfg.run.templates == "auto" and cfg.init.selection == "auto"
    pipe = Pipeline(cfg, objects=[builtin_object("box")])
    assert pipe.cfg.run.templates == templates and pipe.cfg.init.selection == selection
    assert len(pipe.templates.names) == count


def test_allegro_runs_type_aware_with_its_dexonomy_annotations(shared_data, tmp_path):
    """run.templates=<Dexonomy's Allegro folder>: its 11 types load (power, intermediate,
    precision and a fingertip one), so init.selection=auto shares the attempts per category."""
    from mjx_graspadmm.assets.procedural import builtin_object
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline
    folder = shared_data / "templates" / "dexonomy" / "allegro"
    cfg = load_config(None, [f"run.templates={folder}", f"run.output={tmp_path / 'run'}",
                             "templates.bootstrap=false"])
    pipe = Pipeline(cfg, objects=[builtin_object("box")])
    assert len(pipe.templates.names) == 11 and pipe.cfg.init.selection == "per_category"
    assert {"power", "precision", "fingertip"} <= set(pipe.templates.categories)

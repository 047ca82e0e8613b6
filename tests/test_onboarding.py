"""Onboarding a hand from its MJCF alone (``python -m mjx_graspadmm.hand``), on the MuJoCo
Menagerie LEAP, Allegro and Shadow models in ../shared/data/hands (skipped when absent).

LEAP goes the whole way, as a new user would, with the generated files unedited: ``init
--capsules`` -> ``check`` -> a 4-attempt run on a built-in object. The Menagerie Allegro and
Shadow get their draft specs checked (groups, candidates, couplings, re-rooting).
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from mjx_graspadmm import hand as hand_cli
from mjx_graspadmm.assets.hands import load_hand
from tests.conftest import REPO_ROOT

HANDS = REPO_ROOT.parent / "shared" / "data" / "hands"
LEAP = HANDS / "leap_hand" / "right_hand.xml"

needs_leap = pytest.mark.skipif(not LEAP.is_file(), reason="shared LEAP hand model absent")


@pytest.fixture(scope="module")
def leap(tmp_path_factory):
    out = tmp_path_factory.mktemp("leap")
    assert hand_cli.main(["init", str(LEAP), "--out", str(out), "--capsules",
                          "--apertures", "mid", "--design-starts", "2"]) == 0
    return out


@pytest.fixture(scope="module")
def leap_mixed(tmp_path_factory):
    out = tmp_path_factory.mktemp("leap_mixed")
    assert hand_cli.main(["init", str(LEAP), "--out", str(out), "--capsules", "--primitives",
                          "mixed", "--apertures", "mid", "--design-starts", "2"]) == 0
    return out


@needs_leap
def test_leap_mixed_fit_is_within_2_mm_and_loads(leap_mixed):
    """``init --capsules --primitives mixed`` on the whole hand: the hand-mean deviation of the
    original surface from the fit at most 2 mm (measured 1.14 mm; one capsule per link 2.61),
    10 capsules and 19 boxes, no overlap of fitted links at the open pose, and the spec loads
    unedited with its groups and candidates (4 fingers of 4 bodies + the palm, a pad per
    fingertip, 6 palm points)."""
    report = json.loads((leap_mixed / "fit.json").read_text())
    assert report["mean_mm"] <= 2.0 and len(report["links"]) == 17
    assert report["geoms"] == {"capsule": 10, "box": 19}
    assert report["excluded_pairs_fitted_only"] == []
    hand = load_hand(spec=leap_mixed / "leap_hand.yaml")
    assert {g: len(b) for g, b in hand.groups.items()} == {"if": 4, "mf": 4, "rf": 4, "th": 4,
                                                          "palm": 1}
    tips = [c for c in hand.candidate_names if c.endswith("_tip_pad")]
    palm = [c for c in hand.candidate_names if c.startswith("palm_")]
    assert (len(tips), len(palm)) == (4, 6)
    assert hand_cli.self_contacts(hand) == []


@needs_leap
def test_leap_init_writes_a_spec_that_loads_with_its_groups_and_candidates(leap):
    """The draft loads unedited: 4 fingers of 4 bodies + the palm, 16 joints in qpos order, one
    pad per fingertip and 6 palm points on the fitted model's surface (within the loader's 2 mm),
    the original model named for validation (it overlaps nowhere at the open pose, so no copy
    is needed), the fitted model with the 3 finger-base / middle-link overlaps its capsules
    have at the open pose excluded, 3 fingertip templates (k = 2, 3, 4); the evaluation drives
    it with the Menagerie LEAP's own actuator gains (kp 3, kv 0.01), as DexGraspBench does."""
    hand = load_hand(spec=leap / "leap_hand.yaml")
    assert (hand.actuation.kp, hand.actuation.kv) == (3.0, 0.01)
    assert {g: len(b) for g, b in hand.groups.items()} == {"if": 4, "mf": 4, "rf": 4, "th": 4,
                                                          "palm": 1}
    assert hand.num_joints == 16 and hand.joint_names[0] == "if_mcp"
    tips = [c for c in hand.candidate_names if c.endswith("_tip_pad")]
    palm = [c for c in hand.candidate_names if c.startswith("palm_")]
    assert (len(tips), len(palm)) == (4, 6)
    assert hand.mjcf_path.name == "leap_hand_capsules.xml"
    assert hand.validation_mjcf == LEAP.resolve()
    orig = mujoco.MjModel.from_xml_path(str(LEAP))
    fitted = mujoco.MjModel.from_xml_path(str(hand.mjcf_path))
    assert hand_cli.self_contacts(hand) == [] and fitted.nexclude == orig.nexclude + 3
    assert sorted(p.stem for p in (leap / "templates").glob("*.yaml")) == [
        "fingertip_2_mid", "fingertip_3_mid", "fingertip_4_mid"]


@needs_leap
def test_leap_capsule_model_keeps_kinematics_and_inertia_and_reports_its_fit(leap):
    """The fitted model: the original's bodies, joints, masses and inertias (to 1e-9); one
    capsule per link and a box palm; the hand-mean deviation of the original surface from the
    fit at most 3 mm (measured 2.61 mm: one capsule cannot follow LEAP's boxy brackets, see
    bench/RESULTS.md; the issue asks 2 mm)."""
    fit = mujoco.MjModel.from_xml_path(str(leap / "leap_hand_capsules.xml"))
    orig = mujoco.MjModel.from_xml_path(str(LEAP))
    assert [fit.body(i).name for i in range(fit.nbody)] == \
        [orig.body(i).name for i in range(orig.nbody)]
    assert np.allclose(fit.body_mass, orig.body_mass, atol=1e-9)
    assert np.allclose(fit.body_inertia, orig.body_inertia, atol=1e-9)
    assert np.allclose(fit.jnt_range, orig.jnt_range)
    collide = [g for g in range(fit.ngeom) if fit.geom_contype[g] or fit.geom_conaffinity[g]]
    kinds = [int(fit.geom_type[g]) for g in collide]
    assert kinds.count(int(mujoco.mjtGeom.mjGEOM_CAPSULE)) == 16
    assert kinds.count(int(mujoco.mjtGeom.mjGEOM_BOX)) == 1
    report = json.loads((leap / "fit.json").read_text())
    assert len(report["links"]) == 17
    assert report["excluded_pairs"] == []
    assert report["excluded_pairs_fitted_only"] == [["if_bs", "if_md"], ["mf_bs", "mf_md"],
                                                    ["rf_bs", "rf_md"]]
    assert report["mean_mm"] <= 3.0 and report["links"]["if_px"]["mean_mm"] <= 2.0


@needs_leap
def test_mixed_fit_follows_leap_boxes_and_dexonomy_keypoints():
    """``--primitives mixed`` on three LEAP links: the servo housing (one box in the original)
    matched exactly (mean < 0.05 mm), the middle link's 5-box bracket within 1 mm mean by two
    primitives (measured 0.73 mm; one capsule 3.27), the distal link within 1.6 mm (1.42;
    one capsule 2.20). Dexonomy's own LEAP fingertip keypoint (its keypoint.yaml, a point on
    the pad in the same body frame) lies within 1 mm of the mixed fit (0.84 mm) and over 3 mm
    from the single capsule (3.82 mm)."""
    from mjx_graspadmm.assets import capsule_fit

    model = mujoco.MjModel.from_xml_path(str(LEAP))
    fits = {n: capsule_fit.fit_body(model, model.body(n).id, False, "mixed")
            for n in ("if_px", "if_md", "if_ds")}
    assert fits["if_px"].kinds == "box" and fits["if_px"].mean_mm < 0.05
    assert len(fits["if_md"].geoms) == 2 and fits["if_md"].mean_mm <= 1.0
    assert fits["if_ds"].mean_mm <= 1.6
    keypoint = HANDS.parent / "templates" / "dexonomy" / "leap" / "keypoint.yaml"
    if keypoint.is_file():
        import yaml

        pad = np.asarray(yaml.safe_load(keypoint.read_text())["if_ds"][0][:3])[None]
        capsule = capsule_fit.fit_body(model, model.body("if_ds").id, False, "capsule")
        assert abs(capsule_fit.union_sdf(fits["if_ds"].geoms, pad)[0]) < 1e-3
        assert abs(capsule_fit.union_sdf(capsule.geoms, pad)[0]) > 3e-3


@needs_leap
def test_dexonomy_leap_templates_load_for_the_onboarded_hand(leap):
    """Dexonomy's own LEAP annotations (raw_anno/, keypoint.yaml; ``run.templates=<folder>``)
    load for the spec ``init`` wrote, with no body-name map: Dexonomy names the Menagerie's
    bodies. 3 templates: two four-finger fingertip grasps and 4_Adducted_Thumb (power, palm
    included)."""
    from mjx_graspadmm.assets.templates import load_templates

    folder = HANDS.parent / "templates" / "dexonomy" / "leap"
    if not folder.is_dir():
        pytest.skip("Dexonomy LEAP templates absent")
    hand = load_hand(spec=leap / "leap_hand.yaml")
    got = {t.name: (t.category, tuple(t.required_groups)) for t in load_templates(hand, folder)}
    assert got == {
        "dexonomy_4_Adducted_Thumb": ("power", ("if", "mf", "rf", "th", "palm")),
        "dexonomy_fingertip_large": ("fingertip", ("if", "mf", "rf", "th")),
        "dexonomy_fingertip_mid": ("fingertip", ("if", "mf", "rf", "th"))}


@needs_leap
def test_leap_check_and_a_four_attempt_run(leap_mixed, tmp_path):
    """init -> check -> run on the mixed fit: ``hand check`` passes and draws its picture; a
    4-attempt run on the built-in sphere refines on the fitted capsules and boxes, validates on
    the original LEAP geometry and records a verdict for every attempt (about 4.5 min on 2
    cores; 3 min on the one-capsule fit)."""
    leap = leap_mixed
    from mjx_graspadmm import dataset as ds
    from mjx_graspadmm.assets.procedural import builtin_object
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline

    png = tmp_path / "leap.png"
    assert hand_cli.main(["check", str(leap / "leap_hand.yaml"), "--worlds", "0",
                          "--png", str(png)]) == 0
    assert png.stat().st_size > 1000
    cfg = load_config(None, [
        f"run.hand={leap / 'leap_hand.yaml'}", f"run.output={tmp_path / 'run'}",
        "init.hypotheses=64", "init.attempts=4", "init.surface_points=64",
        "init.align_steps=20", "objects.sizes=[0.1]", "run.scale=full", "run.progress=false",
        "admm.batch_size=4", "templates.bootstrap=false", "validate.workers=1"])
    Pipeline(cfg, objects=[builtin_object("sphere")]).run()
    (unit,) = ds.find_units(tmp_path / "run")
    z = ds.load_unit(unit)
    assert len(z["stage"]) == 4 and all(str(s) for s in z["stage"])
    assert set(map(str, z["template_names"])) <= {"fingertip_2_mid", "fingertip_3_mid",
                                                  "fingertip_4_mid"}


@pytest.mark.parametrize("folder, groups, couplings", [
    ("wonik_allegro", {"ff": 5, "mf": 5, "rf": 5, "th": 5, "palm": 1}, 0),
    ("shadow_hand", {"ff": 4, "mf": 4, "rf": 4, "lf": 5, "th": 5, "palm": 1}, 4)])
def test_menagerie_drafts(folder, groups, couplings, tmp_path):
    """The Menagerie Allegro (tip bodies without joints) and Shadow (a forearm and two wrist
    joints above the palm, J1 + J2 on tendons) draft into specs that load: their groups, a pad
    per finger, at least 4 palm points, the Shadow re-rooted at rh_palm with 22 joints and its 4
    tendon couplings read off its actuators; their gains left to ``scene.eval_kp`` (the
    Allegro's bare kp 1 has no kv, the Shadow's differ per joint, 0.4 to 10)."""
    from mjx_graspadmm.assets.hand_draft import draft_spec
    from mjx_graspadmm.assets.link_geometry import hand_layout
    from mjx_graspadmm.grasp_io import reroot_mjcf

    xml = HANDS / folder / "right_hand.xml"
    if not xml.is_file():
        pytest.skip(f"shared {folder} model absent")
    original = mujoco.MjModel.from_xml_path(str(xml))
    lay = hand_layout(original, str(xml))
    base = xml
    if lay.above or lay.dropped_joints:
        base = reroot_mjcf(xml, original.body(lay.palm).name, tmp_path / "r.xml",
                           remove_joints=lay.dropped_joints)
    draft = draft_spec(mujoco.MjModel.from_xml_path(str(base)), folder, str(base), str(base),
                       actuation_model=original)
    spec = tmp_path / f"{folder}.yaml"
    spec.write_text(hand_cli.spec_text(draft, ["test"]))
    hand = load_hand(spec=spec)
    assert {g: len(b) for g, b in hand.groups.items()} == groups
    assert sum(c.endswith("_tip_pad") for c in hand.candidate_names) == len(groups) - 1
    assert sum(c.startswith("palm_") for c in hand.candidate_names) >= 4
    assert len(hand.actuation.couplings) == couplings
    assert (hand.actuation.kp, hand.actuation.kv) == (None, 0.0)
    assert draft.thumb == "th"
    if folder == "shadow_hand":
        assert hand.root_body == "rh_palm" and hand.num_joints == 22


def test_init_names_bad_input(tmp_path, capsys):
    """A missing MJCF, one that does not compile and one with no fingers (a single jointed
    chain) stop ``hand init`` with exit code 2 and a message naming the file and the problem,
    before anything is written."""
    one_chain = tmp_path / "arm.xml"
    one_chain.write_text("""<mujoco><worldbody><body name="base"><geom size="0.01"/>
      <body name="link"><joint name="j" range="-1 1"/><geom size="0.01"/></body>
      </body></worldbody></mujoco>""")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body></mujoco>")
    for xml, message in ((tmp_path / "nope.xml", "file not found"),
                         (broken, "does not compile"),
                         (one_chain, "no body has two or more jointed child chains")):
        out = tmp_path / f"out_{xml.stem}"
        assert hand_cli.main(["init", str(xml), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert str(xml) in err and message in err
        assert not out.exists()

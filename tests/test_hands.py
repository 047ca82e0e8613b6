"""The built-in Allegro hand against the MuJoCo Menagerie reference, and spec checking."""

from __future__ import annotations

import shutil

import mujoco
import numpy as np
import pytest
import yaml

from mjx_graspadmm.assets.hands import HANDS_DIR, HandError, load_hand
from tests.conftest import pose_models

MENAGERIE_ALLEGRO = "hands/wonik_allegro/right_hand.xml"


@pytest.fixture(scope="module")
def allegro():
    return load_hand("allegro_right")


def test_builtin_allegro_spec(allegro):
    assert allegro.num_joints == 16
    assert set(allegro.groups) == {"ff", "mf", "rf", "th", "palm"}
    # Contact candidates on tips, phalanges and palm: fingertip and power grasps expressible.
    bodies = set(allegro.candidate_bodies)
    for finger in ("ff", "mf", "rf", "th"):
        assert {f"{finger}_tip", f"{finger}_proximal", f"{finger}_medial"} <= bodies
    assert "palm" in bodies
    assert np.allclose(np.linalg.norm(allegro.candidate_normals, axis=1), 1.0, atol=1e-6)


def test_primitive_collision_geometry_only():
    """The all-capsule Allegro (allegro_right_capsules): capsule links and tips, a box palm."""
    m = load_hand("allegro_right_capsules").model()
    types = {mujoco.mjtGeom(t).name for t in m.geom_type}
    assert types <= {"mjGEOM_CAPSULE", "mjGEOM_BOX"} and m.nmesh == 0
    finger_geoms = [m.geom(g).name for g in range(m.ngeom) if m.geom(g).name != "palm"]
    assert all(m.geom(n).type == mujoco.mjtGeom.mjGEOM_CAPSULE for n in finger_geoms)
    assert 0.5 < m.body_mass.sum() < 0.8  # kg; the real hand's links weigh ~0.64 kg
    assert np.all(m.body_inertia[1:] > 0)


@pytest.mark.parametrize("name", ["allegro_right", "allegro_right_capsules"])
def test_forward_kinematics_match_menagerie_within_1mm(name, shared_data):
    """200 random joint configurations: every link frame and fingertip within 1 mm."""
    ours = load_hand(name).model()
    ref = mujoco.MjModel.from_xml_path(str(shared_data / MENAGERIE_ALLEGRO))
    assert [ours.joint(j).name for j in range(ours.njnt)] == \
        [ref.joint(j).name for j in range(ref.njnt)]
    np.testing.assert_allclose(ours.jnt_range, ref.jnt_range)
    np.testing.assert_allclose(ours.jnt_axis, ref.jnt_axis)
    d, dr = mujoco.MjData(ours), mujoco.MjData(ref)
    names = [ours.body(b).name for b in range(1, ours.nbody)]
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(ours.jnt_range[:, 0], ours.jnt_range[:, 1])
        pose_models(q, (ours, d), (ref, dr))
        for n in names:
            worst = max(worst, np.linalg.norm(d.body(n).xpos - dr.body(n).xpos))
            # orientation of each frame too (rotation matrices agree)
            assert np.abs(d.body(n).xmat - dr.body(n).xmat).max() < 1e-6
    assert worst < 1e-3


def _menagerie_spec(tmp_path, shared_data, **changes):
    """A user spec for the Menagerie Allegro itself: its own (box) collision geoms."""
    spec = yaml.safe_load((HANDS_DIR / "allegro_right.yaml").read_text())
    spec["mjcf"] = str(shared_data / MENAGERIE_ALLEGRO)
    # (its finger boxes are 9.8 mm thick on the palmar side, as the built-in spec's pads)
    spec.update(changes)
    path = tmp_path / "menagerie_allegro.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_user_hand_menagerie_allegro_loads_and_builds_scenes(tmp_path, shared_data):
    from mjx_graspadmm.config import SceneConfig
    from mjx_graspadmm.scene import build_evaluation_scene, build_optimisation_scene

    hand = load_hand(spec=_menagerie_spec(tmp_path, shared_data))
    assert hand.num_joints == 16 and len(hand.candidate_names) == 26
    box = np.array([[x, y, z] for x in (-.03, .03) for y in (-.03, .03) for z in (-.03, .03)])
    opt = build_optimisation_scene(hand, [box], SceneConfig())
    # Visual meshes are stripped: only the Menagerie's collision boxes/capsules remain, plus
    # the MJX sphere chains standing in for its capsules and the object piece.
    assert opt.model.ngeom == len(opt.hand_geoms) + len(opt.mjx_spheres) + 1
    assert opt.model.nmesh == 1  # the object piece
    ev = build_evaluation_scene(hand, [box], np.zeros(3), SceneConfig())
    assert ev.model.nu == 16


def test_spec_errors_name_the_problem(tmp_path, shared_data):
    def write(**changes):
        return _menagerie_spec(tmp_path, shared_data, **changes)

    spec = yaml.safe_load(write().read_text())
    with pytest.raises(HandError, match="joint 'ffj9'"):
        load_hand(spec=write(joints=spec["joints"][:-1] + ["ffj9"]))
    with pytest.raises(HandError, match="joint-count mismatch"):
        load_hand(spec=write(joints=spec["joints"][:-1]))
    with pytest.raises(HandError, match="unknown body 'ff_nail'"):
        load_hand(spec=write(groups={"ff": ["ff_nail"]}))
    bad = dict(spec["contact_candidates"])
    bad["ff_tip_pad"] = {"body": "ff_tip", "point": [0.03, 0, 0.019], "normal": [1, 0, 0]}
    with pytest.raises(HandError, match=r"ff_tip_pad.*mm from the collision geometry"):
        load_hand(spec=write(contact_candidates=bad))
    with pytest.raises(HandError, match="root_body 'wrist'"):
        load_hand(spec=write(root_body="wrist"))
    with pytest.raises(HandError, match="file not found"):
        load_hand(spec=write(mjcf=str(tmp_path / "nope.xml")))
    with pytest.raises(HandError, match="not a built-in hand"):
        load_hand("shadow_left_missing")
    for bad_size in (0, -0.1, "small", float("nan")):
        with pytest.raises(HandError, match="demo_size must be a positive number"):
            load_hand(spec=write(demo_size=bad_size))
    with pytest.raises(HandError, match="template_dir 'no_templates': no such dir"):
        load_hand(spec=write(template_dir="no_templates"))
    with pytest.raises(HandError, match="validation_mjcf 'gone.xml': no such file"):
        load_hand(spec=write(validation_mjcf="gone.xml"))
    (tmp_path / "mine").mkdir()
    hand = load_hand(spec=write(template_dir="mine"))
    assert hand.template_dir == (tmp_path / "mine").resolve() and hand.validation_mjcf is None


def test_demo_profile_runs_at_the_hands_demo_size():
    """``run.scale=auto`` on a CPU with the built-in objects runs the hand spec's
    ``demo_size``: 0.1 for the Allegro (the paper's middle size), 0.06 for the Shadow hand,
    whose taxonomy types were designed around 1-10 cm objects; other runs keep their sizes."""
    from mjx_graspadmm.config import Config
    from mjx_graspadmm.run_config import effective_config

    assert load_hand("allegro_right").demo_size == 0.1
    shadow = load_hand("shadow_right").demo_size
    assert shadow == 0.06
    cfg, note = effective_config(Config(), "cpu", demo_size=shadow)
    assert cfg.objects.sizes == (0.06,) and '"objects.sizes": [0.06]' in note
    assert effective_config(Config(), "cpu")[0].objects.sizes == (0.1,)
    assert effective_config(Config(), "gpu", demo_size=shadow)[0].objects.sizes == \
        Config().objects.sizes


def test_builtin_hand_copied_elsewhere_still_loads(tmp_path):
    """A user can copy the built-in hand files and point to them: no code path is special."""
    for f in ("allegro_right_real.xml", "allegro_right.yaml"):
        shutil.copy(HANDS_DIR / f, tmp_path / f)
    hand = load_hand(f"{tmp_path / 'allegro_right_real.xml'}:{tmp_path / 'allegro_right.yaml'}")
    assert hand.mjcf_path == (tmp_path / "allegro_right_real.xml").resolve()


def test_validation_hand_is_the_real_hands_collision_model(shared_data):
    """``validate.hand_mjcf``: the built-in spec on the Menagerie Allegro (its box links) keeps
    the joints and bodies; a model of another hand is refused, naming the key."""
    from mjx_graspadmm.assets.hands import validation_hand

    hand = load_hand("allegro_right")
    assert validation_hand(hand, "") is hand
    assert hand.mjcf_path == HANDS_DIR / "allegro_right_real.xml"
    capsules = load_hand("allegro_right_capsules")
    assert validation_hand(capsules, "").mjcf_path == HANDS_DIR / "allegro_right_real.xml"
    real = validation_hand(hand, shared_data / MENAGERIE_ALLEGRO)
    assert real.joint_names == hand.joint_names and set(real.body_names) == set(hand.body_names)
    m = real.model()
    boxes = sum(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX for g in range(m.ngeom)
                if m.geom_contype[g] or m.geom_conaffinity[g])
    assert boxes >= 13   # the Menagerie's finger links and palm are boxes
    with pytest.raises(HandError, match="validate.hand_mjcf"):
        validation_hand(hand, shared_data / "hands/leap_hand/right_hand.xml")


def _collision_geoms(m: mujoco.MjModel) -> dict:
    return {m.body(m.geom_bodyid[g]).name: g for g in range(m.ngeom)
            if m.geom_contype[g] or m.geom_conaffinity[g]}


def test_builtin_validation_model_is_the_menagerie_collision_geometry(allegro, shared_data):
    """The Allegro's model (``allegro_right_real.xml``, refined and validated on) against the
    Menagerie model DexGraspBench evaluates on, geom by geom: one collision geom per body, the same type,
    sizes within 0.5 mm, and over 200 random joint configurations every geom's centre within
    0.5 mm and its axes within 1e-6; link masses within 0.1 g, joint damping and armature equal."""
    ours = allegro.model()
    ref = mujoco.MjModel.from_xml_path(str(shared_data / MENAGERIE_ALLEGRO))
    go, gr = _collision_geoms(ours), _collision_geoms(ref)
    assert set(go) == set(gr) and len(go) == 21
    for body, g in go.items():
        assert ours.geom_type[g] == ref.geom_type[gr[body]], body
        assert np.abs(ours.geom_size[g] - ref.geom_size[gr[body]]).max() <= 5e-4, body
        assert abs(ours.body(body).mass[0] - ref.body(body).mass[0]) <= 1e-4, body
    np.testing.assert_allclose(ours.dof_damping, ref.dof_damping)
    np.testing.assert_allclose(ours.dof_armature, ref.dof_armature)
    d, dr = mujoco.MjData(ours), mujoco.MjData(ref)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        pose_models(rng.uniform(ours.jnt_range[:, 0], ours.jnt_range[:, 1]), (ours, d), (ref, dr))
        for body, g in go.items():
            worst = max(worst, np.linalg.norm(d.geom_xpos[g] - dr.geom_xpos[gr[body]]))
            assert np.abs(d.geom_xmat[g] - dr.geom_xmat[gr[body]]).max() < 1e-6, body
    assert worst <= 5e-4

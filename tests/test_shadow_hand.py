"""The built-in Shadow hand (scenes/hands/shadow_right.*) against the MuJoCo Menagerie model:
spec loading, primitive-only collision geometry, link-by-link forward kinematics and the
J1 + J2 tendon coupling."""

from __future__ import annotations

import shutil

import mujoco
import numpy as np
import pytest

from mjx_graspadmm.assets.geom_primitives import is_collision_geom
from mjx_graspadmm.assets.hands import HANDS_DIR, load_hand

MENAGERIE_SHADOW = "hands/shadow_hand/right_hand.xml"
FINGERS = ("ff", "mf", "rf", "lf")
COUPLED = [(f"rh_{f.upper()}J2", f"rh_{f.upper()}J1") for f in FINGERS]


@pytest.fixture(scope="module")
def shadow():
    return load_hand("shadow_right")


@pytest.fixture(scope="module")
def menagerie(shared_data):
    path = shared_data / MENAGERIE_SHADOW
    if not path.is_file():
        pytest.skip(f"Menagerie Shadow hand not found at {path}")
    return mujoco.MjModel.from_xml_path(str(path))


def test_builtin_shadow_spec(shadow):
    assert shadow.num_joints == 22 and shadow.root_body == "rh_palm"
    assert "rh_WRJ1" not in shadow.joint_names and "rh_WRJ2" not in shadow.joint_names
    assert set(shadow.groups) == {"ff", "mf", "rf", "lf", "th", "palm"}
    # Pads on the middle and distal link of every finger, the thumb and the palm.
    bodies = set(shadow.candidate_bodies)
    for f in FINGERS + ("th",):
        assert {f"rh_{f}middle", f"rh_{f}distal"} <= bodies
    assert "rh_palm" in bodies
    assert np.allclose(np.linalg.norm(shadow.candidate_normals, axis=1), 1.0, atol=1e-6)
    # The spec's coupled pairs are the MJCF's tendons (the same pairs, coefficient 1).
    m = shadow.model()
    tendons = []
    for t in range(m.ntendon):
        adr, num = m.tendon_adr[t], m.tendon_num[t]
        assert np.all(m.wrap_prm[adr:adr + num] == 1.0)
        tendons.append(tuple(m.joint(m.wrap_objid[w]).name for w in range(adr, adr + num)))
    spec_pairs = [tuple(shadow.joint_names[j] for j in g) for g in shadow.actuation.couplings]
    assert tendons == spec_pairs == COUPLED


def test_candidates_sit_on_the_flexion_side(shadow):
    """Each link candidate's normal points the way its own joint flexes the point (the palmar
    side). Not the palm (no joint) and not rh_thproximal: THJ4 swings the thumb sideways; its
    pad is the -x side that THJ2 and THJ1 flex towards."""
    m = shadow.model()
    for name, body, p, n in zip(shadow.candidate_names, shadow.candidate_bodies,
                                shadow.candidate_points, shadow.candidate_normals):
        if body in ("rh_palm", "rh_thproximal"):
            continue
        b = m.body(body).id
        assert m.body_jntnum[b] == 1, body
        j = m.body_jntadr[b]
        v = np.cross(m.jnt_axis[j], p - m.jnt_pos[j])   # point velocity per unit joint rate
        assert v @ n > 0.3 * np.linalg.norm(v), f"{name}: normal {n} against flexion {v}"


def test_primitive_collision_geometry_only(shadow):
    m = shadow.model()
    allowed = {mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE,
               mujoco.mjtGeom.mjGEOM_BOX}
    collision = [g for g in range(m.ngeom) if is_collision_geom(m, g)]
    assert collision and m.nmesh == 0
    bad = [m.geom(g).name for g in collision if mujoco.mjtGeom(m.geom_type[g]) not in allowed]
    assert not bad, f"non-primitive collision geoms: {bad}"
    # Every finger link is a capsule; only the palm uses boxes.
    for g in collision:
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            assert m.body(m.geom_bodyid[g]).name == "rh_palm"
    assert 0.6 < m.body_mass.sum() < 0.8  # kg; the Menagerie's palm and fingers: 0.694 kg
    assert np.all(m.body_mass[1:] > 0) and np.all(m.body_inertia[1:] > 0)
    # The fixed-base hand alone has no self-contact in its zero pose.
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0


def _in_palm_frame(d: mujoco.MjData, body: str):
    R = d.body("rh_palm").xmat.reshape(3, 3)
    return (R.T @ (d.body(body).xpos - d.body("rh_palm").xpos),
            R.T @ d.body(body).xmat.reshape(3, 3))


def test_forward_kinematics_match_menagerie_within_1mm(shadow, menagerie):
    """200 random joint configurations within the ranges (Menagerie wrist at 0): every body
    origin, in the frame of rh_palm, within 1 mm; every frame's orientation too."""
    ours, ref = shadow.model(), menagerie
    names = [ours.joint(j).name for j in range(ours.njnt)]
    ref_ids = [ref.joint(n).id for n in names]      # raises if a name is missing
    np.testing.assert_allclose(ours.jnt_range, ref.jnt_range[ref_ids], atol=1e-9)
    np.testing.assert_allclose(ours.jnt_axis, ref.jnt_axis[ref_ids], atol=1e-6)
    adr = ref.jnt_qposadr[ref_ids]
    bodies = [ours.body(b).name for b in range(1, ours.nbody)]
    assert all(ref.body(b).id > 0 for b in bodies)
    d, dr = mujoco.MjData(ours), mujoco.MjData(ref)
    rng = np.random.default_rng(0)
    worst, worst_rot, where = 0.0, 0.0, ""
    for _ in range(200):
        q = rng.uniform(ours.jnt_range[:, 0], ours.jnt_range[:, 1])
        d.qpos[:] = q
        dr.qpos[:] = 0.0                         # wrist joints rh_WRJ1/rh_WRJ2 at 0
        dr.qpos[adr] = q
        mujoco.mj_kinematics(ours, d)
        mujoco.mj_kinematics(ref, dr)
        for b in bodies:
            (p, R), (pr, Rr) = _in_palm_frame(d, b), _in_palm_frame(dr, b)
            err = np.linalg.norm(p - pr)
            if err > worst:
                worst, where = err, b
            worst_rot = max(worst_rot, np.abs(R - Rr).max())
    print(f"Shadow FK vs Menagerie over 200 poses: max {worst * 1e3:.3g} mm ({where})")
    assert worst < 1e-3, f"max link-origin error {worst * 1e3:.3f} mm at {where}"
    assert worst_rot < 1e-6, f"max rotation-matrix error {worst_rot:.2e}"


def test_menagerie_couples_the_same_joints(shadow, menagerie):
    """The Menagerie model's tendons are the same J2 + J1 sums, each driven by one actuator."""
    ref = menagerie
    pairs = []
    for t in range(ref.ntendon):
        adr, num = ref.tendon_adr[t], ref.tendon_num[t]
        assert np.all(ref.wrap_prm[adr:adr + num] == 1.0)
        pairs.append(tuple(ref.joint(ref.wrap_objid[w]).name for w in range(adr, adr + num)))
    assert pairs == COUPLED
    on_tendon = ref.actuator_trntype == mujoco.mjtTrn.mjTRN_TENDON
    assert sorted(ref.actuator_trnid[on_tendon, 0]) == list(range(ref.ntendon))
    ours = shadow.model()
    assert (ours.actuator_trntype == mujoco.mjtTrn.mjTRN_TENDON).sum() == 4
    assert ours.nu == shadow.num_joints - 4


@pytest.mark.parametrize("target", [0.6, 1.8, 2.9])
def test_coupled_actuator_moves_j1_and_j2_together(shadow, target):
    """CPU MuJoCo, gravity off as in the project's scenes: one actuator per finger drives
    J2 + J1 to its target. The Menagerie tendon fixes only the sum; with no load the equal
    torques move both joints alike (the Menagerie model itself: |J2 - J1| < 1 mrad at its kp
    0.5; here, at kp 5, the links' inertia splits them by at most ~0.035 rad)."""
    m = shadow.model()
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    for j2, j1 in COUPLED:
        mujoco.mj_resetData(m, d)
        d.ctrl[m.actuator(f"rh_A_{j2[3:5]}J0").id] = target
        for _ in range(1000):                   # 2 s at 2 ms
            mujoco.mj_step(m, d)
        a, b = d.joint(j2).qpos[0], d.joint(j1).qpos[0]
        assert abs(a + b - target) < 1e-3, (j2, j1, a, b)
        assert abs(a - b) < 0.05, f"{j2} = {a:.4f}, {j1} = {b:.4f}: |J2 - J1| = {abs(a - b):.4f}"
        assert np.abs(d.qvel).max() < 1e-3      # settled
        others = [i for i, n in enumerate(shadow.joint_names) if n not in (j1, j2)]
        assert np.abs(d.qpos[others]).max() < 1e-6


def test_scenes_follow_the_spec_coupling(shadow):
    """Evaluation scene: one tendon actuator per coupled pair (18 for 22 joints), |force| <= 3,
    no ctrlrange (DexGraspBench's Shadow file); optimisation scene: one per joint."""
    from mjx_graspadmm.config import SceneConfig
    from mjx_graspadmm.scene import build_evaluation_scene, build_optimisation_scene

    box = [np.array([[x, y, z] for x in (-.03, .03) for y in (-.03, .03) for z in (-.03, .03)])]
    cfg = SceneConfig()
    ev = build_evaluation_scene(shadow, box, np.zeros(3), cfg)
    assert ev.model.nu == 18 and ev.model.ntendon == 4
    assert not ev.model.actuator_ctrllimited.any()
    assert np.allclose(ev.model.actuator_forcerange, [-3.0, 3.0])
    for j2, j1 in COUPLED:
        row = ev.ctrl_map[ev.model.actuator(f"act_{j2}").id]
        assert row.sum() == 2 and row[shadow.joint_names.index(j1)] == 1
    opt = build_optimisation_scene(shadow, box, cfg)
    assert opt.model.nu == 22 and opt.model.ntendon == 0
    assert np.allclose(opt.ctrl_map, np.eye(22))


def test_builtin_shadow_copied_elsewhere_still_loads(tmp_path):
    for f in ("shadow_right.xml", "shadow_right.yaml"):
        shutil.copy(HANDS_DIR / f, tmp_path / f)
    hand = load_hand(f"{tmp_path / 'shadow_right.xml'}:{tmp_path / 'shadow_right.yaml'}")
    assert hand.mjcf_path == (tmp_path / "shadow_right.xml").resolve()
    assert hand.num_joints == 22

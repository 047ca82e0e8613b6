"""Exact CPU validation: post-filters, squeeze/pregrasp and the six-disturbance test (issue 7)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.optimize import least_squares

from mjx_graspadmm import grasp_io
from mjx_graspadmm.assets.hands import load_hand
from mjx_graspadmm.config import Config
from mjx_graspadmm.validate import Grasps, Validator, Verdict
from mjx_graspadmm.validate_pool import validate_batches

REPO = Path(__file__).resolve().parents[1]
GAP = 5e-4  # each fingertip pad starts 0.5 mm from its box face


@pytest.fixture(scope="module")
def hand():
    # The all-capsule Allegro: the pinches below are built on its 12 mm pads.
    return load_hand("allegro_right_capsules")


def _pinch(hand):
    """Index and thumb tip pads facing each other (FK + least squares); returns the joints and
    the pads' midpoint, unit axis (index -> thumb) and separation in the palm frame."""
    m = hand.model()
    d = mujoco.MjData(m)
    palm = m.body("palm").id
    jq = [m.jnt_qposadr[m.joint(j).id] for j in hand.joint_names]
    idx = [0, 1, 2, 3, 12, 13, 14, 15]
    lo, hi = hand.joint_ranges[idx].T

    def pad(name, q):
        body, p, n = hand.candidate(name)
        d.qpos[:] = 0
        d.qpos[[jq[i] for i in idx]] = q
        mujoco.mj_kinematics(m, d)
        b = m.body(body).id
        R, Rp = d.xmat[b].reshape(3, 3), d.xmat[palm].reshape(3, 3)
        return Rp.T @ (d.xpos[b] + R @ p - d.xpos[palm]), Rp.T @ R @ n

    def res(x):
        p1, n1 = pad("ff_tip_pad", x[:8])
        p2, n2 = pad("th_tip_pad", x[:8])
        return np.concatenate([n1 + n2, (p2 - p1) - x[8] * n1])

    x0 = np.r_[np.clip([0, 1.61, 0.03, -0.227, 1.396, -0.027, 0.316, -0.162], lo, hi), 0.043]
    sol = least_squares(res, x0, bounds=(np.r_[lo, 0.02], np.r_[hi, 0.06]))
    assert np.abs(res(sol.x)).max() < 3e-3  # pads opposed within ~2 mm
    joints = np.zeros(hand.num_joints)
    joints[idx] = sol.x[:8]
    p1, _ = pad("ff_tip_pad", sol.x[:8])
    p2, _ = pad("th_tip_pad", sol.x[:8])
    u = p2 - p1
    return joints, (p1 + p2) / 2, u / np.linalg.norm(u), np.linalg.norm(u)


def _box_grasp(hand, extra_thickness=0.0):
    """A thin box pinched by index and thumb tips; (pieces, Grasps) in the box frame."""
    joints, c, u, dist = _pinch(hand)
    a = np.cross(u, [0, 0, 1.0]); a /= np.linalg.norm(a)
    Rb = np.stack([a, np.cross(u, a), u], 1)  # box axes in the palm frame
    h, half = dist / 2 - GAP + extra_thickness, 0.01
    box = np.array([[sx * half, sy * half, sz * h] for sx in (-1, 1) for sy in (-1, 1)
                    for sz in (-1, 1)])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, Rb.T.ravel())
    return [box], Grasps(root_pos=(-Rb.T @ c)[None], root_quat=quat[None], joints=joints[None])


def _jax_squeeze() -> Config:
    """The box pinch's config: the squeeze from the projected-gradient QP forces. With
    Clarabel's (the default), about 4x larger here, this two-point pinch, which resists a
    turn about the line through its pads by torsional friction alone, rotates 15.9 deg under
    +x (> 15: fails); real multi-finger grasps gain from them (test_squeeze_from_clarabel_forces).
    """
    cfg = Config()
    return dataclasses.replace(cfg, validate=dataclasses.replace(cfg.validate,
                                                                 squeeze_forces="jax"))


@pytest.fixture(scope="module")
def box_case(hand):
    pieces, grasps = _box_grasp(hand)
    return Validator(hand, pieces, np.zeros(3), _jax_squeeze()), grasps


def test_box_pinch_passes_all_six_directions(box_case):
    val, grasps = box_case
    (v,) = val.validate(grasps, required_groups=["ff", "th"], workers=1)
    assert isinstance(v, Verdict)
    assert v.passed and v.stage == "ok", v
    assert v.direction is None
    assert v.displacement_m < 0.02 and v.rotation_deg < 10.0
    assert v.metric <= 1e-3
    assert v.ho_penetration_m == 0.0 and v.hh_penetration_m == 0.0
    assert set(v.group_distances) == {"ff", "th"}
    assert all(abs(x - GAP) < 2e-4 for x in v.group_distances.values())
    # Squeeze closes the pinch; pregrasp opens it: 10 waypoints far -> near, far one apart.
    assert v.squeeze_joints.shape == (16,) and not np.allclose(v.squeeze_joints, grasps.joints[0])
    assert v.pregrasp.shape == (10, 23)
    far = val.probe(v.pregrasp[0, :3], v.pregrasp[0, 3:7], v.pregrasp[0, 7:])
    assert far.ho_min > 0.0
    assert np.abs(v.pregrasp[-1, 7:] - grasps.joints[0]).max() < np.abs(
        v.pregrasp[0, 7:] - grasps.joints[0]).max()


def test_straight_approach_is_the_peer_files_drive(box_case, hand):
    """``validate.approach=straight`` drives from the farthest computed pregrasp straight to the
    grasp: the same end state (displacement and rotation equal to 1e-12) as validating the grasp
    with that one pregrasp pose given, as a DexGraspBench file holds it. It is the default."""
    assert Config().validate.approach == "straight"
    val, grasps = box_case
    cfg = _jax_squeeze()
    cfg = dataclasses.replace(cfg, validate=dataclasses.replace(cfg.validate, approach="straight"))
    pieces, _ = _box_grasp(hand)
    straight = Validator(hand, pieces, np.zeros(3), cfg)
    (v,) = straight.validate(grasps, required_groups=["ff", "th"], workers=1)
    assert v.passed and v.pregrasp.shape == (10, 23)
    given = dataclasses.replace(grasps, squeeze_joints=v.squeeze_joints[None],
                                pregrasp=v.pregrasp[None, :1])
    (w,) = straight.validate(given, required_groups=["ff", "th"], workers=1)
    assert w.passed
    assert abs(v.displacement_m - w.displacement_m) < 1e-12
    assert abs(v.rotation_deg - w.rotation_deg) < 1e-12


def _box_validate(hand, grasps, **validate):
    """The box pinch (``_jax_squeeze``) validated with these ``validate`` keys."""
    cfg = _jax_squeeze()
    cfg = dataclasses.replace(cfg, validate=dataclasses.replace(cfg.validate, **validate))
    pieces, _ = _box_grasp(hand)
    (v,) = Validator(hand, pieces, np.zeros(3), cfg).validate(
        grasps, required_groups=["ff", "th"], workers=1)
    return v


def test_early_stop_at_rest_keeps_the_verdict_in_fewer_steps(box_case, hand):
    """``validate.early_stop_speed=0.01``: the box pinch comes to rest in each direction. With the
    confirming check ``rest_confirm_steps`` = 50 steps later (two checks in a row) the test ends
    after 1,200 of the full 3,400 steps (measured); 5 steps later, after 930. Each keeps the
    verdict, the worst displacement within 0.1 mm and the rotation within 0.5 deg of the full
    run's (4.79 mm and 4.73 deg; 4.52 and 4.43 deg early: the rest of each 2 s turns it a little
    more)."""
    _, grasps = box_case
    full = _box_validate(hand, grasps, early_stop_speed=0.0)
    two_checks = _box_validate(hand, grasps, early_stop_speed=0.01, rest_confirm_steps=50)
    confirm5 = _box_validate(hand, grasps, early_stop_speed=0.01, rest_confirm_steps=5)
    assert full.sim_steps == 3400 and two_checks.sim_steps <= 0.4 * full.sim_steps
    assert confirm5.sim_steps <= two_checks.sim_steps - 6 * 40  # 45 steps a direction sooner
    for early in (two_checks, confirm5):
        assert full.passed and early.passed and early.stage == full.stage == "ok"
        assert abs(early.displacement_m - full.displacement_m) < 1e-4
        assert abs(early.rotation_deg - full.rotation_deg) < 0.5


def _verdict_fields(v: Verdict) -> dict:
    """A verdict's fields but its timings, arrays as lists and NaN as "nan" (for an exact
    comparison)."""
    out = {}
    for k, x in dataclasses.asdict(v).items():
        if isinstance(x, np.ndarray):
            x = x.tolist()
        elif isinstance(x, float) and np.isnan(x):
            x = "nan"
        if k != "seconds":
            out[k] = x
    return out


def test_workers_judge_grasps_whole_as_the_parent_does(hand, monkeypatch):
    """With the QP in Clarabel (the default) each forked worker runs a grasp's filters, QP and
    simulations. Its verdicts equal the parent path's (filters and QP here, simulations in the
    workers) field for field, on 3 grasps: the box pinch (with Clarabel's squeeze forces it turns
    15.9 deg under +x: disturbance, see _jax_squeeze), moved 5 cm away (contact) and 5 mm
    towards the box (penetration, 0.87 mm); the same in one pool over two batches
    (``validate_batches``). When Clarabel fails in a worker, the parent judges
    the grasp again with the projected gradient in JAX: the same verdict as the parent path."""
    from mjx_graspadmm import validate_qp
    pieces, g = _box_grasp(hand)
    val = Validator(hand, pieces, np.zeros(3), Config())
    away = g.root_pos[0] / np.linalg.norm(g.root_pos[0])
    grasps = Grasps(np.stack([g.root_pos[0], g.root_pos[0] + 0.05 * away,
                              g.root_pos[0] - 0.005 * away]),
                    np.repeat(g.root_quat, 3, 0), np.repeat(g.joints, 3, 0))
    req = [("ff", "th")] * 3
    whole = val.validate(grasps, required_groups=req, workers=2)
    here = val._validate_here(grasps, req, True, 2)
    assert [v.stage for v in whole] == ["disturbance", "contact", "penetration"]
    assert [_verdict_fields(v) for v in whole] == [_verdict_fields(v) for v in here]
    # Two batches in one pool of workers: each batch's verdicts in its own order, field for
    # field those of the single batch.
    split = validate_batches([(val, grasps.subset([2, 0]), [req[2], req[0]]),
                              (val, grasps.subset([1]), [req[1]])], workers=2)
    assert [len(b) for b in split] == [2, 1]
    assert [_verdict_fields(v) for v in split[0] + split[1]] == \
        [_verdict_fields(whole[i]) for i in (2, 0, 1)]

    def failing(*args, **kwargs):
        raise RuntimeError("Clarabel stand-in failure")
    monkeypatch.setattr(validate_qp, "clarabel_forces", failing)  # the workers inherit it
    (redone,) = val.validate(grasps.subset([0, 0]), required_groups=req[:2], workers=2)[:1]
    (parent,) = val._validate_here(grasps.subset([0]), req[:1], True, 1)
    assert redone.stage == parent.stage != "needs_parent"
    assert _verdict_fields(redone) == _verdict_fields(parent)


def test_box_pinch_moved_away_fails(box_case):
    val, grasps = box_case
    away = grasps.root_pos[0] / np.linalg.norm(grasps.root_pos[0])  # back from the box
    moved = dataclasses.replace(grasps, root_pos=grasps.root_pos + 0.05 * away)
    (v,) = val.validate(moved, required_groups=["ff", "th"], workers=1)
    assert not v.passed and v.stage == "contact"
    # Without the post-filters (as for external grasps) the disturbance test rejects it.
    ext = dataclasses.replace(moved, squeeze_joints=moved.joints)
    (v,) = val.validate(ext, workers=1, filters=False)
    assert not v.passed and v.stage == "disturbance" and v.direction == "+x"
    assert v.displacement_m >= 0.05


def test_penetrating_grasp_rejected(hand):
    pieces, grasps = _box_grasp(hand, extra_thickness=GAP + 0.003)  # 3 mm into each pad
    val = Validator(hand, pieces, np.zeros(3), _jax_squeeze())
    (v,) = val.validate(grasps, required_groups=["ff", "th"], workers=1)
    assert not v.passed and v.stage == "penetration"
    assert v.ho_penetration_m == pytest.approx(0.003, abs=5e-4)


def test_joint_limits_and_required_groups(box_case, hand):
    val, grasps = box_case
    bad = dataclasses.replace(grasps, joints=grasps.joints + np.r_[0.5, np.zeros(15)])
    (v,) = val.validate(bad, workers=1)
    assert v.stage == "joint_limits" and "ffj0" in v.detail
    (v,) = val.validate(grasps, required_groups=["ff", "th", "mf"], workers=1)
    assert v.stage == "contact" and "mf" in v.detail


# Three ADMM grasps on ContactDB's duck at 0.20 m (fingertip_4_xlarge; GPU quality run at
# ffebdac) that held with the squeeze built from Clarabel's contact forces and slipped
# (+y, -y, -y) with the projected-gradient forces that decided e: object frame, root position,
# root quaternion (wxyz), the 16 Allegro joints.
DUCK_020 = [
    ([0.11033, -0.058145, 0.152795], [0.567196, -0.312418, 0.501692, 0.573576],
     [0.37007, 0.79456, 0.12253, 0.42299, 0.37007, 0.79178, 0.37417, 0.07368, 0.23431, 1.09077,
      -0.03904, 0.52834, 1.2961, 0.16632, 0.07789, 0.15849]),
    ([0.02213, 0.049035, 0.166], [0.628494, 0.181525, 0.519429, -0.549762],
     [0.16302, 0.80705, 0.08044, 0.38689, 0.36711, 0.7631, 0.39751, 0.13938, 0.31571, 1.07203,
      -0.04535, 0.50684, 1.23925, 0.13014, 0.04089, 0.14276]),
    ([0.022998, 0.04608, 0.167666], [0.624289, 0.184376, 0.530082, -0.543398],
     [0.1611, 0.80459, 0.08897, 0.38907, 0.36186, 0.76412, 0.40421, 0.15057, 0.31894, 1.08121,
      -0.04839, 0.50522, 1.2377, 0.13, 0.04397, 0.14198]),
]


def test_squeeze_from_clarabel_forces(shared_data, hand):
    """The squeeze presses with Clarabel's contact forces (validate.squeeze_forces=clarabel,
    as Dexonomy's filter): the interior point spreads them over the contacts, where projected
    gradient stops at a pinch with fingers idle. On the three duck grasps the verdict moves
    from slipping to holding (measured 0 -> 3 of 3; on the 26 object-sizes of that GPU run,
    ADMM GSR 57.2 -> 66.8 %, re-validated on the CPU); e and the filters are unchanged."""
    from mjx_graspadmm.assets.objects import load_object

    duck = load_object(shared_data / "objects/contactdb/duck", Config().objects).scaled(0.2)
    root_pos, root_quat, joints = (np.array(a) for a in zip(*DUCK_020))
    grasps = Grasps(root_pos, root_quat / np.linalg.norm(root_quat, axis=1, keepdims=True),
                    joints)
    held = {}
    for forces in ("jax", "clarabel"):
        cfg = Config()
        cfg = dataclasses.replace(cfg, validate=dataclasses.replace(cfg.validate,
                                                                    squeeze_forces=forces))
        val = Validator(hand, duck.pieces, duck.center_of_mass, cfg)
        verdicts = val.validate(grasps, required_groups=["ff", "mf", "rf", "th"], workers=1)
        assert all(v.metric <= 1e-3 for v in verdicts), [v.detail for v in verdicts]
        held[forces] = sum(v.passed for v in verdicts)
    assert held["jax"] <= 1 and held["clarabel"] >= 2, held


def test_object_frame_conversion():
    rng = np.random.default_rng(0)
    q = rng.normal(size=4); q /= np.linalg.norm(q)
    obj = np.r_[rng.normal(size=3), q]
    hand_w = np.r_[rng.normal(size=3), [1.0, 0, 0, 0], rng.normal(size=5)]
    local = grasp_io.to_object_frame(hand_w, obj)
    # Back to the world: R_o p + t, q_o * q.
    R = np.zeros(9); mujoco.mju_quat2Mat(R, q)
    assert np.allclose(R.reshape(3, 3) @ local[:3] + obj[:3], hand_w[:3])
    back = np.zeros(4); mujoco.mju_mulQuat(back, q, local[3:7])
    assert np.allclose(np.abs(back @ hand_w[3:7]), 1.0)
    assert np.allclose(local[7:], hand_w[7:])


# --------------------------------------------------------------------------- BODex Shadow

@pytest.fixture(scope="module")
def shadow(shared_data, tmp_path_factory):
    xml = grasp_io.menagerie_shadow_mjcf(shared_data / "hands/shadow_hand/right_hand.xml",
                                         tmp_path_factory.mktemp("shadow"))
    return load_hand(spec=REPO / "tests/data/shadow_menagerie.yaml", mjcf=xml)


def test_shadow_rerooted(shadow):
    assert shadow.root_body == "rh_palm" and shadow.num_joints == 22
    assert "rh_WRJ1" not in shadow.joint_names and shadow.joint_names[0] == "rh_FFJ4"


# The 19 of the 400 BODex grasps on which our verdict differed from DexGraspBench's while the
# evaluation scene gave every Shadow joint its own unlimited actuator (95.25 % agreement). 16 of
# them agree once J2 + J1 share one tendon actuator with |force| <= 3 as in the peer's hand file.
BODEX_DIFFERED = [
    "core_can_be67418a10003cc9eae3efbc9dbeea/scale006_pose000/15.npy",
    "core_can_be67418a10003cc9eae3efbc9dbeea/scale006_pose000/16.npy",
    "core_can_be67418a10003cc9eae3efbc9dbeea/scale008_pose000/17.npy",
    "core_can_be67418a10003cc9eae3efbc9dbeea/scale010_pose000/17.npy",
    "core_can_be67418a10003cc9eae3efbc9dbeea/scale012_pose000/10.npy",
    "core_jar_58c9d6575d62fbaf12bc68f36f3bdd45/scale006_pose000/16.npy",
    "core_jar_58c9d6575d62fbaf12bc68f36f3bdd45/scale006_pose000/19.npy",
    "core_jar_58c9d6575d62fbaf12bc68f36f3bdd45/scale010_pose000/15.npy",
    "core_jar_58c9d6575d62fbaf12bc68f36f3bdd45/scale012_pose000/8.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale006_pose000/3.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale006_pose000/9.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale008_pose000/11.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale010_pose000/2.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale010_pose000/4.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale012_pose000/1.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale012_pose000/2.npy",
    "sem_Piano_438f64dd9ff80bfddd5efa4c0e7932e/scale012_pose000/13.npy",
    "sem_ToyFigure_a3087c9105fe0878d18a6b3b9816ca14/scale012_pose000/17.npy",
    "sem_ToyFigure_a3087c9105fe0878d18a6b3b9816ca14/scale012_pose000/19.npy",
]


def test_bodex_reference_grasps(shared_data, shadow):
    """Grasp by grasp against DexGraspBench's own verdicts: every 10th of the 400 BODex Shadow
    grasps (all objects and scales) plus the 19 that once differed, 58 in all. Measured: 56 agree;
    the bound leaves one for numerical drift across platforms
    (all 400: 397, 99.25 %)."""
    root = shared_data / "reference_grasps/bodex_shadow"
    files = grasp_io.find_grasp_files(root)
    assert len(files) == 400
    records = grasp_io.load_grasps(files)
    assert len(records) == 400 and all(r.grasp.shape == (29,) for r in records)
    differed = {(root / rel).resolve() for rel in BODEX_DIFFERED}
    subset = [r for i, r in enumerate(records)
              if i % 10 == 0 or Path(r.source).resolve() in differed]
    assert sum(Path(r.source).resolve() in differed for r in subset) == len(BODEX_DIFFERED)
    objects = shared_data / "objects/dexgraspnet"
    cfg = Config()
    judged = grasp_io.judge_external(shadow, subset, objects, cfg,
                                     hand_root_offset=grasp_io.BODEX_SHADOW_ROOT_OFFSET)
    assert all(j.verdict.stage for j in judged)
    agreement = grasp_io.compare_verdicts(
        judged, root, shared_data / "reference_grasps/bodex_shadow_dexgraspbench_verdicts.csv")
    print(f"BODex Shadow agreement on {len(judged)} grasps: {100 * agreement.agreement:.1f} %,"
          f" {agreement.differing}")
    assert len(agreement.differing) <= 3
    displaced = grasp_io.judge_external(shadow, subset[:20], objects, cfg,
                                        hand_root_offset=grasp_io.BODEX_SHADOW_ROOT_OFFSET,
                                        displace=np.array([0.1, 0.0, 0.0]))
    assert not any(j.verdict.passed for j in displaced)


def _pad_contacts(val, hand, grasps, h):
    """(body_index, hand_points, object_points, object_normals, mask), each (1, 2, ...): the
    index and thumb tip pads and their projections onto the box faces z = +-h (normals into
    the box), as the refinement hands them over."""
    sc = val.opt
    m, d = sc.model, mujoco.MjData(sc.model)
    d.qpos[:] = sc.qpos_for(grasps.root_pos[0], grasps.root_quat[0], grasps.joints[0])
    mujoco.mj_kinematics(m, d)
    bodies, local, points, normals = [], [], [], []
    for name in ("ff_tip_pad", "th_tip_pad"):
        body, p, _ = hand.candidate(name)
        b = sc.hand_body_ids[body]
        world = d.xpos[b] + d.xmat[b].reshape(3, 3) @ p
        side = np.sign(world[2])
        bodies.append(hand.body_names.index(body)); local.append(p)
        points.append([world[0], world[1], side * h]); normals.append([0.0, 0.0, -side])
    return (np.array([bodies]), np.array([local]), np.array([points]), np.array([normals]),
            np.ones((1, 2), bool))


@pytest.mark.parametrize("offset, raw_stage", [(0.002, "penetration"), (-0.0035, "contact")])
def test_settle_brings_the_pads_onto_the_surface(hand, offset, raw_stage):
    """The pinch on a box 2 mm thicker (pads 1.5 mm inside) or 3.5 mm thinner per side (pads
    4 mm off) than its pads: the raw pose fails penetration / contact; settled on the model
    (mjx_graspadmm.settle), both pads touch within the 2 mm tolerance, nothing penetrates
    beyond the 0.1 mm tolerance (measured: 0.1-0.8 mm off, no penetration), and the grasp
    passes."""
    from mjx_graspadmm.settle import settle

    pieces, grasps = _box_grasp(hand, extra_thickness=offset)
    val = Validator(hand, pieces, np.zeros(3), _jax_squeeze())
    (raw,) = val.validate(grasps, required_groups=["ff", "th"], workers=1)
    assert raw.stage == raw_stage
    half = float(np.abs(pieces[0][:, 2]).max())
    body_index, local, points, normals, mask = _pad_contacts(val, hand, grasps, half)
    settled = settle(val, grasps, hand.body_names, body_index, local, points, normals, mask)
    (v,) = val.validate(settled, required_groups=["ff", "th"], workers=1)
    assert v.ho_penetration_m <= 1e-4 and v.hh_penetration_m <= 1e-4, v
    assert set(v.group_distances) == {"ff", "th"}, v
    assert max(v.group_distances.values()) < 1.5e-3, v.group_distances
    assert v.passed, v     # and it holds under all six disturbances


def test_settle_survivors_settles_once(hand):
    """stages.settle_survivors writes the settled pose into the refinement result and marks it,
    so a second validation of the same result (another friction) judges that same pose: the
    second call changes nothing (bit for bit)."""
    from mjx_graspadmm.stages import settle_survivors

    pieces, grasps = _box_grasp(hand, extra_thickness=0.002)
    val = Validator(hand, pieces, np.zeros(3), _jax_squeeze())
    half = float(np.abs(pieces[0][:, 2]).max())
    body_index, local, points, normals, mask = _pad_contacts(val, hand, grasps, half)
    res = {"root_pos": grasps.root_pos.astype(np.float32),
           "root_quat": grasps.root_quat.astype(np.float32),
           "joints": grasps.joints.astype(np.float32), "body_index": body_index,
           "hand_points": local, "object_points": points, "object_normals": normals,
           "mask": mask}
    first = settle_survivors(val, hand, res, np.array([0]), grasps)
    assert np.abs(res["joints"][0] - grasps.joints[0]).max() > 1e-3   # it moved
    assert np.allclose(res["joints"][0], first.joints[0], atol=1e-6)
    saved = {k: res[k].copy() for k in ("root_pos", "root_quat", "joints")}
    again = settle_survivors(val, hand, res, np.array([0]), first)
    assert again is first
    assert all(np.array_equal(res[k], saved[k]) for k in saved)


def test_qp_stage_by_clarabel_agrees_with_the_batched_projected_gradient():
    """``validate.qp_solver``: 96 random contact sets (3 - 11 contacts on a 4 cm ball, normals
    into it) get the same accept / reject from Clarabel (the default, every e decided by the
    reference) as from the batched projected gradient (measured 256 of 256), the accepted
    ones the same squeeze forces (both from Clarabel's squeeze solve) to 1e-9 N; the
    Clarabel path builds no JAX function."""
    from mjx_graspadmm import validate_qp

    rng = np.random.default_rng(0)
    contacts = []
    for _ in range(96):
        m = int(rng.integers(3, 12))
        n = rng.normal(size=(m, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        contacts.append((-0.02 * n + rng.normal(scale=0.002, size=(m, 3)), n,
                         rng.uniform(0, 1e-3, m)))
    base = Config()
    jax_cfg = dataclasses.replace(base, validate=dataclasses.replace(base.validate,
                                                                     qp_solver="jax"))
    compiled = dict(validate_qp._JAX_FNS)
    by_ref = validate_qp.post_filter_qp(contacts, np.zeros(3), base)
    assert validate_qp._JAX_FNS == compiled
    by_pg = validate_qp.post_filter_qp(contacts, np.zeros(3), jax_cfg)
    thr = base.quality.filter_threshold
    assert all(r[2] for r in by_ref)
    accept = [(a[0] <= thr, b[0] <= thr) for a, b in zip(by_ref, by_pg)]
    assert all(x == y for x, y in accept) and 0 < sum(x for x, _ in accept) < 96
    for a, b in zip(by_ref, by_pg):
        if a[0] <= thr:
            assert np.abs(a[1] - b[1]).max() < 1e-9


def test_real_geometry_model_judges_as_the_menagerie_model(shared_data, hand):
    """The Allegro's default validation model (allegro_right_real.xml) and the Menagerie model
    DexGraspBench evaluates on judge the same grasp alike: the tip pinch on a thin box (tips
    0.5 mm off each face) and the same box 2 mm thicker (penetrating). Same stage, contacts and
    penetration within 1e-6 m, object motion within 0.1 mm and 0.1 deg."""
    from mjx_graspadmm.assets.hands import validation_hand

    real = validation_hand(hand, "")
    menagerie = validation_hand(hand, shared_data / "hands/wonik_allegro/right_hand.xml")
    assert real.mjcf_path.name == "allegro_right_real.xml"
    for extra in (0.0, 0.002):
        pieces, grasps = _box_grasp(hand, extra_thickness=extra)
        a, b = (Validator(h, pieces, np.zeros(3), _jax_squeeze()).validate(
            grasps, required_groups=["ff", "th"], workers=1)[0] for h in (real, menagerie))
        assert (a.stage, a.passed, a.num_contacts) == (b.stage, b.passed, b.num_contacts), (a, b)
        assert abs(a.ho_penetration_m - b.ho_penetration_m) <= 1e-6
        if np.isfinite(b.displacement_m):
            assert abs(a.displacement_m - b.displacement_m) <= 1e-4
            assert abs(a.rotation_deg - b.rotation_deg) <= 0.1
    assert extra and a.stage == "penetration"

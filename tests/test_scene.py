"""Scene builders: the optimisation scene (Dexonomy's, also through MJX) and the evaluation scene
(DexGraspBench's)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import yaml
from mujoco import mjx

from mjx_graspadmm.assets.hands import HANDS_DIR, HandError, load_hand
from mjx_graspadmm.config import SceneConfig
from mjx_graspadmm.scene import SPHERE_SUFFIX, build_evaluation_scene, build_optimisation_scene

CUBE = np.array([[x, y, z] for x in (-.03, .03) for y in (-.03, .03) for z in (-.03, .03)])
# Two pieces: a 6 cm cube with a 2 cm-wide post on top (a non-convex union).
PIECES = [CUBE, CUBE * [1 / 3, 1 / 3, 1] + [0, 0, 0.05]]


@pytest.fixture(scope="module")
def hand():
    # The all-capsule Allegro: the sphere-chain and self-collision facts below are its own.
    return load_hand("allegro_right_capsules")


@pytest.fixture(scope="module")
def opt_scene(hand):
    return build_optimisation_scene(hand, PIECES, SceneConfig())


def test_optimisation_scene_follows_protocol(opt_scene):
    m = opt_scene.model
    assert m.opt.timestep == 0.002 and np.all(m.opt.gravity == 0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert (m.opt.iterations, m.opt.ls_iterations) == (10, 8)   # the refinement's budget
    assert np.all(m.geom_condim == 1)
    hg, og = opt_scene.hand_geoms, opt_scene.object_geoms
    assert len(og) == 2 and len(hg) == 21
    # Only hand-object pairs can collide; the capsules through their sphere chains.
    chain = opt_scene.mjx_spheres
    capsule = m.geom_type[hg] == mujoco.mjtGeom.mjGEOM_CAPSULE
    assert capsule.sum() == 20 and len(chain) >= 2 * 20
    assert np.all(m.geom_contype[hg[~capsule]] == 1) and np.all(m.geom_contype[chain] == 1)
    assert np.all(m.geom_contype[hg[capsule]] == 2)   # 2 & the pieces' conaffinity 1 = 0
    assert np.all(m.geom_conaffinity[hg] == 0) and np.all(m.geom_conaffinity[chain] == 0)
    assert np.all(m.geom_contype[og] == 0) and np.all(m.geom_conaffinity[og] == 1)
    assert np.allclose(m.geom_solref[hg], [0.005, 1.0]) and np.allclose(m.geom_solref[chain],
                                                                         [0.005, 1.0])
    assert np.allclose(m.geom_solimp[hg], [0.9, 0.99, 0.001, 0.5, 2.0])
    assert np.allclose(m.jnt_margin[1:], 0.1)  # every hand joint; the free root has none
    assert np.allclose(m.actuator_gainprm[:, 0], 5.0) and m.nu == 16
    assert m.eq_type[0] == mujoco.mjtEq.mjEQ_WELD and m.eq_data[0, 10] == 10.0
    assert m.body_jntnum[opt_scene.object_body] == 0  # object fixed
    # No max_geom_pairs numeric (default 0 = MJX culls no pair), 32 contact points.
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_NUMERIC, i) for i in range(m.nnumeric)]
    assert names == ["max_contact_points"] and list(m.numeric_data) == [32.0]


def test_evaluation_scene_follows_protocol(hand):
    ev = build_evaluation_scene(hand, PIECES, np.array([0, 0, 0.004]), SceneConfig())
    m = ev.model
    assert m.opt.timestep == 0.004 and np.all(m.opt.gravity == 0)
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.noslip_iterations == 2 and m.opt.impratio == 10
    assert np.all(m.geom_condim == 4)
    assert np.allclose(m.geom_friction[:, :2], [0.6, 0.02])
    assert abs(m.body_mass[ev.object_body] - 0.1) < 1e-9
    assert np.allclose(m.body_ipos[ev.object_body], [0, 0, 0.004])
    assert m.jnt_type[m.body_jntadr[ev.object_body]] == mujoco.mjtJoint.mjJNT_FREE
    assert np.allclose(m.eq_solimp[0], [0.9, 0.95, 0.001, 0.5, 2.0])
    # DexGraspBench's contact softness on every hand geom; the object keeps MuJoCo's defaults.
    assert np.allclose(m.geom_solref[ev.hand_geoms], [0.005, 1.0])
    assert np.allclose(m.geom_solimp[ev.hand_geoms], [0.5, 0.99, 0.0001, 0.5, 2.0])
    assert np.allclose(m.geom_solref[ev.object_geoms], [0.02, 1.0])
    low = build_evaluation_scene(hand, PIECES, np.zeros(3), SceneConfig(), friction=0.1,
                                 torsional_friction=0.0)
    assert np.allclose(low.model.geom_friction[:, :2], [0.1, 0.0])


def _grasp_start(scene):
    # Palm 2 cm beside the cube's +x face, palm normal (local +x) facing the cube (-x world).
    rot = np.array([[-1, 0, 0], [0, -1, 0], [0, 0, 1.0]])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.ravel())
    return scene.qpos_for(np.array([0.0611 + 0.02, 0, 0.03]), quat, np.zeros(16))


def test_solver_budget_reaches_the_optimisation_scene_only(hand):
    """``scene.opt_solver_iterations`` / ``opt_ls_iterations`` set the refinement scene's
    Newton budget (here 20 / 16, not the defaults 10 / 8); the evaluation scene keeps MuJoCo's
    100 / 50."""
    cfg = SceneConfig(opt_solver_iterations=20, opt_ls_iterations=16)
    model = build_optimisation_scene(hand, PIECES, cfg).model
    opt, mx_opt = model.opt, mjx.put_model(model).opt   # the refiner's MJX model carries it
    ev = build_evaluation_scene(hand, PIECES, np.zeros(3), cfg).model.opt
    assert (opt.iterations, opt.ls_iterations) == (20, 16)
    assert (int(mx_opt.iterations), int(mx_opt.ls_iterations)) == (20, 16)
    assert (ev.iterations, ev.ls_iterations) == (100, 50)


def test_loose_weld_holds_idle_root_and_yields_to_contact_on_cpu(opt_scene):
    """Dexonomy's optimisation weld (solimp 0.01..0.095) keeps a hand holding its pose near its
    mocap, within 5 mm over 500 steps (measured 2.3 mm), yet lets forces move the wrist: fingers
    closing on the fixed cube push the root > 2 cm away (measured 5.8 cm) while the hand stays
    finite and in contact."""
    m = opt_scene.model
    assert np.allclose(m.eq_solimp[0], [0.01, 0.095, 1.0, 0.5, 2.0])
    moved = []
    for ctrl in (None, [0, 1.2, 1.0, 0.8] * 3 + [1.0, 0.5, 0.5, 0.5]):
        d = mujoco.MjData(m)
        d.qpos[:] = _grasp_start(opt_scene)
        mujoco.mj_forward(m, d)
        d.mocap_pos[0] = d.xpos[1]
        d.mocap_quat[0] = d.xquat[1]
        d.ctrl[:] = d.qpos[opt_scene.joint_qpos_adr] if ctrl is None else ctrl
        for _ in range(50):  # as in the refinement: velocities zeroed every 10 substeps
            d.qvel[:] = 0
            mujoco.mj_step(m, d, 10)
        moved.append(np.linalg.norm(d.xpos[1] - d.mocap_pos[0]))
        assert np.all(np.isfinite(d.qpos))
    assert moved[0] < 5e-3 and moved[1] > 2e-2
    assert d.ncon > 0


def test_batched_mjx_step_under_jit_no_nan(opt_scene):
    """50 steps of the refinement's step (``mjx_collision.step`` at the default pair budget),
    4 worlds under jit: finite, fingers moving toward their targets, contacts found."""
    from mjx_graspadmm import mjx_collision

    budget = mjx_collision.PairBudget.from_config(SceneConfig())
    mx = mjx.put_model(opt_scene.model)
    q0 = _grasp_start(opt_scene)
    batch = 4
    rng = np.random.default_rng(0)
    qpos = np.tile(q0, (batch, 1))
    qpos[:, opt_scene.joint_qpos_adr] = rng.uniform(0.0, 0.8, (batch, 16))
    ctrl = np.tile([0, 1.2, 1.0, 0.8] * 3 + [1.0, 0.5, 0.5, 0.5], (batch, 1))

    @jax.jit
    def rollout(qpos, ctrl):
        def one(q, u):
            d = mjx.make_data(mx).replace(qpos=q, ctrl=u)
            d = mjx.forward(mx, d)
            d = d.replace(mocap_pos=d.xpos[1][None], mocap_quat=d.xquat[1][None])

            def body(d, _):
                return mjx_collision.step(mx, d, budget), None

            d, _ = jax.lax.scan(body, d, None, length=50)
            return d.qpos, d.qvel, jnp.min(d._impl.contact.dist)
        return jax.vmap(one)(qpos, ctrl)

    q, v, dmin = rollout(jnp.asarray(qpos), jnp.asarray(ctrl))
    assert bool(jnp.all(jnp.isfinite(q))) and bool(jnp.all(jnp.isfinite(v)))
    # Fingers moved toward their targets (joint 1 of each finger target 1.2 rad).
    assert float(jnp.mean(q[:, opt_scene.joint_qpos_adr[1]])) > float(np.mean(qpos[:, 8]))
    assert bool(jnp.all(dmin < 0.05))  # contacts are being found between hand and object


def test_mjx_sees_every_penetrating_pair_cpu_mujoco_sees(hand):
    """The hand sunk into a 30 cm cube (one piece): CPU MuJoCo reports all 20 capsules and the
    palm penetrating. MJX with the default budget (no pair cull) reports the same 21 geoms; with
    MJX's cull at 8 pairs per (geom type, piece) group it would see at most 8 of the capsules,
    the failure that let refined fingertips sink 3 mm into a cracker box unseen."""
    big = CUBE * 5
    seen = {}
    for pairs in (0, 8):
        # (contact points unlimited here: 21 deep pairs emit more than the default 32)
        # (the capsules themselves collide here, not their sphere chains)
        sc = build_optimisation_scene(hand, [big], SceneConfig(mjx_max_geom_pairs=pairs,
                                                               mjx_max_contact_points=128,
                                                               mjx_capsule_spheres=0.0))
        m = sc.model
        q = sc.qpos_for(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(hand.num_joints))
        d = mujoco.MjData(m)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        cpu = {int(g) for c in d.contact[:d.ncon] for g in c.geom if c.dist < 0
               and g in set(sc.hand_geoms.tolist())}
        mx = mjx.put_model(m)
        dx = jax.jit(mjx.forward)(mx, mjx.make_data(mx).replace(qpos=jnp.asarray(q)))
        c = dx._impl.contact
        hit = np.asarray(c.dist) < 0
        seen[pairs] = {int(g) for g in np.asarray(c.geom)[hit].ravel()
                       if g in set(sc.hand_geoms.tolist())}
        seen[f"cpu{pairs}"] = cpu
    assert len(seen["cpu0"]) == 21 and seen[0] == seen["cpu0"]
    assert len(seen[8]) <= 9  # 8 capsules + the palm box: 12 penetrating capsules unseen


def test_sphere_chains_cover_their_capsules(opt_scene):
    """Each hand capsule's chain (``scene.mjx_capsule_spheres`` = 5 mm): spheres of the
    capsule's radius in its body, centres on its axis from end to end at most 5 mm apart, so
    the capsule stands out of the chain by at most r - sqrt(r^2 - 2.5^2 mm^2) (0.26 mm for
    the Allegro's 12 mm links) and the chain never stands out of the capsule."""
    m = opt_scene.model
    names = [m.geom(g).name for g in opt_scene.mjx_spheres]
    for g in opt_scene.hand_geoms:
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
            continue
        mine = [s for s, n in zip(opt_scene.mjx_spheres, names)
                if n.startswith(m.geom(g).name + SPHERE_SUFFIX)]
        r, half = m.geom_size[g][:2]
        assert np.allclose(m.geom_size[mine, 0], r) and np.all(m.geom_bodyid[mine] == m.geom_bodyid[g])
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.geom_quat[g])
        local = (m.geom_pos[mine] - m.geom_pos[g]) @ rot.reshape(3, 3)   # capsule frame
        assert np.abs(local[:, :2]).max() < 1e-9
        z = np.sort(local[:, 2])
        assert abs(z[0] + half) < 1e-9 and abs(z[-1] - half) < 1e-9
        assert np.diff(z).max() <= 0.005 + 1e-9
        assert r - np.sqrt(r * r - (np.diff(z).max() / 2) ** 2) <= 0.265e-3


def _coupled_allegro(tmp_path, actuation: dict):
    raw = yaml.safe_load((HANDS_DIR / "allegro_right.yaml").read_text())
    raw["mjcf"] = str(HANDS_DIR / raw["mjcf"])
    raw["actuation"] = actuation
    path = tmp_path / "coupled.yaml"
    path.write_text(yaml.safe_dump(raw))
    return load_hand(spec=path)


def test_coupled_actuation_drives_the_sum_with_a_force_limit(tmp_path, hand):
    """A spec ``actuation`` coupling (the Shadow hand's J2 + J1 as DexGraspBench drives it): one
    tendon actuator on the sum, |force| <= forcerange, no ctrlrange; the optimisation scene
    keeps one actuator per joint."""
    coupled = _coupled_allegro(tmp_path, {"couplings": [["ffj2", "ffj3"]], "forcerange": 0.2,
                                          "ctrl_limited": False})
    cfg = SceneConfig()
    box = [np.array([[x, y, z] for x in (-.02, .02) for y in (-.02, .02) for z in (-.02, .02)])]
    ev = build_evaluation_scene(coupled, box, np.zeros(3), cfg)
    assert ev.model.nu == hand.num_joints - 1 and ev.model.ntendon == 1
    assert build_optimisation_scene(coupled, box, cfg).model.nu == hand.num_joints
    joints = np.linspace(0.1, 0.4, hand.num_joints)
    ctrl = ev.ctrl_for(joints)
    assert ctrl.shape == (hand.num_joints - 1,)
    assert abs(ctrl[2] - (joints[2] + joints[3])) < 1e-12 and abs(ctrl[0] - joints[0]) < 1e-12
    m = ev.model
    assert not m.actuator_ctrllimited.any() and np.allclose(m.actuator_forcerange, [-0.2, 0.2])
    d = mujoco.MjData(m)
    d.qpos[:] = ev.qpos_for(np.array([0.0, 0.0, 0.3]), np.array([1.0, 0, 0, 0]), joints)
    d.mocap_pos[ev.mocap_id] = [0.0, 0.0, 0.3]
    d.ctrl[:] = ctrl + 3.0          # far past the targets: every actuator saturates
    mujoco.mj_forward(m, d)
    assert np.allclose(np.abs(d.actuator_force), 0.2, atol=1e-9)
    # The tendon puts the same torque on both coupled joints.
    dof2, dof3 = ev.joint_dof_adr[2], ev.joint_dof_adr[3]
    assert abs(d.qfrc_actuator[dof2] - d.qfrc_actuator[dof3]) < 1e-9
    assert abs(d.qfrc_actuator[dof2] - 0.2) < 1e-9
    default = build_evaluation_scene(hand, box, np.zeros(3), cfg)
    assert default.model.nu == hand.num_joints and default.model.actuator_ctrllimited.all()
    assert np.allclose(default.ctrl_map, np.eye(hand.num_joints))
    assert default.kp == cfg.eval_kp and np.allclose(default.model.actuator_biasprm[:, 2], 0)


def test_spec_gains_drive_the_evaluation_scene(tmp_path):
    """``actuation.kp`` / ``kv`` (the Menagerie LEAP's 3 / 0.01) replace ``scene.eval_kp`` in
    the evaluation scene: actuator force = kp (target - q) - kv qdot to 1e-9; the optimisation
    scene keeps ``scene.opt_kp``."""
    hand = _coupled_allegro(tmp_path, {"kp": 3.0, "kv": 0.01})
    cfg = SceneConfig()
    box = [np.array([[x, y, z] for x in (-.02, .02) for y in (-.02, .02) for z in (-.02, .02)])]
    ev = build_evaluation_scene(hand, box, np.zeros(3), cfg)
    assert ev.kp == 3.0 and build_optimisation_scene(hand, box, cfg).kp == cfg.opt_kp
    m = ev.model
    d = mujoco.MjData(m)
    joints = np.full(hand.num_joints, 0.2)
    d.qpos[:] = ev.qpos_for(np.array([0.0, 0.0, 0.3]), np.array([1.0, 0, 0, 0]), joints)
    d.qvel[ev.joint_dof_adr] = 0.5
    d.ctrl[:] = ev.ctrl_for(joints + 0.1)
    mujoco.mj_forward(m, d)
    assert np.allclose(d.actuator_force, 3.0 * 0.1 - 0.01 * 0.5, atol=1e-9)


def test_joint_frictionloss_stays_out_of_the_optimisation_scene(tmp_path, hand):
    """An Allegro copy with 0.01 N m frictionloss on its 16 joints (as the Menagerie Shadow
    has): the optimisation scene drops it, so MJX allots the plain Allegro's constraint rows
    (16 fewer than with frictionloss); the evaluation scene keeps 0.01 on every finger dof."""
    spec = mujoco.MjSpec.from_file(str(hand.mjcf_path))
    for joint in spec.joints:
        joint.frictionloss = 0.01
    xml = tmp_path / "allegro_frictionloss.xml"
    xml.write_text(spec.to_xml())
    rough = load_hand(spec=HANDS_DIR / "allegro_right_capsules.yaml", mjcf=xml)
    plain_opt = build_optimisation_scene(hand, PIECES, SceneConfig()).model
    rough_opt = build_optimisation_scene(rough, PIECES, SceneConfig()).model
    rough_eval = build_evaluation_scene(rough, PIECES, np.zeros(3), SceneConfig()).model
    assert not rough_opt.dof_frictionloss.any()
    nefc = [int(mjx.make_data(m)._impl.nefc) for m in (plain_opt, rough_opt)]
    assert nefc[0] == nefc[1]
    fingers = rough_eval.dof_frictionloss[rough_eval.dof_frictionloss > 0]
    assert fingers.size == 16 and np.allclose(fingers, 0.01)


@pytest.mark.parametrize("actuation, message", [
    ({"couplings": [["ffj2", "nope"]]}, "unknown joint 'nope'"),
    ({"couplings": [["ffj2", "ffj3"], ["ffj3", "mfj0"]]}, "lists joint 'ffj3' twice"),
    ({"couplings": [["ffj2"]]}, "list >= 2 joints"),
    ({"forcerange": -1}, "forcerange must be a positive number"),
    ({"gain": 3}, "actuation must be a mapping with keys"),
    ({"kp": 0}, "actuation.kp must be a positive number"),
    ({"kp": True}, "actuation.kp must be a positive number"),
    ({"kv": -0.01}, "actuation.kv must be a number >= 0"),
])
def test_actuation_spec_errors_name_the_problem(tmp_path, actuation, message):
    with pytest.raises(HandError, match=message):
        _coupled_allegro(tmp_path, actuation)


def test_finger_self_collision_pairs_match_cpu_mujoco(hand):
    """``scene.mjx_self_collision_links`` = 3: 54 explicit pairs (the last 3 links of each of
    the 4 fingers against each other finger's, 6 finger pairs x 3 x 3). Index and middle
    finger abducted into each other (ffj0 -0.47, mfj0 +0.47): CPU MuJoCo reports one hand-hand
    contact, ff_tip-mf_tip at -1.36 mm; MJX reports the same pair within 0.05 mm. With 0 the
    scene has no pairs and MJX no hand-hand contact."""
    away = [CUBE + [0.3, 0, 0]]          # the object out of reach: only hand-hand contacts
    joints = np.zeros(hand.num_joints)
    joints[[0, 4]] = -0.47, 0.47
    joints[[1, 5]] = 0.3
    found = {}
    for links in (0, 3):
        sc = build_optimisation_scene(hand, away, SceneConfig(mjx_self_collision_links=links))
        m = sc.model
        q = sc.qpos_for(np.zeros(3), np.array([1.0, 0, 0, 0]), joints)
        d = mujoco.MjData(m)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        cpu = {tuple(sorted(m.geom(g).name for g in c.geom)): c.dist
               for c in d.contact[:d.ncon] if c.dist < 0}
        mx = mjx.put_model(m)
        dx = jax.jit(mjx.forward)(mx, mjx.make_data(mx).replace(qpos=jnp.asarray(q)))
        c = dx._impl.contact
        dist, geoms = np.asarray(c.dist), np.asarray(c.geom)
        found[links] = (m.npair, cpu, {tuple(sorted(m.geom(g).name for g in gg)): dd
                                       for dd, gg in zip(dist, geoms) if dd < 0})
    assert found[0][0] == 0 and not found[0][2]
    npair, cpu, gpu = found[3]
    assert npair == 54 and list(cpu) == [("ff_tip", "mf_tip")], cpu
    assert abs(cpu[("ff_tip", "mf_tip")] + 1.36e-3) < 0.01e-3
    assert list(gpu) == list(cpu) and abs(gpu[("ff_tip", "mf_tip")] - cpu[("ff_tip", "mf_tip")]) < 5e-5

"""MjSpec scene builders: the optimisation scene (Dexonomy's refinement) and the evaluation
scene (DexGraspBench's).

Both scenes hold one hand (its MJCF, visual-only geoms stripped, a free joint on the root body
held by a weld to a mocap body, one position actuator per spec joint) and one object made of
convex pieces, in the object frame (= world frame; the object sits at the origin).

- Optimisation scene: gravity off, pyramidal cones, condim 1, object static; only hand-object
  pairs collide (hand geoms contype=1/conaffinity=0, object pieces contype=0/conaffinity=1),
  so MJX spends nothing on hand self-collision (checked exactly on the CPU instead). Each hand
  capsule collides through a chain of spheres (``SceneConfig.mjx_capsule_spheres``), MJX's
  sphere-mesh collider being exact where its capsule-mesh one misses contacts. The object
  pieces are capped at a small hull budget for MJX.
- Evaluation scene: elliptic cones, noslip, condim 4 with configured friction, the object on a
  free joint with mass ``SceneConfig.object_mass``; hand-hand and hand-object pairs collide.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import mujoco
import numpy as np

from mjx_graspadmm.assets.geom_primitives import geom_spheres
from mjx_graspadmm.assets.hands import PER_JOINT, Actuation, HandAsset, freeze_inertias
from mjx_graspadmm.config import SceneConfig

MOCAP_BODY = "hand_mocap"
OBJECT_BODY = "object"
ROOT_JOINT = "hand_root"
OBJECT_JOINT = "object_root"


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """A compiled scene and the indices later stages need.

    Attributes:
      model: the compiled MjModel.
      root_qpos_adr: qpos address of the hand's free joint (7 values: xyz, wxyz).
      joint_qpos_adr: (nj,) qpos addresses of the hand joints, spec order.
      joint_dof_adr: (nj,) dof addresses of the hand joints.
      ctrl_map: (nu, nj) ctrl = ctrl_map @ joint targets: one row per position actuator, a
        one on its joint or, for a coupled group (``HandAsset.actuation``), on each of its joints.
      mocap_id: mocap index of the weld target of the hand root.
      object_body: body id of the object.
      hand_geoms: (G_h,) collision geoms of the hand.
      object_geoms: (P,) geoms of the object pieces.
      hand_body_ids: body name -> id for the hand's bodies.
      object_qpos_adr: qpos address of the object's free joint (evaluation scene), else -1.
      mjx_spheres: (S,) the sphere chains standing in for the hand's capsules in MJX's
        collision (optimisation scene, ``SceneConfig.mjx_capsule_spheres``); these are not
        hand geometry of their own, so the later stages skip them.
    """

    model: mujoco.MjModel
    root_qpos_adr: int
    joint_qpos_adr: np.ndarray
    joint_dof_adr: np.ndarray
    ctrl_map: np.ndarray
    mocap_id: int
    object_body: int
    hand_geoms: np.ndarray
    object_geoms: np.ndarray
    hand_body_ids: dict
    object_qpos_adr: int = -1
    mjx_spheres: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, int))

    @property
    def kp(self) -> float:
        """Position gain of the hand's actuators (N·m/rad; one for all, see ``_hand_spec``)."""
        return float(self.model.actuator_gainprm[0, 0])

    def qpos_for(self, root_pos: np.ndarray, root_quat: np.ndarray,
                 joints: np.ndarray) -> np.ndarray:
        """A full qpos (hand pose in the object frame; object, if free, at the origin)."""
        q = self.model.qpos0.copy()
        q[self.root_qpos_adr:self.root_qpos_adr + 3] = root_pos
        q[self.root_qpos_adr + 3:self.root_qpos_adr + 7] = root_quat
        q[self.joint_qpos_adr] = joints
        return q

    def reset_at(self, model: mujoco.MjModel, data: mujoco.MjData, root_pos, root_quat,
                 joints) -> np.ndarray:
        """Reset ``data`` (of ``model``, this scene's model or a copy) to the hand pose, the
        root quaternion normalised, with the root weld's mocap target on it; returns the qpos."""
        mujoco.mj_resetData(model, data)
        q0 = self.qpos_for(root_pos, np.asarray(root_quat) / np.linalg.norm(root_quat), joints)
        data.qpos[:] = q0
        data.mocap_pos[self.mocap_id] = root_pos
        data.mocap_quat[self.mocap_id] = q0[self.root_qpos_adr + 3:self.root_qpos_adr + 7]
        return q0

    def ctrl_for(self, joints: np.ndarray) -> np.ndarray:
        """(nu,) position targets that hold the hand joints at ``joints`` (nj,)."""
        return self.ctrl_map @ np.asarray(joints, np.float64)


def _hand_spec(hand: HandAsset, kp: float, joint_margin: float | None,
               actuation: Actuation = PER_JOINT, kv: float = 0.0) -> mujoco.MjSpec:
    """The hand's MjSpec with visual geoms removed, a free root joint and fresh actuators: one
    position actuator per joint, or per coupled group of ``actuation`` on a fixed tendon."""
    spec = mujoco.MjSpec.from_file(str(hand.mjcf_path))
    # Freeze every body's inertia as compiled from the full model: many hands (the Menagerie
    # ones) take their mass from the visual meshes removed below.
    freeze_inertias(spec)
    for geom in list(spec.geoms):
        if geom.contype == 0 and geom.conaffinity == 0:
            spec.delete(geom)
    for mesh in list(spec.meshes):
        if not any(g.type == mujoco.mjtGeom.mjGEOM_MESH and g.meshname == mesh.name
                   for g in spec.geoms):
            spec.delete(mesh)
    for act in list(spec.actuators):
        spec.delete(act)
    for key in list(spec.keys):
        spec.delete(key)
    for tendon in list(spec.tendons):  # coupled joints are handled by the spec joint list
        spec.delete(tendon)
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    root = spec.body(hand.root_body)
    root.add_freejoint(name=ROOT_JOINT)
    if joint_margin is not None:
        for jname in hand.joint_names:
            spec.joint(jname).margin = joint_margin
    for group in actuator_groups(hand, actuation):
        names = [hand.joint_names[j] for j in group]
        if len(group) == 1:
            act = spec.add_actuator(name=f"act_{names[0]}", target=names[0],
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
        else:
            tendon = spec.add_tendon(name=f"coupling_{names[0]}")
            for n in names:
                tendon.wrap_joint(n, 1.0)
            act = spec.add_actuator(name=f"act_{names[0]}", target=tendon.name,
                                    trntype=mujoco.mjtTrn.mjTRN_TENDON)
        act.set_to_position(kp=kp, kv=kv)
        if actuation.ctrl_limited:
            act.ctrlrange = hand.joint_ranges[list(group)].sum(axis=0)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        if actuation.forcerange is not None:
            act.forcerange = [-actuation.forcerange, actuation.forcerange]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    mocap = spec.worldbody.add_body(name=MOCAP_BODY, mocap=True)
    mocap.pos = root.pos
    mocap.quat = root.quat
    return spec


def actuator_groups(hand: HandAsset, actuation: Actuation) -> list[tuple[int, ...]]:
    """Joint-index groups, one per actuator, in joint order of each group's first joint."""
    coupled = {j: g for g in actuation.couplings for j in g}
    groups = []
    for j in range(hand.num_joints):
        if j not in coupled:
            groups.append((j,))
        elif coupled[j][0] == j:
            groups.append(coupled[j])
    return groups


def _add_weld(spec: mujoco.MjSpec, hand: HandAsset, torquescale: float,
              solimp: Sequence[float] | None = None) -> None:
    eq = spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name1=MOCAP_BODY, name2=hand.root_body,
                           objtype=mujoco.mjtObj.mjOBJ_BODY)
    # anchor (3), relative pose pos (3) + quat (4) = identity, torquescale, unused, so the root tracks the mocap frame.
    eq.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, torquescale, 0], dtype=np.float64)
    if solimp is not None:
        eq.solimp = list(solimp)


def _add_object_pieces(spec: mujoco.MjSpec, body: mujoco.MjsBody, pieces: Sequence[np.ndarray],
                       max_hull_vertices: int, **geom_kwargs) -> None:
    if not pieces:
        raise ValueError("object has no convex pieces")
    for i, verts in enumerate(pieces):
        verts = np.asarray(verts, dtype=np.float64)
        if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) < 4:
            raise ValueError(f"object piece {i}: expected (V >= 4, 3) vertices, got {verts.shape}")
        if not np.all(np.isfinite(verts)):
            raise ValueError(f"object piece {i}: non-finite vertices")
        mesh = spec.add_mesh(name=f"object_piece_{i}", uservert=verts.ravel().tolist())
        mesh.maxhullvert = max_hull_vertices
        body.add_geom(name=f"object_piece_{i}", type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=f"object_piece_{i}", **geom_kwargs)


SPHERE_SUFFIX = "__mjx_sphere"
# contype of a hand capsule replaced by its sphere chain: collides with nothing (the object
# pieces have contype 0 / conaffinity 1) but stays a collision geom for the later stages.
_NO_PAIR_CONTYPE = 2


def _name_geoms(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Names the unnamed geoms (Menagerie hands have them), so a geom added later can refer to
    its source by name; returns the compiled spec."""
    for i, geom in enumerate(spec.geoms):
        if not geom.name:
            geom.name = f"hand_geom_{i}"
    return spec.compile()


def _capsules_as_spheres(spec: mujoco.MjSpec, spacing: float) -> None:
    """Each hand capsule collides as a chain of spheres of its radius, at most ``spacing``
    apart along its axis, in the same body; the capsule itself stops colliding (see
    ``SceneConfig.mjx_capsule_spheres`` for why)."""
    compiled = _name_geoms(spec)
    for g in range(compiled.ngeom):
        if compiled.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
            continue
        gname = compiled.geom(g).name
        centres, radii = geom_spheres(compiled, g, spacing)    # capsule frame
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, compiled.geom_quat[g])
        geom = spec.geom(gname)
        body = spec.body(compiled.body(compiled.geom_bodyid[g]).name)
        for k, (centre, radius) in enumerate(zip(centres, radii)):
            sphere = body.add_geom(name=f"{gname}{SPHERE_SUFFIX}{k}",
                                   type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0],
                                   pos=compiled.geom_pos[g] + rot.reshape(3, 3) @ centre)
            sphere.contype, sphere.conaffinity, sphere.condim = 1, 0, 1
            sphere.solref, sphere.solimp = list(geom.solref), list(geom.solimp)
            sphere.margin = sphere.gap = 0.0
            sphere.group = geom.group
            sphere.mass = 0.0
        geom.contype = _NO_PAIR_CONTYPE


def _finger_pairs(spec: mujoco.MjSpec, hand: HandAsset, links: int, cfg: SceneConfig) -> None:
    """Explicit collision pairs between the collision geoms of the last ``links`` bodies of
    each finger group and those of every other finger (not the root body's group), with the
    optimisation scene's contact softness. The geoms' own contype/conaffinity (hand-object
    only) stay as they are, so MJX checks just these hand-hand pairs. Capsule pairs are
    cheap in MJX; a hand of meshes gets convex mesh-mesh pairs, which cost far more."""
    compiled = _name_geoms(spec)
    fingers = [bodies[-links:] for bodies in hand.groups.values()
               if hand.root_body not in bodies]
    per_finger = []
    for bodies in fingers:
        ids = {compiled.body(b).id for b in bodies}
        per_finger.append([compiled.geom(g).name for g in range(compiled.ngeom)
                           if compiled.geom_bodyid[g] in ids
                           and SPHERE_SUFFIX not in compiled.geom(g).name
                           and (compiled.geom_contype[g] or compiled.geom_conaffinity[g])])
    for a in range(len(per_finger)):
        for b in range(a + 1, len(per_finger)):
            for g1 in per_finger[a]:
                for g2 in per_finger[b]:
                    spec.add_pair(geomname1=g1, geomname2=g2, condim=1,
                                  solref=list(cfg.hand_solref), solimp=list(cfg.hand_solimp))


def _finish(spec: mujoco.MjSpec, hand: HandAsset, actuation: Actuation = PER_JOINT) -> Scene:
    model = spec.compile()
    root_j = model.joint(ROOT_JOINT)
    jq = np.array([model.jnt_qposadr[model.joint(j).id] for j in hand.joint_names])
    jd = np.array([model.jnt_dofadr[model.joint(j).id] for j in hand.joint_names])
    ctrl_map = np.zeros((model.nu, hand.num_joints))
    for group in actuator_groups(hand, actuation):
        ctrl_map[model.actuator(f"act_{hand.joint_names[group[0]]}").id, list(group)] = 1.0
    obj = model.body(OBJECT_BODY).id
    hand_ids = {b: model.body(b).id for b in hand.body_names}
    hand_set = set(hand_ids.values())
    stand_in = {g for g in range(model.ngeom) if SPHERE_SUFFIX in (model.geom(g).name or "")}
    hand_geoms = np.array([g for g in range(model.ngeom)
                           if model.geom_bodyid[g] in hand_set and g not in stand_in])
    obj_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] == obj])
    obj_qadr = -1
    if model.body_jntnum[obj] > 0:
        obj_qadr = int(model.jnt_qposadr[model.body_jntadr[obj]])
    return Scene(model=model, root_qpos_adr=int(model.jnt_qposadr[root_j.id]),
                 joint_qpos_adr=jq, joint_dof_adr=jd, ctrl_map=ctrl_map,
                 mocap_id=int(model.body_mocapid[model.body(MOCAP_BODY).id]), object_body=obj,
                 hand_geoms=hand_geoms, object_geoms=obj_geoms, hand_body_ids=hand_ids,
                 object_qpos_adr=obj_qadr, mjx_spheres=np.array(sorted(stand_in), int))


def _scene_spec(hand: HandAsset, name: str, kp: float, joint_margin: float | None,
                timestep: float, cone, actuation: Actuation = PER_JOINT,
                kv: float = 0.0) -> mujoco.MjSpec:
    """The hand's spec (:func:`_hand_spec`) with the options both scenes share: implicit-fast
    integration and no gravity, as in Dexonomy's and DexGraspBench's scenes."""
    spec = _hand_spec(hand, kp=kp, joint_margin=joint_margin, actuation=actuation, kv=kv)
    spec.modelname = name
    opt = spec.option
    opt.timestep = timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.gravity = [0.0, 0.0, 0.0]
    opt.cone = cone
    return spec


def build_optimisation_scene(hand: HandAsset, pieces: Sequence[np.ndarray], cfg: SceneConfig,
                             max_hull_vertices: int = 32) -> Scene:
    """The refinement scene (Dexonomy's optimisation scene): stiff contacts and joint limits,
    pyramidal cones, condim 1, no joint frictionloss; ``pieces`` are convex-piece vertices
    (metres, object frame)."""
    spec = _scene_spec(hand, f"opt_{hand.name}", cfg.opt_kp, cfg.joint_margin, cfg.opt_timestep,
                       mujoco.mjtCone.mjCONE_PYRAMIDAL)
    spec.option.iterations = cfg.opt_solver_iterations
    spec.option.ls_iterations = cfg.opt_ls_iterations
    for geom in spec.geoms:
        geom.contype, geom.conaffinity, geom.condim = 1, 0, 1
        geom.solref = list(cfg.hand_solref)
        geom.solimp = list(cfg.hand_solimp)
        geom.margin = 0.0
        geom.gap = 0.0
    # Dexonomy's optimisation scene gives joint limits the same stiff solref/solimp as contacts.
    # Joint frictionloss is dropped: in MJX every frictionloss dof is one more constraint row in
    # every Newton iteration of every world (the Menagerie LEAP's 16 rows of 0.001 N m and the
    # Shadow's 22 of 0.01 N m), and the kp 5 targets dwarf it. The evaluation scene keeps it.
    for joint in spec.joints:
        if joint.type != mujoco.mjtJoint.mjJNT_FREE:
            joint.solref_limit = list(cfg.hand_solref)
            joint.solimp_limit = list(cfg.hand_solimp)
            joint.frictionloss = 0.0
    if cfg.mjx_capsule_spheres > 0:
        _capsules_as_spheres(spec, cfg.mjx_capsule_spheres)
    if cfg.mjx_self_collision_links > 0:
        _finger_pairs(spec, hand, cfg.mjx_self_collision_links, cfg)
    _add_weld(spec, hand, cfg.opt_weld_torquescale, solimp=cfg.opt_weld_solimp)
    body = spec.worldbody.add_body(name=OBJECT_BODY)
    # The object pieces carry the hand's solref/solimp too: MuJoCo averages the two geoms'
    # parameters, and the default 0.02 s time constant on the object side would let links
    # sink ~2.5x deeper under the spring forces.
    _add_object_pieces(spec, body, pieces, max_hull_vertices, contype=0, conaffinity=1, condim=1,
                       solref=list(cfg.hand_solref), solimp=list(cfg.hand_solimp))
    if cfg.mjx_max_geom_pairs > 0:  # 0: no numeric, so MJX culls nothing
        spec.add_numeric(name="max_geom_pairs", data=[float(cfg.mjx_max_geom_pairs)])
    spec.add_numeric(name="max_contact_points", data=[float(cfg.mjx_max_contact_points)])
    return _finish(spec, hand)


def build_evaluation_scene(hand: HandAsset, pieces: Sequence[np.ndarray], com: np.ndarray,
                           cfg: SceneConfig, max_hull_vertices: int = 64,
                           friction: float | None = None,
                           torsional_friction: float | None = None) -> Scene:
    """The evaluation scene (DexGraspBench's): elliptic cones, noslip, condim 4, the object on
    a free joint with mass ``cfg.object_mass`` at ``com``; the hand driven as its spec's
    ``actuation`` says (coupled joints, force limits, gains; ``cfg.eval_kp`` where it gives no
    kp)."""
    mu = cfg.friction if friction is None else friction
    mu_t = cfg.torsional_friction if torsional_friction is None else torsional_friction
    kp = cfg.eval_kp if hand.actuation.kp is None else hand.actuation.kp
    spec = _scene_spec(hand, f"eval_{hand.name}", kp, None, cfg.eval_timestep,
                       mujoco.mjtCone.mjCONE_ELLIPTIC, actuation=hand.actuation,
                       kv=hand.actuation.kv)
    opt = spec.option
    opt.noslip_iterations = cfg.eval_noslip_iterations
    opt.impratio = cfg.eval_impratio
    friction3 = [mu, mu_t, 1e-4]
    for geom in spec.geoms:
        geom.condim = 4
        geom.friction = friction3
        geom.margin = 0.0
        geom.solref = list(cfg.eval_hand_solref)
        geom.solimp = list(cfg.eval_hand_solimp)
    _add_weld(spec, hand, 1.0, solimp=cfg.eval_weld_solimp)
    body = spec.worldbody.add_body(name=OBJECT_BODY)
    body.add_freejoint(name=OBJECT_JOINT)
    _add_object_pieces(spec, body, pieces, max_hull_vertices, contype=1, conaffinity=1,
                       condim=4, friction=friction3, density=1000.0)
    # Inertia of the pieces at uniform density, rescaled to cfg.object_mass; the centre of mass
    # is the surface mesh's volume centroid (``com``), which the pieces only approximate.
    probe = spec.compile()
    bid = probe.body(OBJECT_BODY).id
    scale = cfg.object_mass / probe.body_mass[bid]
    body.explicitinertial = True
    body.mass = cfg.object_mass
    body.ipos = np.asarray(com, dtype=np.float64)
    body.iquat = probe.body_iquat[bid].copy()
    body.inertia = probe.body_inertia[bid] * scale
    return _finish(spec, hand, hand.actuation)

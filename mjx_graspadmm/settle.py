"""Settling refined grasps on the hand's validation model before they are validated.

A hand onboarded with ``hand init --capsules`` is refined on its fitted capsules (MJX's fast
path) and validated on its original collision geometry (``validate.hand_mjcf`` or the spec's
``validation_mjcf``). The two surfaces lie 1-4 mm apart on the Menagerie LEAP hand (mean over
its links), while validation asks for contact within 2 mm and no penetration at all: of the
LEAP grasps refined on the capsules, none passed the filters on the original (32 of 32 on the
built-in sphere failed for penetration or self-penetration, and 31 of 32 on the box).

So the refined pose is first settled on the validation model itself, on CPU MuJoCo, as
Dexonomy's own refinement does (fixed contacts, 20 steps of 10 substeps): the hand starts at
its refined pose, its root held by the optimisation scene's soft weld to where it was refined;
each step, virtual springs of stiffness ``admm.spring_k`` pull every hand contact point (fixed
in its link frame, as the refinement left it) towards a goal ``validate.settle_press`` beyond
its object point, into the object, through the transposed point Jacobians, and the position
actuators follow the joints. The object geoms carry a margin of ``scene.mjx_object_inflation``
(1 mm, Dexonomy's ``cdist``), so MuJoCo's contacts stop the original geometry just outside the
object: links that penetrated are pushed out, and pads that float are pulled in until they
touch. The settled pose is the grasp the validation judges and the dataset stores.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import mujoco
import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from mjx_graspadmm.validate import Grasps, Validator

# MuJoCo steps per settle step (the springs are held over them), as Dexonomy's refinement.
SUBSTEPS = 10


def settle_one(val: Validator, model: mujoco.MjModel, data: mujoco.MjData, root_pos, root_quat,
               joints, body_ids, hand_points, goals) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(root_pos (3,), root_quat (4,), joints (nj,)) of one grasp after the settle.

    ``model``/``data``: a private copy of the validation model's optimisation scene with the
    object margin set; ``body_ids`` (m,) its body ids of the contact links; ``hand_points``
    (m, 3) in those links' frames; ``goals`` (m, 3) in the object frame."""
    sc, vc, k = val.opt, val.vcfg, val.cfg.admm.spring_k
    sc.reset_at(model, data, root_pos, root_quat, joints)
    ra = sc.root_qpos_adr
    no_torque = np.zeros(3)
    for _ in range(vc.settle_steps):
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        qfrc = np.zeros(model.nv)
        for b, local, goal in zip(body_ids, hand_points, goals):   # J^T f, f = k (goal - h)
            h = data.xpos[b] + data.xmat[b].reshape(3, 3) @ local
            mujoco.mj_applyFT(model, data, k * (goal - h), no_torque, h, int(b), qfrc)
        data.qvel[:] = 0.0
        data.ctrl[:] = sc.ctrl_for(data.qpos[sc.joint_qpos_adr])
        data.qfrc_applied[:] = qfrc
        mujoco.mj_step(model, data, SUBSTEPS)
    quat = data.qpos[ra + 3:ra + 7]
    return (data.qpos[ra:ra + 3].copy(), quat / np.linalg.norm(quat),
            data.qpos[sc.joint_qpos_adr].copy())


def settle(val: Validator, grasps: Grasps, body_names, body_index, hand_points, object_points,
           object_normals, mask) -> Grasps:
    """``grasps`` (N) settled on ``val``'s hand model (see the module docstring).

    ``body_names``: the refined hand's body names, which ``body_index`` (N, m) indexes;
    ``hand_points`` (N, m, 3) in the links' frames; ``object_points`` (N, m, 3) and
    ``object_normals`` (N, m, 3, unit, pointing into the object, as the refinement's surface
    projections give them); ``mask`` (N, m) the contacts in use."""
    from mjx_graspadmm.validate import Grasps

    sc = val.opt
    model = copy.deepcopy(sc.model)
    model.geom_margin[sc.object_geoms] = val.cfg.scene.mjx_object_inflation
    data = mujoco.MjData(model)
    ids = np.array([sc.hand_body_ids[n] for n in body_names])
    goals = (np.asarray(object_points, np.float64)
             + val.vcfg.settle_press * np.asarray(object_normals, np.float64))
    out = []
    for i in range(len(grasps)):
        on = np.asarray(mask[i], bool)
        out.append(settle_one(val, model, data, grasps.root_pos[i], grasps.root_quat[i],
                              grasps.joints[i], ids[np.asarray(body_index[i])[on]],
                              np.asarray(hand_points[i], np.float64)[on], goals[i][on]))
    rp, rq, q = (np.array(a) for a in zip(*out)) if out else (grasps.root_pos, grasps.root_quat,
                                                              grasps.joints)
    return Grasps(rp, rq, q)

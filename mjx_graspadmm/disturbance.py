"""The simulated stages of the CPU validation: squeeze pose, pregrasp and the six-disturbance test.

Each function takes the :class:`mjx_graspadmm.validate.Validator` of the object (its scenes,
config and per-thread MuJoCo data) and runs CPU MuJoCo only.

``squeeze``
    :func:`squeeze_from_forces`: pose ``q + dq``, ``dq = J^T (squeeze_gain f*) / kp`` (f* the QP
    contact forces, J the translational Jacobian of the touching hand body at the contact, hand
    joints only, clipped to the joint ranges): the position actuators then press into the object
    with ~``squeeze_gain`` (10, Dexonomy) times the QP forces.
``pregrasp``
    :func:`pregrasp_waypoints`: a fixed-object, frictionless copy of the optimisation scene; the
    object geoms' margin grows 0 -> ``pregrasp_margin`` (4.5 cm, Dexonomy) over
    ``pregrasp_steps`` (20) steps while the root is pinned and the actuator targets follow the
    joints, so contacts push the fingers open; ``pregrasp_waypoints`` (10) of the poses are kept,
    far -> near. Rejected if the farthest pose still touches the object (signed distance <= 0).
``disturbance``
    :func:`disturbance_test`: reset; drive the waypoints -> grasp -> squeeze (position actuators,
    root by mocap weld, ``approach_steps`` steps per waypoint); then for each of +x, -x, +y, -y,
    +z, -z a constant force ``disturbance_force`` (1.0 N = 10 x the 0.1 kg object mass,
    DexGraspBench) at the object's centre of mass for ``disturbance_duration`` (2.0 s). The drive
    is deterministic, so it is simulated once and its end state restored for each direction
    (equivalent to the peers' reset-and-replay). Fails on the first direction where the object's
    frame moved >= ``max_translation`` (5 cm) or rotated >= ``max_rotation_deg`` (15 deg) from
    its initial pose (checked every ``check_every`` steps: early exit). A direction also ends
    once the scene is at rest (:func:`at_rest`; ``validate.early_stop_speed`` 0.01 m/s and
    rad/s, confirmed ``rest_confirm_steps`` = 5 steps later; 0 = always the full 2 s, as the
    peers run it). On 720 grasps (Allegro survivors, BODex Shadow, quality records) it changed
    no verdict; the survivors took 41 % of the full test's steps (bench/RESULTS.md, session 22).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mjx_graspadmm.rotations import quat_angle_deg_np, slerp_np

if TYPE_CHECKING:  # pragma: no cover
    from mjx_graspadmm.validate import Probe, Validator

DIRECTIONS = (("+x", (1, 0, 0)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)), ("-y", (0, -1, 0)),
              ("+z", (0, 0, 1)), ("-z", (0, 0, -1)))


def squeeze_from_forces(val: Validator, root_pos, root_quat, joints, pr: Probe, order, forces,
                        tls=None) -> np.ndarray:
    """q + J^T (squeeze_gain f) / kp over hand joints, clipped to the joint ranges."""
    tls = tls or val.thread_state()
    m, d = val.eval.model, tls.eval_data
    d.qpos[:] = val.qpos_for(root_pos, root_quat, joints)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    tau = np.zeros(m.nv)
    jacp = np.zeros((3, m.nv))
    for c, f in zip(order, forces):
        mujoco.mj_jac(m, d, jacp, None, pr.points[c], int(pr.bodies[c]))
        tau += jacp.T @ f
    dq = val.vcfg.squeeze_gain * tau[val.eval.joint_dof_adr] / val.eval.kp
    lo, hi = val.hand.joint_ranges.T
    return np.clip(np.asarray(joints) + dq, lo, hi)


def pregrasp_waypoints(val: Validator, root_pos, root_quat, joints,
                       tls=None) -> tuple[np.ndarray, bool]:
    """(waypoints (k, 7 + nj) far -> near, still_touching)."""
    tls = tls or val.thread_state()
    sc, m, d = val.opt, tls.opt_model, tls.opt_data
    vc = val.vcfg
    q0 = sc.reset_at(m, d, root_pos, root_quat, joints)
    ra = sc.root_qpos_adr
    rv = int(m.jnt_dofadr[m.joint("hand_root").id])
    og = sc.object_geoms
    poses = []
    for k in range(1, vc.pregrasp_steps + 1):
        m.geom_margin[og] = vc.pregrasp_margin * k / vc.pregrasp_steps
        m.geom_gap[og] = 0.0
        for _ in range(vc.pregrasp_substeps):
            d.ctrl[:] = sc.ctrl_for(d.qpos[sc.joint_qpos_adr])
            mujoco.mj_step(m, d)
            tls.steps += 1
            d.qpos[ra:ra + 7] = q0[ra:ra + 7]  # hold the root still
            d.qvel[rv:rv + 6] = 0.0
        poses.append(d.qpos[sc.joint_qpos_adr].copy())
    m.geom_margin[og] = 0.0
    nw = min(vc.pregrasp_waypoints, len(poses))
    idx = np.unique(np.round(np.linspace(len(poses) - 1, 0, nw)).astype(int))[::-1]
    root = np.concatenate([root_pos, q0[ra + 3:ra + 7]])
    way = np.array([np.concatenate([root, poses[j]]) for j in idx])
    pr = val.probe(root_pos, root_quat, way[0, 7:], tls)
    return way, bool(pr.ho_min <= 0.0)


def drive_to_squeeze(val: Validator, d, waypoints: np.ndarray, grasp: np.ndarray,
                     squeeze: np.ndarray) -> int:
    """Drive the reset evaluation scene in ``d`` along waypoints -> grasp -> squeeze; returns
    the mj_step calls taken."""
    sc, m, vc = val.eval, val.eval.model, val.vcfg
    # A single pregrasp pose (peer files): pregrasp -> grasp interpolated in
    # ``approach_waypoints`` steps, as the peers; so are computed waypoints with
    # ``approach="straight"`` (from the farthest). Otherwise the waypoints (far -> near) are
    # already a path: one target each, then the grasp. Then grasp -> squeeze interpolated.
    n_int = vc.approach_waypoints
    if len(waypoints) == 1 or vc.approach == "straight":
        segments = [(waypoints[0], grasp, n_int)]
    else:
        path = list(waypoints) + [grasp]
        segments = [(a, b, 1) for a, b in zip(path[:-1], path[1:])]
    segments.append((grasp, squeeze, n_int))
    steps = 0
    for a, b, n_seg in segments:
        for j in range(1, n_seg + 1):
            t = j / n_seg
            d.mocap_pos[sc.mocap_id] = (1 - t) * a[:3] + t * b[:3]
            d.mocap_quat[sc.mocap_id] = slerp_np(a[3:7], b[3:7], t)
            d.ctrl[:] = sc.ctrl_for((1 - t) * a[7:] + t * b[7:])
            mujoco.mj_step(m, d, vc.approach_steps)
            steps += vc.approach_steps
    return steps


def at_rest(vc, d, disp: float, rot: float) -> bool:
    """Whether this check lets the direction end early (``validate.early_stop_speed`` > 0): every
    degree of freedom slower than it (m/s, rad/s) and the object within half the bounds. The
    caller asks for it again ``rest_confirm_steps`` later, so that the turning point of an
    oscillation does not count.
    The rest of the 2 s could then move the object by at most speed x 2 s (2 cm, 1.1 deg at
    0.01) if it stayed that slow: short of the other half of the bounds."""
    return (vc.early_stop_speed > 0 and disp < 0.5 * vc.max_translation
            and rot < 0.5 * vc.max_rotation_deg
            and float(np.max(np.abs(d.qvel))) < vc.early_stop_speed)


def _next_check(vc, done: int, slow_before: bool) -> int:
    """Steps to the next check: ``rest_confirm_steps`` after a check that found the scene at rest
    (the confirmation), else to the next multiple of ``check_every``, so the bound checks stay
    on the peers' cadence (every 50 steps) whatever confirmations came between."""
    if slow_before:
        return max(1, min(vc.rest_confirm_steps, vc.check_every))
    return vc.check_every - done % vc.check_every


def disturbance_test(val: Validator, waypoints: np.ndarray, grasp_root: np.ndarray,
                     grasp_joints: np.ndarray, squeeze_root: np.ndarray,
                     squeeze_joints: np.ndarray, tls=None):
    """(passed, failing direction or None, displacement m, rotation deg)."""
    tls = tls or val.thread_state()
    sc, m, d = val.eval, val.eval.model, tls.eval_data
    vc = val.vcfg
    mujoco.mj_resetData(m, d)
    start = waypoints[0]
    d.qpos[:] = val.qpos_for(start[:3], start[3:7], start[7:])
    d.mocap_pos[sc.mocap_id] = start[:3]
    d.mocap_quat[sc.mocap_id] = start[3:7] / np.linalg.norm(start[3:7])
    d.ctrl[:] = sc.ctrl_for(start[7:])
    mujoco.mj_forward(m, d)
    oa = sc.object_qpos_adr
    p0 = d.qpos[oa:oa + 3].copy()
    grasp = np.concatenate([grasp_root, grasp_joints])
    squeeze = np.concatenate([squeeze_root, squeeze_joints])
    tls.steps += drive_to_squeeze(val, d, waypoints, grasp, squeeze)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    steps = int(round(vc.disturbance_duration / m.opt.timestep))
    worst = (0.0, 0.0)
    ob = sc.object_body
    for name, direction in DIRECTIONS:
        mujoco.mj_setState(m, d, state, spec)
        d.xfrc_applied[:] = 0.0
        d.xfrc_applied[ob, :3] = vc.disturbance_force * np.asarray(direction, float)
        done, slow_before = 0, False
        while done < steps:
            n = min(_next_check(vc, done, slow_before), steps - done)
            mujoco.mj_step(m, d, n)
            tls.steps += n
            done += n
            disp = float(np.linalg.norm(d.qpos[oa:oa + 3] - p0))
            rot = quat_angle_deg_np(d.qpos[oa + 3:oa + 7])
            if not (np.isfinite(disp) and disp < vc.max_translation
                    and rot < vc.max_rotation_deg):
                return False, name, disp, rot
            slow = at_rest(vc, d, disp, rot)
            if slow and slow_before:
                break
            slow_before = slow
        worst = (max(worst[0], disp), max(worst[1], rot))
    return True, None, worst[0], worst[1]

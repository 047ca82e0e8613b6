"""Exact CPU MuJoCo validation: post-filters (PROTOCOL §4) and the six-disturbance test (§5).

Everything runs on CPU MuJoCo in the evaluation scene of :func:`scene.build_evaluation_scene`
(full convex pieces, ``ObjectConfig.cpu_max_hull_vertices``), in the object frame: the object
sits at the origin with identity orientation and grasps give the hand root pose in that frame.

Per grasp, in order (the first failing stage ends it and names itself in ``Verdict.stage``):

``joint_limits``
    every joint within its range (+/- ``ValidateConfig.joint_limit_tolerance``).
``penetration`` / ``self_penetration``
    hand-object (resp. hand-hand) signed distance >= -``penetration_tolerance`` (0.1 mm), from
    ``mj_collision`` on a copy of the model whose object geoms carry a margin of
    ``contact_tolerance`` (so near contacts are reported with their distance; hand geoms have no
    margin, so hand-hand contacts are real penetrations).
``contact``
    at least one hand-object contact within ``contact_tolerance`` (2 mm), and each required group
    (the template's fingers) has one.
``qp``
    the force-closure metric ``e`` of :mod:`mjx_graspadmm.quality` at the post-filter settings
    (mu = 0.6), batched in JAX over all grasps that reach this stage; values within a factor
    ``borderline_band`` of the threshold are re-solved by the Clarabel reference, which decides.
``pregrasp``
    squeeze pose ``q + dq``, ``dq = J^T (squeeze_gain f*) / kp`` (f* the QP contact forces, J the
    translational Jacobian of the touching hand body at the contact, hand joints only, clipped to
    the joint ranges): the position actuators then press into the object with ~``squeeze_gain``
    times the QP forces. Pregrasp: a fixed-object, frictionless copy of the optimisation scene;
    the object geoms' margin grows 0 -> ``pregrasp_margin`` over ``pregrasp_steps`` steps while
    the root is pinned and the actuator targets follow the joints, so contacts push the fingers
    open; ``pregrasp_waypoints`` of the poses are kept, far -> near. Rejected if the farthest
    pose still touches the object (signed distance <= 0).
``disturbance``
    reset; drive the waypoints -> grasp -> squeeze (position actuators, root by mocap weld,
    ``approach_steps`` steps per waypoint); then for each of +x, -x, +y, -y, +z, -z a constant
    force ``disturbance_force`` at the object's centre of mass for ``disturbance_duration``.
    The drive is deterministic, so it is simulated once and its end state restored for each
    direction (equivalent to the peers' reset-and-replay). Fails on the first direction where the
    object's frame moved >= ``max_translation`` or rotated >= ``max_rotation_deg`` from its
    initial pose (checked every ``check_every`` steps: early exit).
``validate_error``
    the simulation worker process died on this grasp twice (see
    :meth:`Validator._simulate_in_processes`); the other grasps keep their verdicts.

External grasps (peer files, ``filters=False``) come with their own pregrasp and squeeze poses;
only penetration deeper than ``external_max_penetration`` is rejected before the disturbance test,
as DexGraspBench does.

Parallelism (``workers``, 0 = all cores): the cheap filter probes run in a thread pool (one MjData
and private model copies per thread); the simulations (pregrasp and disturbance test) run in a
forked process pool, because these bindings were measured to hold the GIL in ``mj_step`` (no
speed-up from threads). The children inherit the compiled scenes and run MuJoCo only.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import multiprocessing
import threading
import warnings
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Mapping, Optional, Sequence

import mujoco
import numpy as np

from mjx_graspadmm.assets.hands import HandAsset
from mjx_graspadmm.config import Config
from mjx_graspadmm.scene import Scene, build_evaluation_scene, build_optimisation_scene

DIRECTIONS = (("+x", (1, 0, 0)), ("-x", (-1, 0, 0)), ("+y", (0, 1, 0)), ("-y", (0, -1, 0)),
              ("+z", (0, 0, 1)), ("-z", (0, 0, -1)))

STAGES = ("joint_limits", "penetration", "self_penetration", "contact", "qp", "pregrasp",
          "disturbance", "validate_error", "ok")


@dataclasses.dataclass
class Grasps:
    """N grasps in the object frame (object at the origin, identity orientation).

    root_pos (N, 3); root_quat (N, 4) wxyz; joints (N, nj) in the hand spec's joint order.
    Optional: squeeze_joints (N, nj) and pregrasp (N, k, 7 + nj) waypoints far -> near
    ([x, y, z, qw, qx, qy, qz, joints...]); when given they are used instead of being computed.
    """

    root_pos: np.ndarray
    root_quat: np.ndarray
    joints: np.ndarray
    squeeze_joints: Optional[np.ndarray] = None
    squeeze_root: Optional[np.ndarray] = None  # (N, 7) root pose of the squeeze (default: grasp)
    pregrasp: Optional[np.ndarray] = None

    def __post_init__(self):
        self.root_pos = np.asarray(self.root_pos, np.float64).reshape(-1, 3)
        self.root_quat = np.asarray(self.root_quat, np.float64).reshape(-1, 4)
        n = len(self.root_pos)
        self.joints = np.asarray(self.joints, np.float64).reshape(n, -1)
        if len(self.root_quat) != n:
            raise ValueError("Grasps: root_pos and root_quat lengths differ")
        if self.squeeze_joints is not None:
            self.squeeze_joints = np.asarray(self.squeeze_joints, np.float64).reshape(n, -1)
        if self.squeeze_root is not None:
            self.squeeze_root = np.asarray(self.squeeze_root, np.float64).reshape(n, 7)
        if self.pregrasp is not None:
            p = np.asarray(self.pregrasp, np.float64)
            self.pregrasp = p.reshape(n, -1, p.shape[-1])

    def __len__(self) -> int:
        return len(self.root_pos)

    def subset(self, idx) -> "Grasps":
        idx = np.asarray(idx)
        opt = lambda a: None if a is None else a[idx]  # noqa: E731
        return Grasps(self.root_pos[idx], self.root_quat[idx], self.joints[idx],
                      opt(self.squeeze_joints), opt(self.squeeze_root), opt(self.pregrasp))


@dataclasses.dataclass
class Verdict:
    """Outcome of one grasp.

    passed: all post-filters and all six directions passed.
    stage: the first failing stage (see module docstring), "ok" when passed.
    direction: failing disturbance direction ("+x" ...), else None.
    displacement_m, rotation_deg: object motion at the end of the last simulated direction
      (the failing one, or the worst over all six when passed); NaN if never simulated.
    metric: QP metric e (NaN if not computed); metric_reference: True when Clarabel decided.
    ho_penetration_m, hh_penetration_m: deepest hand-object / hand-hand penetration (>= 0) at
      the grasp pose.
    group_distances: group -> smallest non-negative hand-object distance (m) of the groups with
      a contact within contact_tolerance (for CDC).
    contact_links: hand bodies within contact_tolerance of the object (for CLN).
    num_contacts: hand-object contacts within contact_tolerance.
    squeeze_joints (nj,), pregrasp (k, 7 + nj) far -> near: the poses used (None if not reached).
    detail: free-text reason.
    """

    passed: bool
    stage: str
    direction: Optional[str] = None
    displacement_m: float = float("nan")
    rotation_deg: float = float("nan")
    metric: float = float("nan")
    metric_reference: bool = False
    ho_penetration_m: float = float("nan")
    hh_penetration_m: float = float("nan")
    group_distances: dict = dataclasses.field(default_factory=dict)
    contact_links: tuple = ()
    num_contacts: int = 0
    squeeze_joints: Optional[np.ndarray] = None
    pregrasp: Optional[np.ndarray] = None
    detail: str = ""

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k in ("squeeze_joints", "pregrasp"):
            if d[k] is not None:
                d[k] = np.asarray(d[k]).tolist()
        d["contact_links"] = list(d["contact_links"])
        return d


def default_workers(workers: int = 0) -> int:
    """``workers`` if > 0, else the cores this process may use."""
    if workers and workers > 0:
        return int(workers)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def _quat_angle_deg(q: np.ndarray) -> float:
    w = min(1.0, abs(float(q[0])) / max(np.linalg.norm(q), 1e-12))
    return float(np.degrees(2.0 * np.arccos(w)))


def _slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    q0 = q0 / np.linalg.norm(q0)
    q1 = q1 / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(dot)
    return (np.sin((1 - t) * th) * q0 + np.sin(t * th) * q1) / np.sin(th)


@dataclasses.dataclass
class _Probe:
    """Contact summary of one pose."""

    ho_min: float  # min hand-object signed distance (inf when nothing within the margin)
    hh_min: float  # min hand-hand distance among reported contacts (inf if none)
    points: np.ndarray  # (m, 3) hand-object contact points within contact_tolerance
    normals: np.ndarray  # (m, 3) unit normals pointing into the object
    bodies: np.ndarray  # (m,) hand body id of each contact
    dists: np.ndarray  # (m,)


class Validator:
    """Scenes for one object (one size, one friction setting) and the validation of grasps.

    ``pieces``: convex-piece vertex arrays (metres, object frame); ``com``: centre of mass.
    Build once per object-size and call :meth:`validate` for any number of grasp batches.
    """

    def __init__(self, hand: HandAsset, pieces: Sequence[np.ndarray], com, cfg: Config,
                 friction: float | None = None, torsional_friction: float | None = None):
        self.hand = hand
        self.cfg = cfg
        self.vcfg = cfg.validate
        self.com = np.asarray(com, np.float64)
        hull = cfg.objects.cpu_max_hull_vertices
        self.eval = build_evaluation_scene(hand, pieces, self.com, cfg.scene, hull,
                                           friction=friction,
                                           torsional_friction=torsional_friction)
        self.opt = build_optimisation_scene(hand, pieces, cfg.scene, hull)
        m = self.eval.model
        self._is_hand_geom = np.zeros(m.ngeom, bool)
        self._is_hand_geom[self.eval.hand_geoms] = True
        self._is_obj_geom = np.zeros(m.ngeom, bool)
        self._is_obj_geom[self.eval.object_geoms] = True
        self._body_name = {i: n for n, i in self.eval.hand_body_ids.items()}
        self._body_group = {i: hand.group_of_body(n) for n, i in self.eval.hand_body_ids.items()}
        self._root_body = self.eval.hand_body_ids[hand.root_body]
        # Probe model: object margin = contact tolerance, gap = margin (inactive in dynamics).
        self._probe_model = copy.deepcopy(m)
        tol = self.vcfg.contact_tolerance
        self._probe_model.geom_margin[self.eval.object_geoms] = tol
        self._probe_model.geom_gap[self.eval.object_geoms] = tol
        self._local = threading.local()

    # ------------------------------------------------------------------ thread-local state
    def _tls(self):
        t = self._local
        if not hasattr(t, "eval_data"):
            t.eval_data = mujoco.MjData(self.eval.model)
            t.probe_model = copy.deepcopy(self._probe_model)
            t.probe_data = mujoco.MjData(t.probe_model)
            t.opt_model = copy.deepcopy(self.opt.model)
            t.opt_data = mujoco.MjData(t.opt_model)
        return t

    # ------------------------------------------------------------------ probing
    def _qpos(self, root_pos, root_quat, joints) -> np.ndarray:
        return self.eval.qpos_for(root_pos, np.asarray(root_quat) / np.linalg.norm(root_quat),
                                  joints)

    def probe(self, root_pos, root_quat, joints, tls=None) -> _Probe:
        """Hand-object distances (within contact_tolerance) and hand-hand penetration."""
        tls = tls or self._tls()
        m, d = tls.probe_model, tls.probe_data
        d.qpos[:] = self._qpos(root_pos, root_quat, joints)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        ho_min, hh_min = np.inf, np.inf
        pts, nrm, bod, dst = [], [], [], []
        tol = self.vcfg.contact_tolerance
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            h1, h2 = self._is_hand_geom[g1], self._is_hand_geom[g2]
            o1, o2 = self._is_obj_geom[g1], self._is_obj_geom[g2]
            dist = float(c.dist)
            if h1 and h2:
                hh_min = min(hh_min, dist)
            elif (h1 and o2) or (h2 and o1):
                ho_min = min(ho_min, dist)
                if dist <= tol:
                    n = np.array(c.frame[:3])
                    hg = g1 if h1 else g2
                    if not h1:  # frame normal points geom1 -> geom2; we want hand -> object
                        n = -n
                    pts.append(np.array(c.pos)); nrm.append(n)
                    bod.append(int(m.geom_bodyid[hg])); dst.append(dist)
        return _Probe(ho_min, hh_min, np.array(pts).reshape(-1, 3), np.array(nrm).reshape(-1, 3),
                      np.array(bod, int), np.array(dst))

    def _summaries(self, pr: _Probe) -> tuple[dict, tuple]:
        groups, links = {}, set()
        for b, dist in zip(pr.bodies, pr.dists):
            g = self._body_group.get(int(b))
            if g is not None:
                groups[g] = min(groups.get(g, np.inf), max(float(dist), 0.0))
            links.add(self._body_name[int(b)])
        return groups, tuple(sorted(links))

    # ------------------------------------------------------------------ stage 1: filters
    def _filter_one(self, grasps: Grasps, i: int, required: Sequence[str], filters: bool):
        v = Verdict(passed=False, stage="")
        pr = self.probe(grasps.root_pos[i], grasps.root_quat[i], grasps.joints[i])
        v.ho_penetration_m = max(0.0, -pr.ho_min) if np.isfinite(pr.ho_min) else 0.0
        v.hh_penetration_m = max(0.0, -pr.hh_min) if np.isfinite(pr.hh_min) else 0.0
        v.group_distances, v.contact_links = self._summaries(pr)
        v.num_contacts = len(pr.dists)
        vc = self.vcfg
        if not filters:
            lim = vc.external_max_penetration
            if v.ho_penetration_m > lim or v.hh_penetration_m > lim:
                v.stage = "penetration"
                v.detail = (f"penetration {max(v.ho_penetration_m, v.hh_penetration_m) * 1e3:.2f}"
                            f" mm > {lim * 1e3:.1f} mm")
            return v, pr
        lo, hi = self.hand.joint_ranges.T
        q = grasps.joints[i]
        tol = vc.joint_limit_tolerance
        bad = np.nonzero((q < lo - tol) | (q > hi + tol))[0]
        if len(bad):
            v.stage = "joint_limits"
            v.detail = "joints out of range: " + ", ".join(self.hand.joint_names[j] for j in bad)
        elif v.ho_penetration_m > vc.penetration_tolerance:
            v.stage = "penetration"
            v.detail = f"hand-object penetration {v.ho_penetration_m * 1e3:.2f} mm"
        elif v.hh_penetration_m > vc.penetration_tolerance:
            v.stage = "self_penetration"
            v.detail = f"hand-hand penetration {v.hh_penetration_m * 1e3:.2f} mm"
        elif v.num_contacts == 0:
            v.stage = "contact"
            v.detail = "no hand-object contact within tolerance"
        else:
            missing = [g for g in required if g not in v.group_distances]
            if missing:
                v.stage = "contact"
                v.detail = "required groups without contact: " + ", ".join(missing)
        return v, pr

    # ------------------------------------------------------------------ stage 2: QP
    def _qp(self, probes: list[_Probe]) -> list[tuple[float, np.ndarray, bool]]:
        """(e, contact forces (m, 3) into the object, decided_by_reference) per probe."""
        from mjx_graspadmm import quality

        qc = self.cfg.quality
        out = [None] * len(probes)
        if not probes:
            return out
        M = self.vcfg.max_qp_contacts
        B = len(probes)
        P = np.zeros((B, M, 3))
        N = np.tile([0.0, 0.0, 1.0], (B, M, 1))
        mask = np.zeros((B, M), bool)
        keep = []
        for b, pr in enumerate(probes):
            order = np.argsort(pr.dists)[:M]
            keep.append(order)
            k = len(order)
            P[b, :k] = pr.points[order]; N[b, :k] = pr.normals[order]; mask[b, :k] = True
        e, forces = _jax_filter_metric(P, N, mask, self.com, qc)
        thr = qc.filter_threshold
        band = self.vcfg.borderline_band
        for b, pr in enumerate(probes):
            k = len(keep[b])
            eb, fb, ref = float(e[b]), forces[b, :k], False
            if thr / band <= eb <= thr * band or not np.isfinite(eb):
                try:
                    er, x = quality.reference_metric(P[b, :k], N[b, :k], self.com, qc.filter_mu,
                                                     qc.filter_mu_t, qc.filter_lb, qc.num_edges)
                    G = quality._grasp_matrix_np(P[b, :k], N[b, :k], self.com, qc.filter_mu,
                                                 qc.filter_mu_t, qc.num_edges)
                    eb, fb, ref = er, np.einsum("mkj,mk->mj", G[..., :3], x), True
                except RuntimeError:
                    pass
            out[b] = (eb, fb, ref, keep[b])
        return out

    # ------------------------------------------------------------------ squeeze / pregrasp
    def squeeze_from_forces(self, root_pos, root_quat, joints, pr: _Probe, order, forces,
                            tls=None) -> np.ndarray:
        """q + J^T (squeeze_gain f) / kp over hand joints, clipped to the joint ranges."""
        tls = tls or self._tls()
        m, d = self.eval.model, tls.eval_data
        d.qpos[:] = self._qpos(root_pos, root_quat, joints)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        tau = np.zeros(m.nv)
        jacp = np.zeros((3, m.nv))
        for c, f in zip(order, forces):
            mujoco.mj_jac(m, d, jacp, None, pr.points[c], int(pr.bodies[c]))
            tau += jacp.T @ f
        dq = self.vcfg.squeeze_gain * tau[self.eval.joint_dof_adr] / self.cfg.scene.eval_kp
        lo, hi = self.hand.joint_ranges.T
        return np.clip(np.asarray(joints) + dq, lo, hi)

    def pregrasp_waypoints(self, root_pos, root_quat, joints, tls=None) -> tuple[np.ndarray, bool]:
        """(waypoints (k, 7 + nj) far -> near, still_touching)."""
        tls = tls or self._tls()
        sc, m, d = self.opt, tls.opt_model, tls.opt_data
        vc = self.vcfg
        mujoco.mj_resetData(m, d)
        q0 = sc.qpos_for(root_pos, np.asarray(root_quat) / np.linalg.norm(root_quat), joints)
        d.qpos[:] = q0
        d.mocap_pos[sc.mocap_id] = root_pos
        d.mocap_quat[sc.mocap_id] = q0[sc.root_qpos_adr + 3:sc.root_qpos_adr + 7]
        ra = sc.root_qpos_adr
        rv = int(m.jnt_dofadr[m.joint("hand_root").id])
        og = sc.object_geoms
        poses = []
        for k in range(1, vc.pregrasp_steps + 1):
            m.geom_margin[og] = vc.pregrasp_margin * k / vc.pregrasp_steps
            m.geom_gap[og] = 0.0
            for _ in range(vc.pregrasp_substeps):
                d.ctrl[sc.actuator_ids] = d.qpos[sc.joint_qpos_adr]
                mujoco.mj_step(m, d)
                d.qpos[ra:ra + 7] = q0[ra:ra + 7]  # hold the root still
                d.qvel[rv:rv + 6] = 0.0
            poses.append(d.qpos[sc.joint_qpos_adr].copy())
        m.geom_margin[og] = 0.0
        nw = min(vc.pregrasp_waypoints, len(poses))
        idx = np.unique(np.round(np.linspace(len(poses) - 1, 0, nw)).astype(int))[::-1]
        root = np.concatenate([root_pos, q0[ra + 3:ra + 7]])
        way = np.array([np.concatenate([root, poses[j]]) for j in idx])
        pr = self.probe(root_pos, root_quat, way[0, 7:], tls)
        return way, bool(pr.ho_min <= 0.0)

    # ------------------------------------------------------------------ disturbance test
    def disturbance_test(self, waypoints: np.ndarray, grasp_root: np.ndarray,
                         grasp_joints: np.ndarray, squeeze_root: np.ndarray,
                         squeeze_joints: np.ndarray, tls=None):
        """(passed, failing direction or None, displacement m, rotation deg)."""
        tls = tls or self._tls()
        sc, m, d = self.eval, self.eval.model, tls.eval_data
        vc = self.vcfg
        mujoco.mj_resetData(m, d)
        start = waypoints[0]
        d.qpos[:] = self._qpos(start[:3], start[3:7], start[7:])
        d.mocap_pos[sc.mocap_id] = start[:3]
        d.mocap_quat[sc.mocap_id] = start[3:7] / np.linalg.norm(start[3:7])
        d.ctrl[sc.actuator_ids] = start[7:]
        mujoco.mj_forward(m, d)
        oa = sc.object_qpos_adr
        p0 = d.qpos[oa:oa + 3].copy()
        grasp = np.concatenate([grasp_root, grasp_joints])
        squeeze = np.concatenate([squeeze_root, squeeze_joints])
        # A single pregrasp pose (peer files): pregrasp -> grasp interpolated in
        # ``approach_waypoints`` steps, as the peers. Computed waypoints (far -> near) are
        # already a path: one target each, then the grasp. Then grasp -> squeeze interpolated.
        n_int = vc.approach_waypoints
        if len(waypoints) == 1:
            segments = [(waypoints[0], grasp, n_int)]
        else:
            path = list(waypoints) + [grasp]
            segments = [(a, b, 1) for a, b in zip(path[:-1], path[1:])]
        segments.append((grasp, squeeze, n_int))
        for a, b, n_seg in segments:
            for j in range(1, n_seg + 1):
                t = j / n_seg
                d.mocap_pos[sc.mocap_id] = (1 - t) * a[:3] + t * b[:3]
                d.mocap_quat[sc.mocap_id] = _slerp(a[3:7], b[3:7], t)
                d.ctrl[sc.actuator_ids] = (1 - t) * a[7:] + t * b[7:]
                mujoco.mj_step(m, d, vc.approach_steps)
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
            done = 0
            while done < steps:
                n = min(vc.check_every, steps - done)
                mujoco.mj_step(m, d, n)
                done += n
                disp = float(np.linalg.norm(d.qpos[oa:oa + 3] - p0))
                rot = _quat_angle_deg(d.qpos[oa + 3:oa + 7])
                if not (np.isfinite(disp) and disp < vc.max_translation
                        and rot < vc.max_rotation_deg):
                    return False, name, disp, rot
            worst = (max(worst[0], disp), max(worst[1], rot))
        return True, None, worst[0], worst[1]

    # ------------------------------------------------------------------ stage 3 per grasp
    def _simulate_one(self, grasps: Grasps, i: int, v: Verdict, pr: _Probe, qp) -> Verdict:
        tls = self._tls()
        rp, rq, q = grasps.root_pos[i], grasps.root_quat[i], grasps.joints[i]
        rq = rq / np.linalg.norm(rq)
        if grasps.squeeze_joints is not None:
            sq = grasps.squeeze_joints[i]
        elif qp is not None:
            _, forces, _, order = qp
            sq = self.squeeze_from_forces(rp, rq, q, pr, order, forces, tls)
        else:
            sq = q.copy()
        v.squeeze_joints = sq
        if grasps.pregrasp is not None:
            way = grasps.pregrasp[i]
        else:
            way, touching = self.pregrasp_waypoints(rp, rq, q, tls)
            v.pregrasp = way
            if touching:
                v.stage = "pregrasp"
                v.detail = "pregrasp still touches the object"
                return v
        v.pregrasp = way
        groot = np.concatenate([rp, rq])
        sroot = groot if grasps.squeeze_root is None else grasps.squeeze_root[i]
        ok, direction, disp, rot = self.disturbance_test(way, groot, q, sroot, sq, tls)
        v.displacement_m, v.rotation_deg = disp, rot
        if ok:
            v.passed, v.stage = True, "ok"
        else:
            v.stage, v.direction = "disturbance", direction
            v.detail = f"{direction}: moved {disp * 100:.1f} cm, rotated {rot:.1f} deg"
        return v

    # ------------------------------------------------------------------ public
    def validate(self, grasps: Grasps, required_groups=None, workers: int = 0,
                 filters: bool = True) -> list[Verdict]:
        """Judge every grasp. ``required_groups``: one list of group names for all grasps, or
        one list per grasp (the template's required fingers). ``filters=False``: external grasps
        (only the severe-penetration check, no QP; pregrasp/squeeze must be given or default to
        the grasp pose)."""
        n = len(grasps)
        if n == 0:
            return []
        if required_groups is None:
            req = [()] * n
        elif len(required_groups) and isinstance(required_groups[0], str):
            req = [tuple(required_groups)] * n
        else:
            req = [tuple(r) for r in required_groups]
            if len(req) != n:
                raise ValueError("required_groups: one entry per grasp expected")
        if not filters and grasps.pregrasp is None:
            grasps = dataclasses.replace(grasps, pregrasp=np.concatenate(
                [grasps.root_pos, grasps.root_quat, grasps.joints], 1)[:, None])
        nw = min(default_workers(workers or self.vcfg.workers), n)
        with ThreadPoolExecutor(nw) as pool:
            stage1 = list(pool.map(lambda i: self._filter_one(grasps, i, req[i], filters),
                                   range(n)))
            todo = [i for i, (v, _) in enumerate(stage1) if not v.stage]
            qps = {}
            if filters and todo:
                res = self._qp([stage1[i][1] for i in todo])
                thr = self.cfg.quality.filter_threshold
                for i, r in zip(todo, res):
                    v = stage1[i][0]
                    v.metric, v.metric_reference = r[0], r[2]
                    if not r[0] <= thr:
                        v.stage = "qp"
                        v.detail = f"QP metric {r[0]:.3g} > {thr:g}"
                    qps[i] = r
                todo = [i for i in todo if not stage1[i][0].stage]
        # The simulations hold the GIL in these bindings, so they run in forked processes
        # (each inherits this validator; MuJoCo only, no JAX, in the children).
        jobs = [(i, stage1[i][0], stage1[i][1], qps.get(i)) for i in todo]
        nproc = min(nw, len(jobs))
        if nproc > 1:
            sims = self._simulate_in_processes(grasps, jobs, nproc)
        else:
            sims = [self._simulate_one(grasps, *job) for job in jobs]
        for (i, *_), v in zip(jobs, sims):
            stage1[i] = (v, None)
        return [v for v, _ in stage1]

    def _simulate_in_processes(self, grasps: Grasps, jobs: list, nproc: int) -> list[Verdict]:
        """The simulations in a forked process pool. A worker that dies (killed, out of memory,
        a crash in MuJoCo) breaks the pool: the grasps that were being simulated at that moment
        (marked in shared memory) are retried once, each alone in a fresh process, and recorded
        as ``validate_error`` if that process dies too; the grasps not yet started go on in a
        fresh pool. The other grasps keep their verdicts."""
        global _ACTIVE
        ctx = multiprocessing.get_context("fork")
        started = ctx.RawArray("b", len(jobs))  # 1 = a worker began this grasp
        sims: list = [None] * len(jobs)

        def run_pool(indices, size):
            with ProcessPoolExecutor(size, mp_context=ctx) as procs:
                futures = {k: procs.submit(_simulate_job, k) for k in indices}
                for k, fut in futures.items():
                    try:
                        sims[k] = fut.result()
                    except BrokenProcessPool:
                        pass

        _ACTIVE = (self, grasps, jobs, started)
        try:
            with warnings.catch_warnings():
                # Forking a process that has JAX threads: safe here, the children only
                # run MuJoCo (the QP ran before, in this process).
                warnings.simplefilter("ignore", DeprecationWarning)
                warnings.filterwarnings("ignore", message=".*os.fork.*", category=RuntimeWarning)
                pending = list(range(len(jobs)))
                for _ in range(3):  # a pool that dies with nothing started is retried twice
                    run_pool(pending, min(nproc, len(pending)))
                    lost = [k for k in pending if sims[k] is None]
                    for k in (k for k in lost if started[k]):  # running when the pool died
                        started[k] = 0
                        run_pool([k], 1)
                        if sims[k] is None:
                            v = jobs[k][1]
                            v.stage = "validate_error"
                            v.detail = "the validation worker died twice on this grasp"
                            sims[k] = v
                    pending = [k for k in lost if sims[k] is None]
                    if not pending:
                        break
                for k in pending:
                    v = jobs[k][1]
                    v.stage, v.detail = "validate_error", "the validation pool kept dying"
                    sims[k] = v
        finally:
            _ACTIVE = None
        return sims


_ACTIVE = None  # (Validator, Grasps, jobs, started flags) for forked simulation workers


def _simulate_job(k: int):
    val, grasps, jobs, started = _ACTIVE
    started[k] = 1
    return val._simulate_one(grasps, *jobs[k])


_JAX_FNS: dict = {}


def _jax_filter_metric(P, N, mask, com, qc):
    """Batched post-filter QP: (e (B,), contact forces (B, M, 3)) as numpy."""
    import jax
    import jax.numpy as jnp
    from mjx_graspadmm import quality

    key = (qc, P.shape[1])
    fn = _JAX_FNS.get(key)
    if fn is None:
        def one(p, n, msk, c):
            e, x, _ = quality.filter_metric(p, n, msk, c, qc)
            G = quality.grasp_matrix(p, n, c, qc.filter_mu, qc.filter_mu_t, qc.num_edges)
            f = jnp.einsum("mkj,mk->mj", G[..., :3], x)
            return e, f
        fn = jax.jit(jax.vmap(one))
        _JAX_FNS[key] = fn
    B = P.shape[0]
    pad = 1 << max(0, int(np.ceil(np.log2(max(B, 1)))))  # few distinct batch shapes
    def padded(a, fill):
        out = np.broadcast_to(fill, (pad,) + a.shape[1:]).copy()
        out[:B] = a
        return out
    e, f = fn(jnp.asarray(padded(P, 0.0)), jnp.asarray(padded(N, np.array([0.0, 0.0, 1.0]))),
              jnp.asarray(padded(mask, False)), jnp.asarray(np.tile(com, (pad, 1))))
    return np.asarray(e)[:B], np.asarray(f)[:B]


def validate_grasps(hand: HandAsset, pieces: Sequence[np.ndarray], com, grasps: Grasps,
                    cfg: Config, required_groups=None, workers: int = 0, filters: bool = True,
                    friction: float | None = None,
                    torsional_friction: float | None = None) -> list[Verdict]:
    """One-shot :class:`Validator` (builds the scenes, then validates ``grasps``)."""
    val = Validator(hand, pieces, com, cfg, friction=friction,
                    torsional_friction=torsional_friction)
    return val.validate(grasps, required_groups=required_groups, workers=workers,
                        filters=filters)


def summarize_verdicts(verdicts: Sequence[Verdict]) -> Mapping[str, int]:
    """Count of verdicts per stage."""
    out = {s: 0 for s in STAGES}
    for v in verdicts:
        out[v.stage] = out.get(v.stage, 0) + 1
    return out

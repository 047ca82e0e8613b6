"""The arrays of one object-size file (``grasps/<object>-<hash8>/size_<size>.npz``): the one
place that writes them.

Every array has the attempt axis first (n = ``init.attempts``). Keys:

- identity: ``format``, ``unit_key``, ``object``, ``object_hash``, ``size``, ``seed`` (the
  unit's), ``run_seed``, ``config_hash``, ``hand``, ``joint_names``, ``body_names``,
  ``group_names``, ``template_names``, ``template_categories`` (T,);
- poses (qpos layout ``[x, y, z, qw, qx, qy, qz, joints]``, object frame): ``grasp_qpos``
  (n, 7+J), ``init_qpos`` (n, 7+J), ``squeeze_qpos`` (n, 7+J), ``pregrasp_qpos`` (n, W, 7+J)
  with ``pregrasp_count`` (n,) valid waypoints;
- contacts: ``template``/``template_name``/``template_category`` (n,), ``template_generation``
  (n,) (0: the grasp type's own template, g: one bootstrapped g times), ``contact_body``,
  ``contact_mask`` (n, m),
  ``contact_hand_points``, ``contact_hand_normals``, ``contact_object_points``,
  ``contact_object_normals`` (n, m, 3);
- refinement: ``metric``, ``penetration``, ``gpu_pass``, ``refine_error``, ``gpu_cause``,
  ``init_valid``, ``init_metric`` (n,), traces ``trace_residual``, ``trace_metric``,
  ``trace_penetration`` (K, n);
- the object: ``object_piece_vertices`` (sum V_p, 3) with ``object_piece_sizes`` (P,),
  ``object_center_of_mass`` (3,);
- the verdict (:func:`empty_verdicts`): ``passed``, ``stage``, ``direction``, ``detail``,
  ``displacement_m``, ``rotation_deg``, ``val_metric``, ``metric_reference``,
  ``ho_penetration_m``, ``hh_penetration_m``, ``num_contacts`` (n,), ``group_distances``
  (n, G), ``contact_links`` (n, L).

and :func:`unit_records` reads them back as one record per attempt.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from mjx_graspadmm import dataset as ds


def empty_verdicts(n: int, num_groups: int, num_bodies: int, num_joints: int,
                   waypoints: int) -> dict:
    """Verdict arrays for ``n`` attempts before validation: nothing passed, no stage yet."""
    return {
        "passed": np.zeros(n, bool), "stage": np.full(n, "", "<U16"),
        "direction": np.full(n, "", "<U2"), "detail": np.full(n, "", "<U128"),
        "displacement_m": np.full(n, np.nan), "rotation_deg": np.full(n, np.nan),
        "val_metric": np.full(n, np.nan), "metric_reference": np.zeros(n, bool),
        "ho_penetration_m": np.full(n, np.nan), "hh_penetration_m": np.full(n, np.nan),
        "num_contacts": np.zeros(n, np.int32),
        "group_distances": np.full((n, num_groups), np.nan),
        "contact_links": np.zeros((n, num_bodies), bool),
        "squeeze_qpos": np.full((n, 7 + num_joints), np.nan),
        "pregrasp_qpos": np.full((n, waypoints, 7 + num_joints), np.nan),
        "pregrasp_count": np.zeros(n, np.int32),
    }


def store_verdict(v: dict, i: int, vd, root: np.ndarray, group_index: dict,
                  body_index: dict) -> None:
    """Write attempt ``i``'s ``validate.Verdict`` into the verdict arrays ``v``; ``root`` (7,):
    the grasp's root pose (the squeeze pose shares it); ``group_index`` / ``body_index``: name
    -> column of ``group_distances`` / ``contact_links``."""
    k = v["pregrasp_qpos"].shape[1]
    v["passed"][i] = vd.passed
    v["stage"][i] = vd.stage
    v["direction"][i] = vd.direction or ""
    v["detail"][i] = vd.detail[:128]
    v["displacement_m"][i], v["rotation_deg"][i] = vd.displacement_m, vd.rotation_deg
    v["val_metric"][i], v["metric_reference"][i] = vd.metric, vd.metric_reference
    v["ho_penetration_m"][i] = vd.ho_penetration_m
    v["hh_penetration_m"][i] = vd.hh_penetration_m
    v["num_contacts"][i] = vd.num_contacts
    for g, dist in vd.group_distances.items():
        if g in group_index:
            v["group_distances"][i, group_index[g]] = dist
    for b in vd.contact_links:
        if b in body_index:
            v["contact_links"][i, body_index[b]] = True
    if vd.squeeze_joints is not None:
        v["squeeze_qpos"][i] = np.concatenate([root, vd.squeeze_joints])
    if vd.pregrasp is not None:
        p = np.asarray(vd.pregrasp)[:k]
        v["pregrasp_qpos"][i, :len(p)] = p
        v["pregrasp_count"][i] = len(p)


def unit_arrays(cfg, config_hash: str, hand, templates, unit, seed: int, scaled, cands,
                res: dict, errors: np.ndarray, v: dict, slot_info: dict) -> dict:
    """Every array of one object-size file (the keys above): the run's config and its
    fingerprint (``run_config.config_fingerprint``), ``unit`` (a ``run_state.Unit``), its
    ``seed``, the scaled object, the initial candidates (numpy), the refinement result
    (``stages.result_to_numpy``), refine-error mask, verdicts, and the candidates' template
    slots' ``generation`` (n,) and link-frame ``hand_normals`` (n, m, 3)
    (``TemplateLibrary.slot_info``)."""
    T = templates
    quat = res["root_quat"].astype(np.float64)
    nrm = np.linalg.norm(quat, axis=1, keepdims=True)
    quat = np.where(nrm > 1e-6, quat / np.where(nrm > 1e-6, nrm, 1.0), quat)
    grasp = np.concatenate([res["root_pos"], quat, res["joints"]], 1)
    init_q = np.concatenate([cands.root_pos, cands.root_quat, cands.joints], 1)
    pieces = [np.asarray(p, np.float64) for p in scaled.pieces]
    tmpl = res["template"].astype(np.int32)
    return {
        "format": ds.FORMAT, "unit_key": unit.key, "object": unit.obj.name,
        "object_hash": unit.obj.content_hash, "size": float(unit.size),
        "seed": np.int64(seed), "run_seed": np.int64(cfg.run.seed),
        "config_hash": config_hash, "hand": hand.name,
        "joint_names": np.array(hand.joint_names), "body_names": np.array(hand.body_names),
        "group_names": np.array(T.group_names), "template_names": np.array(T.names),
        "grasp_qpos": grasp, "init_qpos": init_q.astype(np.float64),
        "squeeze_qpos": v["squeeze_qpos"], "pregrasp_qpos": v["pregrasp_qpos"],
        "pregrasp_count": v["pregrasp_count"],
        "template": tmpl, "template_name": np.array(T.names)[tmpl],
        "template_categories": np.array(T.categories),
        "template_category": np.array(T.categories)[tmpl],
        "template_generation": np.asarray(slot_info["generation"], np.int32),
        "contact_body": res["body_index"].astype(np.int32),
        "contact_mask": res["mask"].astype(bool),
        "contact_hand_points": res["hand_points"].astype(np.float32),
        "contact_hand_normals": np.asarray(slot_info["hand_normals"], np.float32),
        "contact_object_points": res["object_points"].astype(np.float32),
        "contact_object_normals": res["object_normals"].astype(np.float32),
        "metric": res["metric"].astype(np.float32),
        "penetration": res["penetration"].astype(np.float32),
        "gpu_pass": res["gpu_pass"].astype(bool), "refine_error": errors,
        "gpu_cause": res["gpu_cause"].astype(np.int32),
        "init_valid": cands.valid.astype(bool),
        "init_metric": cands.metric.astype(np.float32),
        "trace_residual": res["trace_residual"], "trace_metric": res["trace_metric"],
        "trace_penetration": res["trace_penetration"],
        "object_piece_vertices": np.concatenate(pieces, 0),
        "object_piece_sizes": np.array([len(p) for p in pieces], np.int32),
        "object_center_of_mass": np.asarray(scaled.center_of_mass, np.float64),
        **v,
    }


def unit_info(arrays) -> dict:
    """Manifest summary of one object-size: attempts, successes, GPU-filter survivors, stages."""
    stages: dict = {}
    for st in arrays["stage"]:
        stages[str(st)] = stages.get(str(st), 0) + 1
    return {"attempts": int(len(arrays["passed"])), "successes": int(np.sum(arrays["passed"])),
            "gpu_pass": int(np.sum(arrays["gpu_pass"])), "stages": dict(sorted(stages.items()))}


def unit_records(d: Mapping) -> list[dict]:
    """Per-attempt metric records (``metrics.summarize`` input) from a loaded object-size."""
    groups = [str(g) for g in d["group_names"]]
    bodies = [str(b) for b in d["body_names"]]
    q = np.asarray(d["grasp_qpos"])
    recs = []
    for i in range(len(q)):
        gd = {g: float(x) for g, x in zip(groups, d["group_distances"][i]) if np.isfinite(x)}
        links = [b for b, on in zip(bodies, d["contact_links"][i]) if on]
        recs.append({
            "object": str(d["object"]), "size": float(d["size"]),
            "template": str(d["template_name"][i]), "passed": bool(d["passed"][i]),
            "category": (str(d["template_category"][i]) if "template_category" in d
                         else ""),
            "stage": str(d["stage"][i]), "group_distances": gd, "contact_links": links,
            "direction": str(d["direction"][i]) if "direction" in d else "",
            "gpu_cause": int(d["gpu_cause"][i]) if "gpu_cause" in d else 0,
            "init_valid": bool(d["init_valid"][i]) if "init_valid" in d else True,
            "ho_penetration_m": float(d["ho_penetration_m"][i]),
            "hh_penetration_m": float(d["hh_penetration_m"][i]),
            "root_pos": q[i, :3].tolist(), "root_quat": q[i, 3:7].tolist(),
            "joints": q[i, 7:].tolist(),
        })
    return recs

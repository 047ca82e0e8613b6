"""The pipeline's GPU and CPU stages for one object-size, behind one interface each.

**Refiner** (the protocol every refinement backend implements: the MJX refiner
``admm.Refiner.refine``, a benchmark's per-method refiner, the tests' identity stub)::

    refine_fn(scaled_object, candidates, required, sharding=None) -> result

``candidates``: an ``init.Candidates`` batch of B; ``required`` (B, G): finger groups each
candidate's template needs in contact; ``sharding``: the candidate axis' NamedSharding over the
device mesh, or None. The result is an ``admm.RefineResult`` or any object or dict with its
fields (:data:`RESULT_FIELDS`; ``gpu_cause`` and the ``*_trace`` fields are optional).

:func:`refine_in_batches` runs a refiner over a unit's candidates in fixed-size batches and
contains a failing batch; :func:`validate_survivors` runs the CPU validation on the GPU
filter's survivors and packs the verdicts into the dataset's arrays
(:mod:`mjx_graspadmm.schema`).
"""

from __future__ import annotations

import logging

import numpy as np

from mjx_graspadmm import schema
from mjx_graspadmm.config import Config

log = logging.getLogger("mjx_graspadmm")

RESULT_FIELDS = ("root_pos", "root_quat", "joints", "hand_points", "object_points",
                 "object_normals", "mask", "body_index", "template", "metric", "penetration",
                 "gpu_pass")
TRACE_FIELDS = ("residual", "metric", "penetration")   # read from ``<name>_trace``, (K, B)
# Optional result fields (zeros when a refiner does not report them).
OPTIONAL_RESULT_FIELDS = {"gpu_cause": np.int32}


def _field(res, name):
    return res.get(name) if isinstance(res, dict) else getattr(res, name, None)


def result_to_numpy(res, n: int) -> dict:
    """A refiner's result as numpy arrays cut to ``n`` candidates; traces as ``trace_<name>``
    (K, n) (K = 0 when absent)."""
    out = {}
    for f in RESULT_FIELDS:
        v = _field(res, f)
        if v is None:
            raise ValueError(f"refine result has no field {f!r}")
        out[f] = np.asarray(v)[:n]
    for f, dtype in OPTIONAL_RESULT_FIELDS.items():
        v = _field(res, f)
        out[f] = np.zeros(n, dtype) if v is None else np.asarray(v)[:n].astype(dtype)
    for f in TRACE_FIELDS:
        v = _field(res, f"{f}_trace")
        out[f"trace_{f}"] = (np.zeros((0, n), np.float32) if v is None
                             else np.asarray(v, np.float32).reshape(len(v), -1)[:, :n])
    return out


def identity_result(cands) -> dict:
    """:func:`result_to_numpy`'s output for the candidates themselves (no hand motion), empty
    traces: what a batch whose refinement raised keeps."""
    n = len(cands.root_pos)
    c = {f: np.asarray(getattr(cands, f)) for f in RESULT_FIELDS if f != "gpu_pass"}
    return {**c, "gpu_pass": np.asarray(cands.valid).astype(bool),
            "gpu_cause": np.zeros(n, np.int32),
            **{f"trace_{f}": np.zeros((0, n), np.float32) for f in TRACE_FIELDS}}


def _concat_batches(parts: list[dict]) -> dict:
    """Batch results joined along the candidate axis (traces along axis 1, padded with NaN
    when batches ran different numbers of iterations)."""
    out = {}
    for k in parts[0]:
        axis = 1 if k.startswith("trace_") else 0
        ks = {p[k].shape[0] for p in parts} if axis else None
        if axis and len(ks) > 1:  # batches with different trace lengths: pad with NaN
            K = max(ks)
            parts_k = [np.concatenate([p[k], np.full((K - len(p[k]), p[k].shape[1]),
                                                     np.nan, np.float32)]) for p in parts]
        else:
            parts_k = [p[k] for p in parts]
        out[k] = np.concatenate(parts_k, axis=axis)
    return out


def refine_in_batches(refine_fn, scaled, cands, required_of, batch_size: int,
                      sharding=None, num_devices: int = 1) -> tuple[dict, np.ndarray]:
    """Refine ``cands`` (numpy) in batches of ``batch_size`` (rounded up to a multiple of
    ``num_devices``; the last batch padded by repeating its last candidate). ``required_of``
    maps template indices to (B, G) required groups. Returns (numpy result, refine_error
    mask): a batch whose refiner raises keeps its initial poses, fails the GPU filter and is
    flagged, so it never poisons the rest."""
    import jax

    n = len(cands.root_pos)
    bs = min(batch_size, n)
    bs = -(-bs // num_devices) * num_devices
    parts, errors = [], np.zeros(n, bool)
    for start in range(0, n, bs):
        real = np.arange(start, min(start + bs, n))
        idx = np.concatenate([real, np.full(bs - len(real), real[-1])])
        batch = jax.tree_util.tree_map(lambda a: a[idx], cands)
        batch = (jax.device_put(batch, sharding) if sharding is not None
                 else jax.device_put(batch))
        try:
            part = result_to_numpy(refine_fn(scaled, batch, required_of(cands.template[idx]),
                                             sharding=sharding), len(real))
        except Exception as exc:  # noqa: BLE001 - a failing batch must not stop the run
            log.error("refinement of %s size %s batch %d failed: %s", scaled.name,
                      scaled.size, start // bs, exc)
            part = identity_result(jax.tree_util.tree_map(lambda a: a[real], cands))
            part["gpu_pass"] = np.zeros(len(real), bool)
            errors[real] = True
        parts.append(part)
    return _concat_batches(parts), errors


def first_stages(res: dict, errors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(stage (n,) before CPU validation: "nan", "refine_error", "gpu_filter" or "" for a
    survivor; survivor mask (n,)). A non-finite pose or metric, or a zero quaternion, is
    "nan"."""
    quat = res["root_quat"].astype(np.float64)
    finite = (np.isfinite(res["root_pos"]).all(1) & np.isfinite(quat).all(1)
              & np.isfinite(res["joints"]).all(1) & np.isfinite(res["metric"])
              & np.isfinite(res["penetration"]) & (np.linalg.norm(
                  np.nan_to_num(quat), axis=1) > 1e-6))
    gpu_pass = res["gpu_pass"].astype(bool) & finite & ~errors
    stage = np.where(~finite, "nan", np.where(errors, "refine_error",
                                              np.where(~gpu_pass, "gpu_filter", "")))
    return stage, gpu_pass


def settle_survivors(val, hand, res: dict, todo: np.ndarray, grasps):
    """``grasps`` (the survivors ``todo`` of ``res``) settled on the validation model
    (:mod:`mjx_graspadmm.settle`); their poses in ``res`` are replaced by the settled ones, so
    the dataset stores the poses that were validated. Settled once: a second validation of
    the same ``res`` (another friction) judges the same settled poses."""
    from mjx_graspadmm.settle import settle

    if res.get("settled") is True:
        return grasps
    out = settle(val, grasps, hand.body_names, res["body_index"][todo],
                 res["hand_points"][todo], res["object_points"][todo],
                 res["object_normals"][todo], res["mask"][todo])
    for name, value in (("root_pos", out.root_pos), ("root_quat", out.root_quat),
                        ("joints", out.joints)):
        res[name] = res[name].copy()
        res[name][todo] = value.astype(res[name].dtype)
    res["settled"] = True
    return out


def validate_survivors(hand, templates, scaled, res: dict, errors: np.ndarray,
                       cfg: Config) -> dict:
    """Stage per candidate and the verdict arrays (numpy, :func:`schema.empty_verdicts`'
    keys), the GPU filter's survivors validated on the CPU with ``cfg``'s validation
    settings (a benchmark may pass another friction). A hand validated on another model than
    it was refined on (``validate.hand_mjcf``) is first settled on it
    (``validate.settle_steps``): ``res``'s survivor poses become the settled ones."""
    from mjx_graspadmm.assets.hands import validation_hand
    from mjx_graspadmm.validate import Grasps, Validator

    n = len(res["root_pos"])
    stage, gpu_pass = first_stages(res, errors)
    v = schema.empty_verdicts(n, len(templates.group_names), len(hand.body_names),
                              hand.num_joints, cfg.validate.pregrasp_waypoints)
    v["stage"] = stage.astype("<U16")
    for i in np.nonzero(stage == "nan")[0]:
        v["detail"][i] = "non-finite pose or metric after refinement"
    for i in np.nonzero(stage == "refine_error")[0]:
        v["detail"][i] = "refinement of this batch raised an error (see the log)"
    todo = np.nonzero(gpu_pass)[0]
    if len(todo):
        quat = res["root_quat"].astype(np.float64)
        vhand = validation_hand(hand, cfg.validate.hand_mjcf)
        val = Validator(vhand, scaled.pieces, scaled.center_of_mass, cfg)
        q = quat[todo] / np.linalg.norm(quat[todo], axis=1, keepdims=True)
        grasps = Grasps(res["root_pos"][todo], q, res["joints"][todo])
        if cfg.validate.settle_steps > 0 and vhand.mjcf_path != hand.mjcf_path:
            grasps = settle_survivors(val, hand, res, todo, grasps)
            quat = res["root_quat"].astype(np.float64)
        req = templates.required_names(res["template"][todo])
        verdicts = val.validate(grasps, required_groups=req, workers=cfg.validate.workers)
        gidx = {g: j for j, g in enumerate(templates.group_names)}
        bidx = {b: j for j, b in enumerate(hand.body_names)}
        for i, vd in zip(todo, verdicts):
            root = np.concatenate([res["root_pos"][i], quat[i] / np.linalg.norm(quat[i])])
            schema.store_verdict(v, i, vd, root, gidx, bidx)
    return v

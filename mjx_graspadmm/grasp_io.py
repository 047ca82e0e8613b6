"""External grasp files (the DexGraspBench / BODex and Dexonomy formats) and judging them.

Both formats are a pickled ``dict`` saved with ``np.save`` (load with ``allow_pickle``):

- DexGraspBench / BODex: ``obj_path``, ``obj_scale`` (multiplies the normalised mesh),
  ``obj_pose`` (7: xyz + wxyz, object in the world), 1-D ``pregrasp_qpos``, ``grasp_qpos``,
  ``squeeze_qpos`` (7 + nj: root xyz, root wxyz, joints).
- Dexonomy: ``grasp_qpos``, ``squeeze_qpos`` (1 x (7 + nj)), ``pregrasp_qpos`` (k x (7 + nj),
  far -> near), ``obj_pose``, ``obj_scale``, ``tmpl_name`` and contact fields (ignored here).

Poses are in the world; :func:`to_object_frame` moves them into the object frame the validator
uses. Objects come from a DexGraspNet-style folder ``<root>/<id>/``:
``urdf/meshes/convex_piece_*.obj`` (CoACD pieces in the normalised frame) and ``info/simplified.json`` (``gravity_center``), both
scaled by ``obj_scale``.

Hands: any MJCF + spec pair through :func:`mjx_graspadmm.assets.hands.load_hand`. Hands whose
MJCF has joints above the hand root (Menagerie's Shadow hand has a forearm and two wrist joints)
are first rewritten by :func:`reroot_mjcf` (MjSpec: delete those joints, make the root body a
child of the worldbody, drop actuators/tendons/sensors the scene builder replaces anyway).
"""

from __future__ import annotations

import dataclasses
import glob
import json
import os
from collections import defaultdict
from pathlib import Path
from typing import Iterable, Optional, Sequence

import mujoco
import numpy as np

from mjx_graspadmm.assets.hands import HandAsset
from mjx_graspadmm.config import Config
from mjx_graspadmm.rotations import quat_conj_np, quat_mul_np, quat_rotate_np
from mjx_graspadmm.validate import Grasps, Validator, Verdict

_SUFFIX = "__reroot"

# DexGraspBench / BODex put the free joint on the hand MJCF's own world frame, in which their
# Shadow hand's ``rh_palm`` sits at ``pos="0 0 0.034"`` (identity rotation; assets/hand/shadow/
# customized.xml). Our scene's root is ``rh_palm`` itself, so its pose is the file's root pose
# composed with this offset (xyz + wxyz).
BODEX_SHADOW_ROOT_OFFSET = np.array([0.0, 0.0, 0.034, 1.0, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------- hands

def reroot_mjcf(mjcf: str | os.PathLike, root_body: str, out_path: str | os.PathLike,
                remove_joints: Sequence[str] = ()) -> Path:
    """Write an MJCF whose ``root_body`` subtree hangs from the worldbody, without the bodies
    above it, without ``remove_joints`` and without actuators, tendons and sensors.

    Mesh paths are made absolute, so the result can live anywhere (e.g. a temp dir).
    """
    mjcf = Path(mjcf).resolve()
    spec = mujoco.MjSpec.from_file(str(mjcf))
    spec.copy_during_attach = True
    for group in (spec.actuators, spec.tendons, spec.sensors):
        for el in list(group):
            spec.delete(el)
    for key in list(spec.keys):
        spec.delete(key)
    for j in remove_joints:
        spec.delete(spec.joint(j))
    root = spec.body(root_body)
    if root is None:
        raise ValueError(f"{mjcf}: no body {root_body!r}")
    # The chain of ancestors of the root (to delete after copying the subtree out).
    top = root
    while top.parent is not None and top.parent.name != "world":
        top = top.parent
    frame = spec.worldbody.add_frame()
    frame.attach_body(root, "", _SUFFIX)
    if top is not root:
        spec.delete(top)
    else:  # pragma: no cover - already a child of the worldbody
        raise ValueError(f"{mjcf}: {root_body!r} is already a child of the worldbody")
    gone = set()
    for ex in list(spec.excludes):
        n1, n2 = ex.bodyname1, ex.bodyname2
        if not (n1.endswith(_SUFFIX) and n2.endswith(_SUFFIX)):
            spec.delete(ex)
            gone.add((n1, n2))
            continue
        ex.bodyname1, ex.bodyname2 = n1.removesuffix(_SUFFIX), n2.removesuffix(_SUFFIX)
    for group in (spec.bodies, spec.joints, spec.geoms, spec.sites, spec.cameras, spec.lights):
        for el in group:
            if el.name.endswith(_SUFFIX):
                el.name = el.name.removesuffix(_SUFFIX)
    meshdir = Path(spec.meshdir) if spec.meshdir else Path()
    spec.meshdir = str((mjcf.parent / meshdir).resolve())
    texdir = Path(spec.texturedir) if spec.texturedir else Path()
    spec.texturedir = str((mjcf.parent / texdir).resolve())
    spec.compile()  # fail here, not later
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(spec.to_xml())
    return out


def menagerie_shadow_mjcf(shadow_xml: str | os.PathLike, out_dir: str | os.PathLike) -> Path:
    """Menagerie Shadow hand (``right_hand.xml``) without its two wrist joints, root ``rh_palm``
    (the frame of the BODex / DexGraspBench root pose)."""
    return reroot_mjcf(shadow_xml, "rh_palm", Path(out_dir) / "shadow_right_rerooted.xml",
                       remove_joints=("rh_WRJ1", "rh_WRJ2"))


# --------------------------------------------------------------------------- grasp files

@dataclasses.dataclass
class ExternalGrasp:
    """One grasp from a peer file, poses in the world frame.

    grasp (7 + nj,), squeeze (7 + nj,), pregrasp (k, 7 + nj) far -> near;
    obj_pose (7,) xyz + wxyz; obj_scale; obj_id (the object folder name); source path.
    """

    grasp: np.ndarray
    squeeze: np.ndarray
    pregrasp: np.ndarray
    obj_pose: np.ndarray
    obj_scale: float
    obj_id: str
    source: str = ""
    template: str = ""
    index: int = 0


def _as_dict(raw) -> dict:
    if isinstance(raw, np.ndarray) and raw.dtype == object and raw.shape == ():
        raw = raw.item()
    if not isinstance(raw, dict):
        raise ValueError(f"expected a pickled dict, got {type(raw).__name__}")
    return raw


def _obj_id(obj_path) -> str:
    p = Path(str(obj_path))
    if p.suffix:  # a file inside the object folder (mesh/..., urdf/...)
        for part in reversed(p.parts[:-1]):
            if part not in ("mesh", "urdf", "meshes", "info"):
                return part
    return p.name


def parse_grasp_dict(d: dict, source: str = "") -> list[ExternalGrasp]:
    """Grasps of one loaded file (DexGraspBench or Dexonomy); batched files give several."""
    for key in ("grasp_qpos", "obj_pose", "obj_scale"):
        if key not in d:
            raise ValueError(f"{source or 'grasp dict'}: missing key {key!r}")
    grasp = np.asarray(d["grasp_qpos"], np.float64)
    width = grasp.shape[-1]
    grasp = grasp.reshape(-1, width)
    n = len(grasp)
    squeeze = np.asarray(d.get("squeeze_qpos", grasp), np.float64).reshape(n, width)
    pre = np.asarray(d.get("pregrasp_qpos", grasp), np.float64)
    pre = pre.reshape(n, -1, width) if pre.ndim == 3 or n > 1 else pre.reshape(1, -1, width)
    pose = np.asarray(d["obj_pose"], np.float64).reshape(-1, 7)
    scale = np.asarray(d["obj_scale"], np.float64).reshape(-1)
    obj_path = d.get("obj_path", d.get("obj_name", ""))
    if isinstance(obj_path, (list, tuple, np.ndarray)) and len(obj_path):
        obj_path = obj_path[0]
    tmpl = d.get("tmpl_name", "")
    tmpl = str(tmpl[0] if isinstance(tmpl, (list, tuple, np.ndarray)) and len(tmpl) else tmpl)
    return [ExternalGrasp(grasp=grasp[i], squeeze=squeeze[i], pregrasp=pre[i],
                          obj_pose=pose[min(i, len(pose) - 1)],
                          obj_scale=float(scale[min(i, len(scale) - 1)]),
                          obj_id=_obj_id(obj_path), source=source, template=tmpl, index=i)
            for i in range(n)]


def load_grasp_file(path: str | os.PathLike) -> list[ExternalGrasp]:
    raw = np.load(str(path), allow_pickle=True)
    return parse_grasp_dict(_as_dict(raw), str(path))


def find_grasp_files(root: str | os.PathLike) -> list[Path]:
    """Every ``*.npy`` below ``root`` (sorted, numerically within a folder)."""
    def key(p: Path):
        return (str(p.parent), int(p.stem) if p.stem.isdigit() else 1 << 30, p.stem)
    return sorted((Path(p) for p in glob.glob(str(Path(root) / "**" / "*.npy"), recursive=True)),
                  key=key)


def load_grasps(paths: Iterable[str | os.PathLike]) -> list[ExternalGrasp]:
    out = []
    for p in paths:
        out.extend(load_grasp_file(p))
    return out


# --------------------------------------------------------------------------- frames

def to_object_frame(qpos: np.ndarray, obj_pose: np.ndarray) -> np.ndarray:
    """Hand qpos(es) ``[xyz, wxyz, joints]`` from the world into the object frame."""
    qpos = np.array(qpos, np.float64)
    flat = qpos.reshape(-1, qpos.shape[-1])
    t, q = np.asarray(obj_pose[:3], np.float64), np.asarray(obj_pose[3:7], np.float64)
    q = q / np.linalg.norm(q)
    qi = quat_conj_np(q)
    for row in flat:
        row[:3] = quat_rotate_np(qi, row[:3] - t)
        r = quat_mul_np(qi, row[3:7] / np.linalg.norm(row[3:7]))
        row[3:7] = r if r[0] >= 0 else -r
    return flat.reshape(qpos.shape)


def compose_root(qpos: np.ndarray, offset: Optional[np.ndarray]) -> np.ndarray:
    """Root poses ``[xyz, wxyz, ...]`` composed with a body offset ``(7,)`` in the root frame."""
    qpos = np.array(qpos, np.float64)
    if offset is None:
        return qpos
    off = np.asarray(offset, np.float64)
    flat = qpos.reshape(-1, qpos.shape[-1])
    for row in flat:
        q = row[3:7] / np.linalg.norm(row[3:7])
        row[:3] = row[:3] + quat_rotate_np(q, off[:3])
        row[3:7] = quat_mul_np(q, off[3:7] / np.linalg.norm(off[3:7]))
    return flat.reshape(qpos.shape)


def to_grasps(records: Sequence[ExternalGrasp], num_joints: int,
              root_offset: Optional[np.ndarray] = None) -> Grasps:
    """Object-frame :class:`Grasps` (with the files' squeeze and pregrasp poses).

    ``root_offset`` (7,): pose of our hand's root body in the file's root frame (see
    :data:`BODEX_SHADOW_ROOT_OFFSET`); None = the same frame."""
    w = 7 + num_joints
    records = [dataclasses.replace(r, grasp=compose_root(r.grasp, root_offset),
                                   squeeze=compose_root(r.squeeze, root_offset),
                                   pregrasp=compose_root(r.pregrasp, root_offset))
               for r in records]
    for r in records:
        if r.grasp.shape[-1] != w:
            raise ValueError(f"{r.source}: qpos has {r.grasp.shape[-1]} values, the hand needs "
                             f"{w} (7 root + {num_joints} joints)")
    g = np.stack([to_object_frame(r.grasp, r.obj_pose) for r in records])
    s = np.stack([to_object_frame(r.squeeze, r.obj_pose) for r in records])
    k = max(len(r.pregrasp) for r in records)
    # Pad pregrasp paths to a common length by repeating the farthest pose.
    pre = np.stack([np.concatenate([np.repeat(r.pregrasp[:1], k - len(r.pregrasp), 0),
                                    r.pregrasp]) for r in records])
    pre = np.stack([to_object_frame(p, r.obj_pose) for p, r in zip(pre, records)])
    return Grasps(root_pos=g[:, :3], root_quat=g[:, 3:7], joints=g[:, 7:],
                  squeeze_joints=s[:, 7:], squeeze_root=s[:, :7], pregrasp=pre)


# --------------------------------------------------------------------------- objects

def load_dexgraspnet_object(obj_dir: str | os.PathLike, scale: float):
    """(pieces, com) of a DexGraspNet object folder at ``scale`` (metres, object frame)."""
    import trimesh

    obj_dir = Path(obj_dir)
    files = sorted(glob.glob(str(obj_dir / "urdf" / "meshes" / "convex_piece_*.obj")))
    if not files:
        raise FileNotFoundError(f"{obj_dir}: no urdf/meshes/convex_piece_*.obj")
    pieces = [np.asarray(trimesh.load(f, force="mesh", process=False).vertices) * scale
              for f in files]
    info = obj_dir / "info" / "simplified.json"
    if info.is_file() and "gravity_center" in json.loads(info.read_text()):
        com = np.asarray(json.loads(info.read_text())["gravity_center"], np.float64) * scale
    else:
        mesh = trimesh.load(obj_dir / "mesh" / "simplified.obj", force="mesh")
        com = np.asarray(mesh.center_mass) * scale
    return pieces, com


# --------------------------------------------------------------------------- judging

@dataclasses.dataclass
class JudgedGrasp:
    record: ExternalGrasp
    verdict: Verdict


def judge_external(hand: HandAsset, records: Sequence[ExternalGrasp],
                   objects_root: str | os.PathLike, cfg: Config, workers: int = 0,
                   filters: bool = False, required_groups=None,
                   hand_root_offset: Optional[np.ndarray] = None,
                   displace: Optional[np.ndarray] = None, friction: float | None = None,
                   torsional_friction: float | None = None) -> list[JudgedGrasp]:
    """Judge peer grasps: one :class:`Validator` per (object, scale), six-disturbance test with
    the files' own pregrasp -> grasp -> squeeze. ``filters=True`` runs our post-filters too
    (QP, contacts; the squeeze and pregrasp still come from the file). ``hand_root_offset``: see
    :func:`to_grasps`. ``displace`` (3,) shifts every hand pose (world frame): a negative
    control. ``friction`` / ``torsional_friction``: the hard variant (GraspADMM paper
    Fig. 4: torsional friction 0, tangential 0.5 down to 0.1)."""
    groups = defaultdict(list)
    for i, r in enumerate(records):
        groups[(r.obj_id, round(r.obj_scale, 9))].append(i)
    out: list[Optional[JudgedGrasp]] = [None] * len(records)
    for (obj_id, scale), idx in groups.items():
        pieces, com = load_dexgraspnet_object(Path(objects_root) / obj_id, scale)
        val = Validator(hand, pieces, com, cfg, friction=friction,
                        torsional_friction=torsional_friction)
        recs = [records[i] for i in idx]
        if displace is not None:
            off = np.asarray(displace, np.float64)
            recs = [dataclasses.replace(
                r, grasp=_shift(r.grasp, off), squeeze=_shift(r.squeeze, off),
                pregrasp=_shift(r.pregrasp, off)) for r in recs]
        grasps = to_grasps(recs, hand.num_joints, hand_root_offset)
        verdicts = val.validate(grasps, required_groups=required_groups, workers=workers,
                                filters=filters)
        for i, r, v in zip(idx, recs, verdicts):
            out[i] = JudgedGrasp(r, v)
    return out  # type: ignore[return-value]


@dataclasses.dataclass
class Agreement:
    """Our verdicts against a peer evaluator's on the same grasps.

    agreement: fraction of grasps with the same verdict; ours_only / peer_only: grasps only our
    / only their evaluator passes; peer_gsr: their success fraction; differing: one row per
    differing grasp (path, both verdicts, our stage, both sides' object motion)."""

    agreement: float
    ours_only: int
    peer_only: int
    peer_gsr: float
    differing: list


def compare_verdicts(judged: Sequence[JudgedGrasp], root: str | os.PathLike,
                     verdicts_csv: str | os.PathLike) -> Agreement:
    """Compare with DexGraspBench's per-grasp verdicts: a CSV with ``grasp_relpath`` (the grasp
    file relative to ``root``), ``success`` (0/1), ``delta_pos`` (m), ``delta_angle`` (deg)."""
    import csv

    with open(verdicts_csv, newline="") as f:
        peer = {row["grasp_relpath"]: row for row in csv.DictReader(f)}
    root = Path(root).resolve()
    ours, theirs_ok, rows = [], [], []
    for j in judged:
        rel = Path(j.record.source).resolve().relative_to(root).as_posix()
        if rel not in peer:
            raise KeyError(f"{verdicts_csv}: no verdict for {rel}")
        theirs = peer[rel]
        p_ok, o_ok = theirs["success"].strip() == "1", bool(j.verdict.passed)
        ours.append(o_ok)
        theirs_ok.append(p_ok)
        if p_ok != o_ok:
            rows.append({"grasp_relpath": rel, "ours": int(o_ok), "peer": int(p_ok),
                         "our_stage": j.verdict.stage, "our_direction": j.verdict.direction,
                         "our_delta_pos": round(j.verdict.displacement_m, 5),
                         "our_delta_angle": round(j.verdict.rotation_deg, 3),
                         "peer_delta_pos": float(theirs["delta_pos"]),
                         "peer_delta_angle": float(theirs["delta_angle"])})
    return Agreement(**confusion(ours, theirs_ok), differing=rows)


def confusion(ours: Sequence[bool], peer: Sequence[bool]) -> dict:
    """``agreement`` and ``peer_gsr`` (fractions), ``ours_only`` and ``peer_only`` (counts) of
    two evaluators' verdicts on the same grasps."""
    o, p = np.asarray(ours, bool), np.asarray(peer, bool)
    n = max(len(o), 1)
    return {"agreement": float(np.sum(o == p)) / n, "ours_only": int(np.sum(o & ~p)),
            "peer_only": int(np.sum(~o & p)), "peer_gsr": float(p.sum()) / n}


def _shift(q, off):
    q = np.array(q, np.float64)
    q[..., :3] += off
    return q

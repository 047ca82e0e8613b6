"""Export a run's grasps to the peers' per-grasp formats (Dexonomy and DexGraspBench files).

``python -m mjx_graspadmm.export RUN_DIR --format dexonomy|dexgraspbench [--out DIR] [--all]``

Each grasp becomes one ``.npy`` file holding a pickled dict (``np.save``; load with
``np.load(path, allow_pickle=True).item()``), at
``<out>/<object>/scale<size x 100>_pose000/<attempt>.npy`` (the reference files' layout).
``obj_pose`` is the identity ``[0, 0, 0, 1, 0, 0, 0]``. Every qpos is
``[x, y, z, qw, qx, qy, qz, joints...]`` with the joints in the hand spec's order (for the
built-in Allegro: the MuJoCo Menagerie model's order).

- ``dexonomy``: ``grasp_qpos`` (1, 7+nj), ``squeeze_qpos`` (1, 7+nj), ``pregrasp_qpos``
  (k, 7+nj) far -> near, ``obj_pose``, ``obj_scale``, ``obj_name``, ``hand_cbody`` (m,) contact
  body names, ``hand_cpn_w`` (m, 6) hand contact points + outward normals in the world,
  ``obj_cpn_w`` (m, 6) object contact points + inward normals, ``tmpl_name``.
  The world frame is our object frame, ``obj_scale`` the object size (m, bounding-box
  half-diagonal of the normalised mesh) and the root our ``root_body`` with a free joint.
- ``dexgraspbench``: ``obj_path``, ``obj_scale``, ``obj_pose`` (7), 1-D ``pregrasp_qpos`` (the
  farthest pregrasp waypoint), ``grasp_qpos``, ``squeeze_qpos``, in DexGraspBench's own frames
  so its evaluator reads them unchanged (:mod:`mjx_graspadmm.peer_frames`): ``obj_path`` is the
  object folder (the DexGraspNet folder it came from, else one written under
  ``<out>/objects/<name>``), ``obj_scale`` multiplies that folder's meshes as stored, hand poses
  are shifted to match, and the root is the hand file's world frame, on which DexGraspBench puts
  the free joint.

Only grasps that passed validation are exported unless ``--all`` is given (then every attempt
with a finite pose; squeeze/pregrasp fall back to the grasp pose where validation never built
them). Writes are atomic.
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

from mjx_graspadmm import dataset as ds
from mjx_graspadmm import peer_frames
from mjx_graspadmm.rotations import quat_to_mat_np

FORMATS = ("dexonomy", "dexgraspbench")
IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def scale_folder(size: float) -> str:
    s = size * 100
    if abs(s - round(s)) < 1e-6:
        return f"scale{int(round(s)):03d}_pose000"
    return f"scale{s:07.3f}".replace(".", "p") + "_pose000"


class HandFK:
    """Link frames relative to the hand root (CPU MuJoCo on the hand MJCF)."""

    def __init__(self, hand):
        import mujoco

        self._mj = mujoco
        self.hand = hand
        self.model = hand.model()
        self.data = mujoco.MjData(self.model)
        self.root = self.model.body(hand.root_body).id
        self.qadr = [self.model.jnt_qposadr[self.model.joint(j).id] for j in hand.joint_names]
        self.bids = [self.model.body(b).id for b in hand.body_names]

    def world_points(self, qpos, body_index, points, normals):
        """Link-frame points/normals -> world, for a hand at ``qpos`` (7 + nj)."""
        d = self.data
        d.qpos[:] = 0
        d.qpos[self.qadr] = qpos[7:]
        self._mj.mj_kinematics(self.model, d)
        R0, p0 = d.xmat[self.root].reshape(3, 3), d.xpos[self.root]
        Rw, tw = quat_to_mat_np(qpos[3:7]), qpos[:3]
        P, N = np.zeros((len(points), 3)), np.zeros((len(points), 3))
        for i, (b, p, n) in enumerate(zip(body_index, points, normals)):
            bid = self.bids[int(b)]
            R = d.xmat[bid].reshape(3, 3)
            pr = R0.T @ (d.xpos[bid] + R @ p - p0)
            nr = R0.T @ R @ n
            P[i], N[i] = Rw @ pr + tw, Rw @ nr
        return P, N


def _save_npy_atomic(path: Path, obj: dict) -> None:
    buf = io.BytesIO()
    np.save(buf, np.array(obj, dtype=object), allow_pickle=True)
    ds.write_bytes_atomic(path, buf.getvalue())


def grasp_dicts(unit: dict, fmt: str, include_all: bool = False, fk: HandFK | None = None,
                frame: peer_frames.ObjectFrame | None = None,
                root_offset: np.ndarray | None = None):
    """(attempt index, dict) for every exported grasp of one loaded object-size file;
    ``frame`` and ``root_offset`` (:mod:`mjx_graspadmm.peer_frames`) place ``dexgraspbench``
    grasps in the peer's object and hand frames (None: ours)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r} (known: {FORMATS})")
    q = np.asarray(unit["grasp_qpos"], np.float64)
    size = float(unit["size"])
    finite = np.isfinite(q).all(1)
    sel = finite & (np.ones(len(q), bool) if include_all else np.asarray(unit["passed"], bool))
    bodies = [str(b) for b in unit["body_names"]]
    shift = np.zeros(3) if frame is None else frame.shift(size)
    off = IDENTITY_POSE if root_offset is None else root_offset

    def peer(qpos):
        return peer_frames.to_peer_root(qpos, off, shift)

    for i in np.nonzero(sel)[0]:
        g = q[i]
        sq = unit["squeeze_qpos"][i]
        sq = sq if np.isfinite(sq).all() else g
        k = int(unit["pregrasp_count"][i])
        pre = unit["pregrasp_qpos"][i, :k] if k else g[None]
        if fmt == "dexgraspbench":
            yield int(i), {"obj_path": "" if frame is None else frame.obj_path,
                           "obj_scale": size if frame is None else frame.obj_scale(size),
                           "obj_pose": IDENTITY_POSE, "pregrasp_qpos": peer(pre[0]),
                           "grasp_qpos": peer(g), "squeeze_qpos": peer(sq)}
            continue
        mask = np.asarray(unit["contact_mask"][i], bool)
        bidx = np.asarray(unit["contact_body"][i])[mask]
        hp = np.asarray(unit["contact_hand_points"][i], np.float64)[mask]
        hn = np.asarray(unit["contact_hand_normals"][i], np.float64)[mask]
        if fk is not None:
            P, N = fk.world_points(g, bidx, hp, hn)
        else:
            P, N = np.full_like(hp, np.nan), np.full_like(hn, np.nan)
        op = np.asarray(unit["contact_object_points"][i], np.float64)[mask]
        on = np.asarray(unit["contact_object_normals"][i], np.float64)[mask]
        yield int(i), {
            "grasp_qpos": g[None].copy(), "squeeze_qpos": np.asarray(sq, np.float64)[None],
            "pregrasp_qpos": np.asarray(pre, np.float64).copy(), "obj_pose": IDENTITY_POSE,
            "obj_scale": size, "obj_name": str(unit["object"]),
            "hand_cbody": [bodies[int(b)] for b in bidx],
            "hand_cpn_w": np.concatenate([P, N], 1), "obj_cpn_w": np.concatenate([op, on], 1),
            "tmpl_name": str(unit["template_name"][i]),
        }


def export_run(run_dir, fmt: str, out=None, include_all: bool = False, hand=None) -> list[Path]:
    """Write per-grasp files of every object-size of ``run_dir``; returns the paths."""
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "export" / fmt
    manifest = ds.read_manifest(run_dir) or {}
    entries = {o["name"]: o for o in manifest.get("objects", [])}
    if hand is None:
        from mjx_graspadmm.assets.hands import load_hand
        h = manifest.get("hand", {})
        hand = (load_hand(spec=h["spec"], mjcf=h["mjcf"]) if h.get("spec")
                else load_hand("allegro_right"))
    fk = HandFK(hand) if fmt == "dexonomy" else None
    offset = peer_frames.root_offset(hand) if fmt == "dexgraspbench" else None
    frames: dict = {}
    written = []
    for path in ds.find_units(run_dir):
        unit = ds.load_unit(path)
        name = str(unit["object"])
        folder = f"{ds.safe_name(name)}/{scale_folder(float(unit['size']))}"
        if fmt == "dexgraspbench" and name not in frames:
            entry = {"sources": [], **entries.get(name, {}), "name": name}
            frames[name] = peer_frames.object_frame(
                entry, lambda e=entry: _object_asset(run_dir, e), out / "objects")
        for i, d in grasp_dicts(unit, fmt, include_all, fk, frames.get(name), offset):
            p = ds.inside(out, f"{folder}/{i}.npy")
            _save_npy_atomic(p, d)
            written.append(p)
    return written


def _object_asset(run_dir: Path, entry: dict):
    """The run's asset of a manifest object, loaded as the run loaded it (through the object
    cache; built-ins rebuilt): from its folder when it came from one, else from its file."""
    from mjx_graspadmm.config import load_config

    cfg = load_config(run_dir / "config.yaml") if (run_dir / "config.yaml").is_file() else None
    ocfg = cfg.objects if cfg is not None else None
    src = (entry.get("sources") or [""])[0]
    if src.startswith("builtin:"):
        from mjx_graspadmm.assets.procedural import builtin_object
        return builtin_object(src.split(":", 1)[1], ocfg)
    from mjx_graspadmm.assets.objects import load_object
    surface = Path(src)
    for folder in (surface.parent, surface.parent.parent):   # <obj>/x.obj, <obj>/mesh/x.obj
        if folder.name == entry["name"] and folder.is_dir():
            return load_object(folder, ocfg)
    return load_object(surface, ocfg)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjx_graspadmm.export",
                                 description="Export a run's grasps to a peer format.")
    ap.add_argument("run_dir")
    ap.add_argument("--format", required=True, choices=FORMATS)
    ap.add_argument("--out", default=None, help="output folder (default RUN_DIR/export/FORMAT)")
    ap.add_argument("--all", action="store_true",
                    help="every attempt with a finite pose, not only validated grasps")
    a = ap.parse_args(argv)
    if not (Path(a.run_dir) / "manifest.json").is_file():
        print(f"error: {a.run_dir}: no manifest.json (not a run folder)", file=sys.stderr)
        return 2
    paths = export_run(a.run_dir, a.format, a.out, a.all)
    print(f"wrote {len(paths)} {a.format} grasp files"
          + (f" under {paths[0].parents[2]}" if paths else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The peers' frames for exported grasps (DexGraspBench @ 1e7a5a6f, as measured by replaying
our files in its evaluator unmodified).

Object: DexGraspBench loads ``<obj_path>/urdf/meshes/convex_piece_*.obj`` scaled by
``obj_scale`` as stored, and reads ``<obj_path>/info/simplified.json`` (``mass``, ``density``,
``scale``: it sets the density so the object weighs 0.1 kg). It neither re-centres nor
re-scales the mesh. Our object is normalised (``original = normalised * norm_scale +
norm_center``) and a grasp of size s lives in ``normalised * s``, so in the peer's frame the
object is ``original * (s / norm_scale)`` and every hand pose moves by ``norm_center * s /
norm_scale`` (no rotation). An object that did not come as such a folder (a bare mesh, a
built-in) gets one written from our normalised mesh and pieces (``obj_scale = s``, no shift).

Hand: the peers put the free joint on the hand file's **world** frame, while our scenes put it
on ``root_body``; the root body's pose in the hand MJCF (e.g. the Allegro ``palm`` at
``quat="0 1 0 1"``) is the offset between the two: ``peer_root = our_root ⊗ offset⁻¹``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjx_graspadmm.fileio import write_bytes_atomic
from mjx_graspadmm.rotations import quat_conj_np, quat_mul_np, quat_rotate_np


@dataclass(frozen=True)
class ObjectFrame:
    """Where one object lives for the peer: ``obj_path`` (its folder), the factor
    ``obj_scale / size`` and the shift ``(3,) / size`` of hand poses (both per metre of size)."""

    obj_path: str
    scale_per_size: float
    shift_per_size: np.ndarray

    def obj_scale(self, size: float) -> float:
        return float(size) * self.scale_per_size

    def shift(self, size: float) -> np.ndarray:
        return float(size) * self.shift_per_size


def root_offset(hand) -> np.ndarray:
    """(7,) pose (xyz, wxyz) of ``hand.root_body`` in its MJCF's world frame."""
    model = hand.model()
    b = model.body(hand.root_body).id
    quat = model.body_quat[b] / np.linalg.norm(model.body_quat[b])
    return np.concatenate([model.body_pos[b], quat])


def to_peer_root(qpos: np.ndarray, offset: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``[xyz, wxyz, joints]`` of our root body -> the same with the peer's root frame (the
    hand file's world frame), translated by ``shift``; the inverse of
    :func:`mjx_graspadmm.grasp_io.compose_root` up to the shift."""
    q = np.array(qpos, np.float64)
    rot = quat_mul_np(q[3:7] / np.linalg.norm(q[3:7]), quat_conj_np(offset[3:7]))
    q[:3] = q[:3] - quat_rotate_np(rot, offset[:3]) + shift
    q[3:7] = rot
    return q


def dexgraspnet_folder(sources) -> Path | None:
    """The DexGraspNet-style folder an object was loaded from (its ``urdf/meshes`` pieces and
    ``info/simplified.json`` among the sources), else None."""
    paths = [Path(s) for s in sources if not str(s).startswith("builtin:")]
    for p in paths:
        if p.name == "simplified.obj" and p.parent.name == "mesh":
            root = p.parent.parent
            if (root / "info" / "simplified.json").is_file() and any(
                    (root / "urdf" / "meshes").glob("convex_piece_*.obj")):
                return root
    return None


def _obj_text(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in vertices]  # exact round trip
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return ("\n".join(lines) + "\n").encode()


def write_object_folder(asset, folder: Path) -> Path:
    """``folder`` in DexGraspNet's layout from our normalised object: ``mesh/simplified.obj``,
    ``urdf/meshes/convex_piece_NNN.obj`` (the validation pieces) and ``info/simplified.json``
    (``mass`` = the pieces' volume at density and scale 1, so the peer's 0.1 kg holds;
    ``gravity_center`` our centre of mass)."""
    import trimesh

    folder = Path(folder)
    write_bytes_atomic(folder / "mesh" / "simplified.obj", _obj_text(asset.vertices, asset.faces))
    volume = 0.0
    for i, piece in enumerate(asset.pieces):
        hull = trimesh.convex.convex_hull(np.asarray(piece, np.float64))
        volume += float(hull.volume)
        write_bytes_atomic(folder / "urdf" / "meshes" / f"convex_piece_{i:03d}.obj",
                           _obj_text(hull.vertices, hull.faces))
    info = {"gravity_center": [float(x) for x in asset.center_of_mass], "scale": 1.0,
            "density": 1.0, "mass": volume}
    write_bytes_atomic(folder / "info" / "simplified.json", json.dumps(info, indent=1).encode())
    return folder


def object_frame(entry: dict, load_asset, objects_dir: Path) -> ObjectFrame:
    """The peer frame of a manifest object entry (``sources``, ``norm_center``,
    ``norm_scale``). ``load_asset()`` returns the object's asset when a folder must be written
    under ``objects_dir``."""
    folder = dexgraspnet_folder(entry.get("sources") or [])
    if folder is not None:
        if "norm_scale" in entry:
            center, h = np.asarray(entry["norm_center"], np.float64), float(entry["norm_scale"])
        else:  # a manifest from before norm_center / norm_scale were recorded
            asset = load_asset()
            center, h = np.asarray(asset.norm_center, np.float64), float(asset.norm_scale)
        return ObjectFrame(str(folder.resolve()), 1.0 / h, center / h)
    from mjx_graspadmm.dataset import safe_name
    out = write_object_folder(load_asset(), objects_dir / safe_name(entry["name"]))
    return ObjectFrame(str(out.resolve()), 1.0, np.zeros(3))

"""Object assets: normalising an object and choosing its refinement surface.

Inputs (:func:`load_object`: a mesh file or an object folder) are described in
:mod:`mjx_graspadmm.assets.object_inputs`, convex pieces and their two budgets in
:mod:`mjx_graspadmm.assets.pieces`, the preprocessing cache in
:mod:`mjx_graspadmm.assets.object_cache`.

Normalisation: the bounding-box centre goes to the origin and the bounding-box half-diagonal
becomes 1 (``original = normalised * norm_scale + norm_center``); an object of size s metres is
the normalised object × s. Convex pieces get exactly the same transform. Every input piece
becomes a CPU validation piece (``ObjectAsset.pieces``); the MJX pieces (``gpu_pieces`` +
``gpu_piece_mask``) are a fixed number of them, merged or padded.
``info["gpu_hull_max_deviation"]`` / ``info["cpu_hull_max_deviation"]`` report the hull
simplifications' Hausdorff deviations (normalised units; × size for metres).

Refinement surface (``ObjectConfig.surface``): the ADMM targets, their normals, the
initialisation's surface samples and the penetration checks use one surface, ``vertices`` /
``faces`` / ``tensors`` of the asset. ``mesh`` is the input surface mesh; ``pieces`` is the
outer surface of the union of the CPU validation pieces (a boolean union by manifold3d), i.e.
the object the validation simulates; ``auto`` takes the union when the pieces stand
out of (or sink into) the mesh by more than ``surface_tolerance`` (90th percentile of the
distance of points sampled on the pieces' surfaces to the mesh, normalised units). Real
objects often ship collision pieces millimetres off their meshes (YCB cracker box 1.8 mm
median, 025_mug 3.4 mm median / 10.5 mm p90, at size 0.1 m): targets on the mesh would then lie
inside the geometry the hand collides with. ``info["surface"]`` records the choice and
``info["piece_mesh_p90"]`` the measured deviation. The centre of mass always comes from the
input mesh. The default is ``auto`` (see ``ObjectConfig.surface``); ``auto`` keeps the mesh
when the union would overflow the closest-point grid (``info["surface_warning"]`` says so).
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ObjectConfig
from .meshtensor import MeshTensors, build_mesh_tensors
from .object_cache import cache_entry, hash_arrays, hash_files, load_cache, save_cache
from .object_inputs import ObjectError, find_layout, read_mesh
from .pieces import (
    coacd_pieces,
    cpu_pieces,
    gpu_piece_arrays,
    hull_vertices,
    piece_mesh_deviation,
    pieces_union,
)


@dataclass(frozen=True)
class ScaledObject:
    """An object at one size (metres, object frame; same layout as :class:`ObjectAsset`)."""

    name: str
    size: float
    vertices: np.ndarray
    faces: np.ndarray
    center_of_mass: np.ndarray
    pieces: tuple
    gpu_pieces: np.ndarray
    gpu_piece_mask: np.ndarray
    tensors: MeshTensors
    surface_vertices: np.ndarray | None = None   # the refinement surface (None: the mesh)
    surface_faces: np.ndarray | None = None

    def surface(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices, faces) of the refinement surface (metres): what ``tensors`` hold."""
        if self.surface_vertices is None:
            return self.vertices, self.faces
        return self.surface_vertices, self.surface_faces


@dataclass(frozen=True, eq=False)
class ObjectAsset:
    """A normalised object (bounding-box centre at 0, half-diagonal 1).

    vertices (V, 3) float64 / faces (F, 3) int64: full-resolution surface mesh.
    center_of_mass (3,): from the enclosed volume (surface centroid for open meshes).
    norm_center (3,), norm_scale: original = normalised * norm_scale + norm_center.
    pieces: tuple of (n_i, 3) arrays, convex hull vertices for the CPU validation scene.
    gpu_pieces (P, V, 3), gpu_piece_mask (P,) bool: the MJX scene's pieces.
    tensors: :class:`MeshTensors` (scale 1) for closest-point queries, built from the
    refinement surface (see the module docstring: the mesh, or the pieces' union).
    info: statistics (hull deviations, simplification, certified closest-point margin, ...).
    surface_vertices / surface_faces: the refinement surface when it is not the mesh, else None.
    """

    name: str
    sources: tuple[str, ...]
    content_hash: str
    vertices: np.ndarray
    faces: np.ndarray
    center_of_mass: np.ndarray
    norm_center: np.ndarray
    norm_scale: float
    watertight: bool
    pieces: tuple
    gpu_pieces: np.ndarray
    gpu_piece_mask: np.ndarray
    tensors: MeshTensors
    info: dict = field(default_factory=dict)
    from_cache: bool = False
    surface_vertices: np.ndarray | None = None
    surface_faces: np.ndarray | None = None

    def scaled(self, size: float) -> ScaledObject:
        """The object at ``size`` metres (bounding-box half-diagonal)."""
        s = float(size)
        sv = None if self.surface_vertices is None else self.surface_vertices * s
        return ScaledObject(self.name, s, self.vertices * s, self.faces, self.center_of_mass * s,
                            tuple(p * s for p in self.pieces), self.gpu_pieces * s,
                            self.gpu_piece_mask, self.tensors.with_scale(s), sv,
                            self.surface_faces)

    def mesh_tensors(self, size: float = 1.0) -> MeshTensors:
        """Mesh tensors with ``scale = size`` (shapes independent of the object)."""
        return self.tensors.with_scale(size)


# ---------------------------------------------------------------------------------------------
# building assets
# ---------------------------------------------------------------------------------------------


def _cached_asset(path: Path, key: str, name: str, sources, content_hash: str):
    """The asset of a valid cache entry, or None (absent or corrupt: rebuild)."""
    fields = load_cache(path, key)
    if fields is None:
        return None
    return ObjectAsset(name=name, sources=tuple(sources), content_hash=content_hash,
                       from_cache=True, **fields)


def make_asset(name: str, vertices: np.ndarray, faces: np.ndarray,
               pieces: Sequence[np.ndarray] | None = None, *, cfg: ObjectConfig | None = None,
               sources: Sequence[str] = (), content_hash: str | None = None,
               extra_info: dict | None = None, label: str | None = None) -> ObjectAsset:
    """Normalise a mesh (+ optional convex pieces in the same frame) and preprocess it (cached)."""
    cfg = cfg or ObjectConfig()
    label = label or name
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if len(f) == 0 or len(v) == 0:
        raise ObjectError(f"{label}: empty mesh (no triangles)")
    if not np.all(np.isfinite(v)):
        raise ObjectError(f"{label}: mesh has non-finite (NaN/inf) vertices")
    if content_hash is None:
        content_hash = hash_arrays(v, f, *([np.asarray(p) for p in pieces] if pieces else []))
    cpath, key = cache_entry(cfg, name, content_hash)
    cached = _cached_asset(cpath, key, name, sources, content_hash)
    if cached is not None:
        return cached
    asset = _build(name, v, f, pieces, cfg, tuple(sources), content_hash, extra_info or {}, label)
    save_cache(cpath, key, asset)
    return asset


def _normalisation(v: np.ndarray, f: np.ndarray, label: str) -> tuple[np.ndarray, float]:
    """Bounding-box centre and half-diagonal of the vertices the faces use (unused vertices
    must not move the object)."""
    lo, hi = v[np.unique(f)].min(0), v[np.unique(f)].max(0)
    center = (lo + hi) / 2
    half_diag = float(np.linalg.norm(hi - lo) / 2)
    ext = hi - lo
    if half_diag <= 0 or ext.min() <= 1e-9 * ext.max():
        raise ObjectError(f"{label}: zero volume (flat or point-like mesh, extents {ext})")
    return center, half_diag


def _normalised_mesh(v, f, center, half_diag, label):
    """The normalised trimesh (merged duplicate vertices, none unused); rejects a flat one."""
    import trimesh

    vn = (v - center) / half_diag
    mesh = trimesh.Trimesh(vn, f, process=True)
    mesh.remove_unreferenced_vertices()
    if hull_vertices(mesh.vertices) is None:
        raise ObjectError(f"{label}: zero volume (all vertices coplanar)")
    return mesh


def _center_of_mass(mesh, label: str) -> tuple[bool, np.ndarray]:
    """(watertight, centre of mass): of the enclosed volume for a closed mesh (turned outward
    first, which the CoACD input then shares), else the surface centroid (with a warning)."""
    watertight = bool(mesh.is_watertight)
    if watertight:
        if mesh.volume < 0:
            mesh.invert()
        if abs(mesh.volume) < 1e-9:
            raise ObjectError(f"{label}: zero volume (closed mesh encloses no volume)")
        com = np.asarray(mesh.center_mass, np.float64)
    else:
        warnings.warn(f"{label}: mesh is not watertight; centre of mass = surface centroid")
        com = np.asarray(mesh.centroid, np.float64)
    return watertight, com


def _piece_hulls(mesh, pieces, center, half_diag, cfg: ObjectConfig, label: str,
                 info: dict) -> list[np.ndarray]:
    """Hull vertices of the input pieces (given the mesh's normalisation) or of CoACD's; pieces
    without volume are dropped. Records ``info["pieces_source"]``."""
    if pieces:
        raw = [(np.asarray(p, np.float64) - center) / half_diag for p in pieces]
        info["pieces_source"] = "input"
    else:
        raw = coacd_pieces(mesh.vertices, mesh.faces, cfg)
        info["pieces_source"] = "coacd"
    hulls = [h for h in (hull_vertices(p) for p in raw) if h is not None]
    if not hulls:
        raise ObjectError(f"{label}: no convex piece with volume")
    return hulls


def _tensors_of(surf_v, surf_f, cfg: ObjectConfig):
    return build_mesh_tensors(surf_v, surf_f, max_faces=cfg.max_faces,
                              grid_resolution=cfg.grid_resolution,
                              max_faces_per_cell=cfg.max_faces_per_cell,
                              grid_margin=cfg.grid_margin)


def _refinement_surface(mesh, cpu: list[np.ndarray], cfg: ObjectConfig, info: dict):
    """(vertices, faces, tensors, tensor info) of the refinement surface chosen by
    ``cfg.surface`` (see the module docstring); records ``info["surface"]`` and, unless the
    mesh is imposed, ``info["piece_mesh_p90"]``. The mesh's tensors measure the deviation."""
    surf_v, surf_f = np.asarray(mesh.vertices), np.asarray(mesh.faces, np.int64)
    tensors, tinfo, _ = _tensors_of(surf_v, surf_f, cfg)
    info["surface"] = "mesh"
    if cfg.surface != "mesh":
        dev = piece_mesh_deviation(tensors, cpu)
        info["piece_mesh_p90"] = dev
        if cfg.surface == "pieces" or dev > cfg.surface_tolerance:
            union = pieces_union(cpu)
            if union is None:
                info["surface_warning"] = "union of the pieces failed; kept the mesh"
                return surf_v, surf_f, tensors, tinfo
            u_tensors, u_info, _ = _tensors_of(*union, cfg)
            # ``auto`` takes the union only where the closest-point grid holds it exactly: a
            # union with more faces near a cell than objects.max_faces_per_cell would give
            # targets millimetres off (the built-in mug's: 2.2 mm), worse than the mesh.
            if cfg.surface == "auto" and u_info["overflow_cells"] > tinfo["overflow_cells"]:
                info["surface_warning"] = (
                    f"the pieces' union overflows objects.max_faces_per_cell in "
                    f"{u_info['overflow_cells']} grid cells; kept the mesh")
            else:
                surf_v, surf_f = union
                tensors, tinfo = u_tensors, u_info
                info["surface"] = "pieces"
    return surf_v, surf_f, tensors, tinfo


def _build(name, v, f, pieces, cfg, sources, content_hash, extra_info, label) -> ObjectAsset:
    """Preprocess one object (no cache): normalise, pieces for both budgets, surface tensors."""
    center, half_diag = _normalisation(v, f, label)
    mesh = _normalised_mesh(v, f, center, half_diag, label)
    watertight, com = _center_of_mass(mesh, label)
    info = dict(extra_info)
    hulls = _piece_hulls(mesh, pieces, center, half_diag, cfg, label, info)
    cpu, cdev = cpu_pieces(hulls, cfg.cpu_max_hull_vertices)
    gpu, mask, gdev, nmerged = gpu_piece_arrays(hulls, cfg)
    surf_v, surf_f, tensors, tinfo = _refinement_surface(mesh, cpu, cfg, info)
    info.update({"num_input_pieces": len(hulls), "num_gpu_pieces": nmerged,
                 "cpu_hull_max_deviation": cdev, "gpu_hull_max_deviation": gdev,
                 "half_diagonal_original": half_diag, **{"tensor_" + k: val for k, val in
                                                          tinfo.items()}})
    if tinfo["certified_margin"] < cfg.grid_margin:
        info["warning"] = (f"closest-point exactness certified within "
                           f"{tinfo['certified_margin']:.3f} (< grid_margin {cfg.grid_margin})")
    own_surface = info["surface"] == "pieces"
    return ObjectAsset(name=name, sources=tuple(sources), content_hash=content_hash,
                       vertices=np.asarray(mesh.vertices),
                       faces=np.asarray(mesh.faces, np.int64), center_of_mass=com,
                       norm_center=center, norm_scale=half_diag,
                       watertight=watertight, pieces=tuple(cpu), gpu_pieces=gpu,
                       gpu_piece_mask=mask, tensors=tensors, info=info, from_cache=False,
                       surface_vertices=surf_v if own_surface else None,
                       surface_faces=surf_f if own_surface else None)


def _read_pieces(piece_paths) -> list[np.ndarray] | None:
    """Vertices of each convex-piece file (None: no piece files, CoACD will make them)."""
    if not piece_paths:
        return None
    pieces = []
    for pp in piece_paths:
        pv, _ = read_mesh(pp)
        pieces.append(pv)
    return pieces


def load_object(path: str | os.PathLike, cfg: ObjectConfig | None = None,
                name: str | None = None) -> ObjectAsset:
    """Load an object from a mesh file or an object folder (layouts: :mod:`.object_inputs`)."""
    cfg = cfg or ObjectConfig()
    path = Path(path)
    surface, piece_paths, info_path = find_layout(path)
    if not surface.is_file():
        raise ObjectError(f"{surface}: file not found")
    name = name or (path.stem if path.is_file() else path.name)
    sources = [surface] + list(piece_paths or []) + ([info_path] if info_path else [])
    content_hash = hash_files(sources)
    cpath, key = cache_entry(cfg, name, content_hash)
    # checked before reading any mesh: a hit costs only the hash of the input files
    cached = _cached_asset(cpath, key, name, [str(s) for s in sources], content_hash)
    if cached is not None:
        return cached
    v, f = read_mesh(surface)
    pieces = _read_pieces(piece_paths)
    extra = {}
    if info_path:
        try:
            extra["meshprocess"] = json.loads(info_path.read_text())
        except (OSError, ValueError) as exc:
            raise ObjectError(f"{info_path}: unreadable info file ({exc})") from exc
    return make_asset(name, v, f, pieces, cfg=cfg, sources=[str(s) for s in sources],
                      content_hash=content_hash, extra_info=extra, label=str(surface))


__all__ = ["ObjectAsset", "ObjectError", "ScaledObject", "load_object", "make_asset"]

"""Object assets: loading, normalising, convex pieces, hull budgets, mesh tensors and the cache.

Inputs (:func:`load_object`):

* a mesh file (OBJ, STL, PLY, OFF, GLB/GLTF, anything trimesh reads; multi-part scenes are
  merged with their node transforms); convex pieces are then computed with CoACD;
* a folder with a surface mesh plus convex pieces ``contact*.stl`` (the YCB / ContactDB layout of
  ``object_sim``: surface ``textured.obj`` or ``<folder name>.stl``, else the folder's only other
  mesh);
* the Dexonomy / MeshProcess layout: ``mesh/simplified.obj``, ``urdf/meshes/convex_piece_*.obj``,
  ``info/simplified.json`` (kept in ``info["meshprocess"]``).

Normalisation: the bounding-box centre goes to the origin and the bounding-box half-diagonal
becomes 1 (``original = normalised * norm_scale + norm_center``); an object of size s metres is
the normalised object × s. Convex pieces get exactly the same transform.

Convex pieces, two budgets:

* CPU validation pieces (``ObjectAsset.pieces``): every input piece, re-hulled and simplified to
  ≤ ``cpu_max_hull_vertices`` vertices;
* MJX pieces (``gpu_pieces`` (P, V, 3) + ``gpu_piece_mask`` (P,)): exactly P = ``num_pieces``
  pieces of ≤ V = ``gpu_max_hull_vertices`` vertices. More than P input pieces are merged
  greedily (the pair whose merged hull adds the least volume); fewer are padded with masked
  tiny tetrahedra (edge 1e-4, normalised units) at the centre of the largest piece, which a hand
  never reaches. Vertex lists shorter than V are padded by repeating their first vertex (this
  leaves the hull unchanged).

Hull simplification keeps a subset of the hull's vertices chosen greedily (start from the
extreme points along ±x, ±y, ±z; repeatedly add the vertex farthest outside the current hull).
The simplified hull lies inside the original, and its Hausdorff distance to it is the largest
distance of a dropped vertex from it; ``info["gpu_hull_max_deviation"]`` /
``info["cpu_hull_max_deviation"]`` report it (normalised units; × size for metres).

CoACD (only for objects without pieces) runs with ``threshold = ObjectConfig.coacd_threshold``
(0.05, CoACD's default concavity threshold, the value Dexonomy/BODex use), ``max_ch_vertex =
cpu_max_hull_vertices``, ``preprocess_mode="auto"``, ``resolution=2000``, MCTS defaults and
``seed=0``.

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
input mesh. The default is ``mesh`` (see ``ObjectConfig.surface``).

Cache: every preprocessing result is stored as one ``.npz`` in ``ObjectConfig.cache_dir``
("" = ``~/.cache/mjx_graspadmm``), keyed by a SHA-256 of the input files' bytes and every
parameter that changes the result; a cache hit does no preprocessing (``from_cache`` is True);
an unreadable or inconsistent entry is rebuilt.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ..config import ObjectConfig
from .meshtensor import MeshTensors, build_mesh_tensors

CACHE_VERSION = "objects-v3"
MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


class ObjectError(ValueError):
    """An object input is unusable; the message names the file and the problem."""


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
# reading meshes
# ---------------------------------------------------------------------------------------------


def read_mesh(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a surface mesh (scenes merged) → (vertices (V, 3) float64, faces (F, 3) int64)."""
    import trimesh

    p = Path(path)
    if not p.is_file():
        raise ObjectError(f"{p}: file not found")
    try:
        loaded = trimesh.load(str(p), process=False, skip_materials=True)
    except Exception as exc:
        raise ObjectError(f"{p}: unreadable mesh ({type(exc).__name__}: {exc})") from exc
    parts = []
    if isinstance(loaded, trimesh.Scene):
        for node in loaded.graph.nodes_geometry:
            tf, gname = loaded.graph[node]
            g = loaded.geometry.get(gname)
            if isinstance(g, trimesh.Trimesh) and len(g.faces):
                v = np.asarray(g.vertices, np.float64) @ tf[:3, :3].T + tf[:3, 3]
                parts.append((v, np.asarray(g.faces, np.int64)))
    elif isinstance(loaded, trimesh.Trimesh):
        parts.append((np.asarray(loaded.vertices, np.float64), np.asarray(loaded.faces, np.int64)))
    elif isinstance(loaded, trimesh.PointCloud):
        raise ObjectError(f"{p}: empty mesh (no triangles, only {len(loaded.vertices)} points)")
    else:
        raise ObjectError(f"{p}: unreadable mesh (got {type(loaded).__name__}, not a surface)")
    if not parts or sum(len(f) for _, f in parts) == 0:
        raise ObjectError(f"{p}: empty mesh (no triangles)")
    verts, faces, off = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    v = np.concatenate(verts)
    f = np.concatenate(faces)
    if not np.all(np.isfinite(v)):
        raise ObjectError(f"{p}: mesh has non-finite (NaN/inf) vertices")
    if f.min() < 0 or f.max() >= len(v):
        raise ObjectError(f"{p}: face indices out of range")
    return v, f


def _hash_files(paths: Sequence[Path]) -> str:
    h = hashlib.sha256()
    for q in sorted(paths, key=lambda x: x.name):
        h.update(q.name.encode())
        h.update(q.read_bytes())
    return h.hexdigest()


def _hash_arrays(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _find_layout(path: Path):
    """→ (surface mesh path, list of piece paths or None, meshprocess info path or None)."""
    if path.is_file():
        return path, None, None
    if not path.is_dir():
        raise ObjectError(f"{path}: file not found")
    simplified = path / "mesh" / "simplified.obj"
    if simplified.exists() or (path / "urdf" / "meshes").is_dir():
        pieces = sorted((path / "urdf" / "meshes").glob("convex_piece_*.obj"))
        info = path / "info" / "simplified.json"
        return simplified, (pieces or None), (info if info.exists() else None)
    pieces = sorted(path.glob("contact*.stl"), key=lambda q: (len(q.name), q.name))
    for cand in (path / "textured.obj", path / f"{path.name}.stl"):
        if cand.exists():
            return cand, (pieces or None), None
    others = [q for q in sorted(path.iterdir())
              if q.suffix.lower() in MESH_EXTENSIONS and not q.name.startswith("contact")]
    if len(others) == 1:
        return others[0], (pieces or None), None
    raise ObjectError(f"{path}: no surface mesh found (expected textured.obj, {path.name}.stl, "
                      f"mesh/simplified.obj or a single mesh file; found {len(others)})")


# ---------------------------------------------------------------------------------------------
# convex hulls
# ---------------------------------------------------------------------------------------------


def _hull(points: np.ndarray):
    from scipy.spatial import ConvexHull

    return ConvexHull(np.asarray(points, np.float64))


def hull_vertices(points: np.ndarray) -> np.ndarray | None:
    """Vertices of the convex hull of ``points``; None when the hull has no volume."""
    try:
        h = _hull(points)
    except Exception:
        return None
    if h.volume <= 1e-15:
        return None
    return np.asarray(points, np.float64)[h.vertices]


def simplify_hull(points: np.ndarray, max_vertices: int) -> tuple[np.ndarray, float]:
    """≤ max_vertices hull vertices (greedy farthest-outside subset) and the Hausdorff deviation."""
    hv = hull_vertices(points)
    if hv is None:
        raise ValueError("degenerate hull")
    if len(hv) <= max_vertices:
        return hv, 0.0
    sel = []
    for ax in range(3):
        sel += [int(np.argmin(hv[:, ax])), int(np.argmax(hv[:, ax]))]
    sel = list(dict.fromkeys(sel))
    c = hv.mean(0)
    while len(sel) < 4:  # pragma: no cover - needs a very flat hull
        d = np.linalg.norm(hv - c, axis=1)
        d[sel] = -1
        sel.append(int(np.argmax(d)))
    sel = sel[:max_vertices]
    while len(sel) < max_vertices:
        try:
            eq = _hull(hv[sel]).equations
        except Exception:
            d = np.linalg.norm(hv - hv[sel].mean(0), axis=1)
            d[sel] = -1
            sel.append(int(np.argmax(d)))
            continue
        out = (hv @ eq[:, :3].T + eq[:, 3]).max(1)
        out[sel] = -np.inf
        k = int(np.argmax(out))
        if out[k] <= 1e-12:
            break
        sel.append(k)
    keep = hv[sel]
    return keep, _hull_deviation(hv, keep)


def _hull_deviation(full: np.ndarray, keep: np.ndarray) -> float:
    """Max distance of ``full`` points from the convex hull of ``keep`` (exact, via trimesh)."""
    import trimesh

    h = _hull(keep)
    eq = h.equations
    outside = (full @ eq[:, :3].T + eq[:, 3]).max(1) > 1e-12
    if not outside.any():
        return 0.0
    mesh = trimesh.Trimesh(keep, h.simplices, process=False)
    _, d, _ = trimesh.proximity.closest_point(mesh, full[outside])
    return float(d.max())


def merge_pieces(pieces: list[np.ndarray], target: int) -> list[np.ndarray]:
    """Greedily merge convex pieces (hull of the union) to at most ``target`` pieces."""
    pieces = [np.asarray(p, np.float64) for p in pieces]
    vols = [_hull(p).volume for p in pieces]
    cache: dict[tuple[int, int], float] = {}
    ids = list(range(len(pieces)))
    store = dict(zip(ids, pieces))
    vol = dict(zip(ids, vols))
    nxt = len(pieces)
    while len(store) > target:
        keys = sorted(store)
        best, best_cost = None, np.inf
        for i_, i in enumerate(keys):
            for j in keys[i_ + 1:]:
                if (i, j) not in cache:
                    cache[(i, j)] = _hull(np.concatenate([store[i], store[j]])).volume
                cost = cache[(i, j)] - vol[i] - vol[j]
                if cost < best_cost:
                    best, best_cost = (i, j), cost
        i, j = best
        merged = hull_vertices(np.concatenate([store.pop(i), store.pop(j)]))
        vol[nxt] = cache[(i, j)]
        store[nxt] = merged
        nxt += 1
    return [store[k] for k in sorted(store)]


def piece_mesh_deviation(tensors: MeshTensors, pieces: Sequence[np.ndarray],
                         samples: int = 400) -> float:
    """How far the pieces stand out of the surface of ``tensors``: the 90th percentile of the
    signed distance (normalised units, > 0 outside) of points sampled evenly on the pieces'
    hull surfaces (seeded, deterministic). Faces shared by adjacent pieces lie inside the
    object and count as negative."""
    import jax.numpy as jnp
    import trimesh

    from mjx_graspadmm import geometry

    rng = np.random.default_rng(0)
    pts = []
    for p in pieces:
        h = _hull(p)
        pts.append(trimesh.sample.sample_surface(
            trimesh.Trimesh(np.asarray(p), h.simplices, process=False),
            samples, seed=rng)[0])
    hit = geometry.closest_point(tensors, jnp.asarray(np.concatenate(pts), jnp.float32))
    signed = np.where(np.asarray(hit.inside), -1.0, 1.0) * np.asarray(hit.distance)
    return float(np.percentile(signed, 90))


def inflate_hull(vertices: np.ndarray, distance: float) -> np.ndarray:
    """Hull vertices moved out so every face plane moves out by at least ``distance`` (m).

    MJX rejects geom margins on meshes; inflating the collision hulls by the contact distance
    plays the margin's part: the soft contact settles ``distance`` outside the true piece, so the
    small penetration a soft contact needs stays outside the object of the CPU validation.
    Each hull vertex moves along the mean normal of its faces, scaled so that its least-aligned
    face still moves by ``distance`` (capped at 4x, for needle-sharp vertices).
    """
    pts = np.asarray(vertices, np.float64)
    if distance <= 0:
        return pts
    hull = _hull(pts)
    normals = hull.equations[:, :3]
    out = []
    for v in hull.vertices:
        faces = np.nonzero(np.any(hull.simplices == v, axis=1))[0]
        n = normals[faces].sum(0)
        n /= np.linalg.norm(n)
        cos = float(np.clip((normals[faces] @ n).min(), 0.25, 1.0))
        out.append(pts[v] + n * distance / cos)
    return np.asarray(out)


# Pieces are grown by this much (normalised units; 0.1 mm at 0.1 m) before their union, so
# pieces that only touch (shared faces, as procedural and CoACD decompositions have) fuse into
# one shell instead of leaving coincident inner sheets.
UNION_SEAM = 1e-3


def pieces_union(pieces: Sequence[np.ndarray]):
    """(vertices, faces) of the outer surface of the union of convex pieces, or None when the
    boolean union fails (manifold3d, trimesh's exact and robust boolean engine)."""
    import trimesh

    try:
        hulls = [trimesh.convex.convex_hull(inflate_hull(p, UNION_SEAM)) for p in pieces]
        u = hulls[0] if len(hulls) == 1 else trimesh.boolean.union(hulls, engine="manifold")
    except Exception:  # noqa: BLE001 - any failure keeps the mesh (recorded in info)
        return None
    if len(u.faces) == 0 or not u.is_watertight:
        return None
    return np.asarray(u.vertices, np.float64), np.asarray(u.faces, np.int64)


def coacd_pieces(vertices: np.ndarray, faces: np.ndarray, cfg: ObjectConfig) -> list[np.ndarray]:
    """Convex decomposition with CoACD (see the module docstring for its parameters)."""
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(vertices, np.float64),
                                       np.asarray(faces, np.int64)),
                            threshold=cfg.coacd_threshold, max_convex_hull=-1,
                            preprocess_mode="auto", resolution=2000,
                            max_ch_vertex=cfg.cpu_max_hull_vertices, seed=0)
    return [np.asarray(v, np.float64) for v, _ in parts]


# ---------------------------------------------------------------------------------------------
# building assets
# ---------------------------------------------------------------------------------------------


def _params(cfg: ObjectConfig) -> dict:
    return {k: getattr(cfg, k) for k in (
        "num_pieces", "gpu_max_hull_vertices", "cpu_max_hull_vertices", "max_faces",
        "grid_resolution", "max_faces_per_cell", "grid_margin", "coacd_threshold", "surface",
        "surface_tolerance")}


def cache_dir(cfg: ObjectConfig) -> Path:
    return Path(cfg.cache_dir).expanduser() if cfg.cache_dir else \
        Path("~/.cache/mjx_graspadmm").expanduser()


def _gpu_pieces(pieces: list[np.ndarray], cfg: ObjectConfig):
    P, V = cfg.num_pieces, cfg.gpu_max_hull_vertices
    merged = merge_pieces(pieces, P) if len(pieces) > P else list(pieces)
    out = np.zeros((P, V, 3))
    mask = np.zeros(P, bool)
    dev = 0.0
    for i, pc in enumerate(merged):
        hv, d = simplify_hull(pc, V)
        dev = max(dev, d)
        out[i, :len(hv)] = hv
        out[i, len(hv):] = hv[0]
        mask[i] = True
    if len(merged) < P:
        big = max(merged, key=lambda q: _hull(q).volume)
        c = big.mean(0)
        tet = c + 1e-4 * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(8)
        for i in range(len(merged), P):
            out[i, :4] = tet
            out[i, 4:] = tet[0]
    return out, mask, dev, len(merged)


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
        content_hash = _hash_arrays(v, f, *([np.asarray(p) for p in pieces] if pieces else []))
    key = hashlib.sha256(json.dumps([CACHE_VERSION, content_hash, _params(cfg)],
                                    sort_keys=True).encode()).hexdigest()
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:60]
    cpath = cache_dir(cfg) / f"{safe}-{key[:20]}.npz"
    cached = _load_cache(cpath, key, name, sources, content_hash)
    if cached is not None:
        return cached
    asset = _build(name, v, f, pieces, cfg, tuple(sources), content_hash, extra_info or {}, label)
    _save_cache(cpath, key, asset)
    return asset


def _build(name, v, f, pieces, cfg, sources, content_hash, extra_info, label) -> ObjectAsset:
    import trimesh

    lo, hi = v[np.unique(f)].min(0), v[np.unique(f)].max(0)
    center = (lo + hi) / 2
    half_diag = float(np.linalg.norm(hi - lo) / 2)
    ext = hi - lo
    if half_diag <= 0 or ext.min() <= 1e-9 * ext.max():
        raise ObjectError(f"{label}: zero volume (flat or point-like mesh, extents {ext})")
    vn = (v - center) / half_diag
    mesh = trimesh.Trimesh(vn, f, process=True)
    mesh.remove_unreferenced_vertices()
    hv = hull_vertices(mesh.vertices)
    if hv is None:
        raise ObjectError(f"{label}: zero volume (all vertices coplanar)")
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
    info = dict(extra_info)
    if pieces:
        raw = [(np.asarray(p, np.float64) - center) / half_diag for p in pieces]
        info["pieces_source"] = "input"
    else:
        raw = coacd_pieces(mesh.vertices, mesh.faces, cfg)
        info["pieces_source"] = "coacd"
    hulls = [h for h in (hull_vertices(p) for p in raw) if h is not None]
    if not hulls:
        raise ObjectError(f"{label}: no convex piece with volume")
    cpu, cdev = [], 0.0
    for h in hulls:
        s, d = simplify_hull(h, cfg.cpu_max_hull_vertices)
        cpu.append(s)
        cdev = max(cdev, d)
    gpu, mask, gdev, nmerged = _gpu_pieces(hulls, cfg)

    def tensors_of(sv, sf):
        return build_mesh_tensors(sv, sf, max_faces=cfg.max_faces,
                                  grid_resolution=cfg.grid_resolution,
                                  max_faces_per_cell=cfg.max_faces_per_cell,
                                  grid_margin=cfg.grid_margin)

    surf_v, surf_f = np.asarray(mesh.vertices), np.asarray(mesh.faces, np.int64)
    tensors, tinfo, _ = tensors_of(surf_v, surf_f)
    info["surface"] = "mesh"
    if cfg.surface != "mesh":
        dev = piece_mesh_deviation(tensors, cpu)
        info["piece_mesh_p90"] = dev
        if cfg.surface == "pieces" or dev > cfg.surface_tolerance:
            union = pieces_union(cpu)
            if union is None:
                info["surface_warning"] = "union of the pieces failed; kept the mesh"
            else:
                surf_v, surf_f = union
                tensors, tinfo, _ = tensors_of(surf_v, surf_f)
                info["surface"] = "pieces"
    info.update({"num_input_pieces": len(hulls), "num_gpu_pieces": nmerged,
                 "cpu_hull_max_deviation": cdev, "gpu_hull_max_deviation": gdev,
                 "half_diagonal_original": half_diag, **{"tensor_" + k: val for k, val in
                                                          tinfo.items()}})
    if tinfo["certified_margin"] < cfg.grid_margin:
        info["warning"] = (f"closest-point exactness certified within "
                           f"{tinfo['certified_margin']:.3f} (< grid_margin {cfg.grid_margin})")
    return ObjectAsset(name=name, sources=tuple(sources), content_hash=content_hash,
                       vertices=np.asarray(mesh.vertices),
                       faces=np.asarray(mesh.faces, np.int64), center_of_mass=com, norm_center=center, norm_scale=half_diag,
                       watertight=watertight, pieces=tuple(cpu), gpu_pieces=gpu,
                       gpu_piece_mask=mask, tensors=tensors, info=info, from_cache=False,
                       surface_vertices=surf_v if info["surface"] == "pieces" else None,
                       surface_faces=surf_f if info["surface"] == "pieces" else None)


_REQUIRED = ("key", "vertices", "faces", "center_of_mass", "norm_center", "norm_scale",
             "watertight", "pieces_flat", "pieces_offsets", "gpu_pieces", "gpu_piece_mask",
             "info")


def _save_cache(path: Path, key: str, a: ObjectAsset) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        offs = np.cumsum([0] + [len(p) for p in a.pieces])
        data = dict(key=np.asarray(key), vertices=a.vertices, faces=a.faces,
                    center_of_mass=a.center_of_mass, norm_center=a.norm_center,
                    norm_scale=np.asarray(a.norm_scale), watertight=np.asarray(a.watertight),
                    pieces_flat=np.concatenate(a.pieces), pieces_offsets=offs,
                    gpu_pieces=a.gpu_pieces, gpu_piece_mask=a.gpu_piece_mask,
                    info=np.asarray(json.dumps(a.info)), **a.tensors.to_npz_dict())
        if a.surface_vertices is not None:
            data.update(surface_vertices=a.surface_vertices, surface_faces=a.surface_faces)
        tmp = path.with_name(path.name + f".tmp{os.getpid()}")
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)
        os.replace(tmp, path)
    except OSError as exc:  # a read-only cache must not stop the pipeline
        warnings.warn(f"could not write object cache {path}: {exc}")


def _load_cache(path: Path, key, name, sources, content_hash) -> ObjectAsset | None:
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if any(k not in z.files for k in _REQUIRED) or str(z["key"]) != key:
                raise ValueError("missing keys or wrong key")
            offs = z["pieces_offsets"]
            flat = z["pieces_flat"]
            tensors = MeshTensors.from_npz_dict(z)
            a = ObjectAsset(
                name=name, sources=tuple(sources), content_hash=content_hash,
                vertices=z["vertices"], faces=z["faces"], center_of_mass=z["center_of_mass"],
                norm_center=z["norm_center"], norm_scale=float(z["norm_scale"]),
                watertight=bool(z["watertight"]),
                pieces=tuple(flat[offs[i]:offs[i + 1]] for i in range(len(offs) - 1)),
                gpu_pieces=z["gpu_pieces"], gpu_piece_mask=z["gpu_piece_mask"],
                tensors=tensors, info=json.loads(str(z["info"])), from_cache=True,
                surface_vertices=z["surface_vertices"] if "surface_vertices" in z.files else None,
                surface_faces=z["surface_faces"] if "surface_faces" in z.files else None)
        if not all(np.all(np.isfinite(np.asarray(x))) for x in
                   (a.vertices, a.gpu_pieces, tensors.triangles, tensors.corner_normals)):
            raise ValueError("non-finite values")
        return a
    except Exception as exc:
        warnings.warn(f"object cache entry {path} is corrupt ({exc}); rebuilding")
        return None


def load_object(path: str | os.PathLike, cfg: ObjectConfig | None = None,
                name: str | None = None) -> ObjectAsset:
    """Load an object from a mesh file or an object folder (see the module docstring)."""
    cfg = cfg or ObjectConfig()
    path = Path(path)
    surface, piece_paths, info_path = _find_layout(path)
    if not surface.is_file():
        raise ObjectError(f"{surface}: file not found")
    name = name or (path.stem if path.is_file() else path.name)
    sources = [surface] + list(piece_paths or []) + ([info_path] if info_path else [])
    content_hash = _hash_files(sources)
    key = hashlib.sha256(json.dumps([CACHE_VERSION, content_hash, _params(cfg)],
                                    sort_keys=True).encode()).hexdigest()
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:60]
    cached = _load_cache(cache_dir(cfg) / f"{safe}-{key[:20]}.npz", key, name,
                         [str(s) for s in sources], content_hash)
    if cached is not None:
        return cached
    v, f = read_mesh(surface)
    pieces = None
    if piece_paths:
        pieces = []
        for pp in piece_paths:
            pv, _ = read_mesh(pp)
            pieces.append(pv)
    extra = {}
    if info_path:
        try:
            extra["meshprocess"] = json.loads(info_path.read_text())
        except (OSError, ValueError) as exc:
            raise ObjectError(f"{info_path}: unreadable info file ({exc})") from exc
    return make_asset(name, v, f, pieces, cfg=cfg, sources=[str(s) for s in sources],
                      content_hash=content_hash, extra_info=extra, label=str(surface))


def resolve_objects(spec: str) -> list[Path]:
    """Object inputs from a folder of objects, a glob, or a text file listing paths."""
    p = Path(spec).expanduser()
    if p.is_file() and p.suffix.lower() == ".txt":
        lines = [ln.strip() for ln in p.read_text().splitlines()]
        return [Path(ln).expanduser() if Path(ln).is_absolute() else p.parent / ln
                for ln in lines if ln and not ln.startswith("#")]
    if p.is_file():
        return [p]
    if p.is_dir():
        try:
            _find_layout(p)
            return [p]
        except ObjectError:
            pass
        out = []
        for q in sorted(p.iterdir()):
            if q.is_dir() or q.suffix.lower() in MESH_EXTENSIONS:
                out.extend(resolve_objects(str(q)) if q.is_dir() else [q])
        return out
    hits = sorted(glob.glob(spec))
    if not hits:
        raise ObjectError(f"{spec}: no objects found")
    return [Path(h) for h in hits]


def load_objects(spec: str, cfg: ObjectConfig | None = None) -> list[ObjectAsset]:
    """``"builtin"`` → the procedural set; else :func:`resolve_objects` + :func:`load_object`."""
    if spec == "builtin":
        from .procedural import builtin_objects

        return builtin_objects(cfg)
    return [load_object(p, cfg) for p in resolve_objects(spec)]


__all__ = ["ObjectError", "ObjectAsset", "ScaledObject", "load_object", "load_objects",
           "make_asset", "read_mesh", "resolve_objects", "simplify_hull", "merge_pieces",
           "hull_vertices", "coacd_pieces"]

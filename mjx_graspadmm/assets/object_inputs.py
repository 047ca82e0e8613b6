"""Object inputs: reading surface meshes, recognising object folders, resolving object specs.

An object input (:func:`find_layout`) is

* a mesh file (OBJ, STL, PLY, OFF, GLB/GLTF, anything trimesh reads; multi-part scenes are
  merged with their node transforms); convex pieces are then computed with CoACD;
* a folder with a surface mesh plus convex pieces ``contact*.stl`` (the YCB / ContactDB layout of
  ``object_sim``: surface ``textured.obj`` or ``<folder name>.stl``, else the folder's only other
  mesh);
* the Dexonomy / MeshProcess layout: ``mesh/simplified.obj``, ``urdf/meshes/convex_piece_*.obj``,
  ``info/simplified.json`` (kept in ``info["meshprocess"]``).
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

import numpy as np

MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


class ObjectError(ValueError):
    """An object input is unusable; the message names the file and the problem."""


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


def find_layout(path: Path):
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
            find_layout(p)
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


__all__ = ["MESH_EXTENSIONS", "ObjectError", "find_layout", "read_mesh", "resolve_objects"]

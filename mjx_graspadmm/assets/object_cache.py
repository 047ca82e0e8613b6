"""The on-disk cache of preprocessed objects.

Every preprocessing result is stored as one ``.npz`` in ``ObjectConfig.cache_dir``
("" = ``~/.cache/mjx_graspadmm``), keyed by a SHA-256 of the input files' bytes (or arrays) and
every parameter that changes the result; a cache hit does no preprocessing (the asset's
``from_cache`` is True); an unreadable or inconsistent entry is rebuilt (with a warning).
"""

from __future__ import annotations

import hashlib
import io
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..config import ObjectConfig
from ..fileio import write_bytes_atomic
from .meshtensor import MeshTensors

if TYPE_CHECKING:  # annotations only: objects imports this module
    from .objects import ObjectAsset

# Part of every key: bump it when the preprocessing changes its results.
CACHE_VERSION = "objects-v4"  # v4: ``auto`` keeps the mesh where the union overflows

# The ObjectConfig fields that change a preprocessing result (hence its key).
CACHE_PARAMS = ("num_pieces", "gpu_max_hull_vertices", "cpu_max_hull_vertices", "max_faces",
                "grid_resolution", "max_faces_per_cell", "grid_margin", "coacd_threshold",
                "surface", "surface_tolerance")

# Arrays every entry holds (besides the mesh tensors, prefixed ``mt_``).
REQUIRED_KEYS = ("key", "vertices", "faces", "center_of_mass", "norm_center", "norm_scale",
                 "watertight", "pieces_flat", "pieces_offsets", "gpu_pieces", "gpu_piece_mask",
                 "info")


def cache_params(cfg: ObjectConfig) -> dict:
    return {k: getattr(cfg, k) for k in CACHE_PARAMS}


def cache_dir(cfg: ObjectConfig) -> Path:
    return Path(cfg.cache_dir).expanduser() if cfg.cache_dir else \
        Path("~/.cache/mjx_graspadmm").expanduser()


def hash_files(paths: Sequence[Path]) -> str:
    """SHA-256 of the files' names and bytes (in name order)."""
    h = hashlib.sha256()
    for q in sorted(paths, key=lambda x: x.name):
        h.update(q.name.encode())
        h.update(q.read_bytes())
    return h.hexdigest()


def hash_arrays(*arrays) -> str:
    """SHA-256 of the arrays' dtypes, shapes and bytes."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def cache_entry(cfg: ObjectConfig, name: str, content_hash: str) -> tuple[Path, str]:
    """(entry path, full key) of an object: the key hashes the cache version, the content hash
    and :data:`CACHE_PARAMS`; the file name is the sanitised name + the key's first 20 digits."""
    key = hashlib.sha256(json.dumps([CACHE_VERSION, content_hash, cache_params(cfg)],
                                    sort_keys=True).encode()).hexdigest()
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)[:60]
    return cache_dir(cfg) / f"{safe}-{key[:20]}.npz", key


def save_cache(path: Path, key: str, a: ObjectAsset) -> None:
    """Write ``a`` atomically (:func:`~mjx_graspadmm.fileio.write_bytes_atomic`); a failure
    only warns."""
    try:
        offs = np.cumsum([0] + [len(p) for p in a.pieces])
        data = dict(key=np.asarray(key), vertices=a.vertices, faces=a.faces,
                    center_of_mass=a.center_of_mass, norm_center=a.norm_center,
                    norm_scale=np.asarray(a.norm_scale), watertight=np.asarray(a.watertight),
                    pieces_flat=np.concatenate(a.pieces), pieces_offsets=offs,
                    gpu_pieces=a.gpu_pieces, gpu_piece_mask=a.gpu_piece_mask,
                    info=np.asarray(json.dumps(a.info)), **a.tensors.to_npz_dict())
        if a.surface_vertices is not None:
            data.update(surface_vertices=a.surface_vertices, surface_faces=a.surface_faces)
        buf = io.BytesIO()
        np.savez(buf, **data)
        write_bytes_atomic(path, buf.getvalue())
    except OSError as exc:  # a read-only cache must not stop the pipeline
        warnings.warn(f"could not write object cache {path}: {exc}")


def load_cache(path: Path, key: str) -> dict | None:
    """The cached :class:`ObjectAsset` fields (all but name, sources, content_hash and
    from_cache), or None when the entry is absent, or corrupt (warns; the caller rebuilds)."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if any(k not in z.files for k in REQUIRED_KEYS) or str(z["key"]) != key:
                raise ValueError("missing keys or wrong key")
            offs = z["pieces_offsets"]
            flat = z["pieces_flat"]
            tensors = MeshTensors.from_npz_dict(z)
            fields = {
                "vertices": z["vertices"], "faces": z["faces"],
                "center_of_mass": z["center_of_mass"], "norm_center": z["norm_center"],
                "norm_scale": float(z["norm_scale"]), "watertight": bool(z["watertight"]),
                "pieces": tuple(flat[offs[i]:offs[i + 1]] for i in range(len(offs) - 1)),
                "gpu_pieces": z["gpu_pieces"], "gpu_piece_mask": z["gpu_piece_mask"],
                "tensors": tensors, "info": json.loads(str(z["info"])),
                "surface_vertices": (z["surface_vertices"] if "surface_vertices" in z.files
                                     else None),
                "surface_faces": z["surface_faces"] if "surface_faces" in z.files else None}
        if not all(np.all(np.isfinite(np.asarray(x))) for x in
                   (fields["vertices"], fields["gpu_pieces"], tensors.triangles,
                    tensors.corner_normals)):
            raise ValueError("non-finite values")
        return fields
    except Exception as exc:
        warnings.warn(f"object cache entry {path} is corrupt ({exc}); rebuilding")
        return None


__all__ = ["CACHE_PARAMS", "CACHE_VERSION", "REQUIRED_KEYS", "cache_dir", "cache_entry",
           "cache_params", "hash_arrays", "hash_files", "load_cache", "save_cache"]

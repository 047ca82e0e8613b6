"""Dataset files of a run: atomic writes, names, the per-object-size ``.npz`` and the manifest.

Layout of ``<run.output>/``::

    config.yaml                     effective config
    manifest.json                   versions, hand, seed, objects with hashes and status
    grasps/<object>-<hash8>/size_<size>.npz   every attempt of one object-size, as arrays
    stats.json, stats.md            metrics (GSR, OSR, CDC, CLN, PD, Div, speed)
    checkpoint/                     orbax run state (done object-sizes, seed), for resume

Every file is written through :mod:`mjx_graspadmm.fileio`: a temporary name in the same folder,
then ``os.replace``, so a killed run leaves either the old file, the new one, or a stray
``.*.tmp-*`` file (removed at the next start) -- never a truncated file under the real name.
The ``.npz`` files hold plain arrays only (strings as fixed-width unicode): ``np.load`` needs no
``allow_pickle``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import zipfile
from pathlib import Path
from typing import Mapping

import numpy as np

from mjx_graspadmm.fileio import (  # noqa: F401 - part of the dataset API
    remove_stale_temp_files, write_bytes_atomic, write_text_atomic)

FORMAT = "mjx_graspadmm-dataset-v1"
GRASP_DIR = "grasps"


# --------------------------------------------------------------------------- atomic writes

def write_json_atomic(path, obj, hook=None) -> Path:
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False,
                                              default=_json_default) + "\n", hook)


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def save_npz_atomic(path, arrays: Mapping[str, np.ndarray], hook=None) -> Path:
    """``np.savez_compressed`` into memory, then an atomic write."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return write_bytes_atomic(path, buf.getvalue(), hook)


# --------------------------------------------------------------------------- names

_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")


def safe_name(name: str, max_len: int = 60) -> str:
    """A file-name component from any object name: only ``[A-Za-z0-9_-]`` survive (dots and
    slashes become ``_``), so ``../x`` cannot climb out of the output folder."""
    s = _UNSAFE.sub("_", str(name)).strip("_-")[:max_len]
    return s or "object"


def size_tag(size: float) -> str:
    return f"{float(size):.4f}"


def unit_relpath(object_name: str, content_hash: str, size: float) -> str:
    """Relative path of one object-size file (inside the output folder by construction)."""
    return f"{GRASP_DIR}/{safe_name(object_name)}-{content_hash[:8]}/size_{size_tag(size)}.npz"


def inside(root: str | os.PathLike, rel: str) -> Path:
    """``root / rel``, refusing anything that resolves outside ``root``."""
    root = Path(root).resolve()
    p = (root / rel).resolve()
    if p != root and root not in p.parents:
        raise ValueError(f"path {rel!r} escapes the output folder {root}")
    return p


def unit_seed(seed: int, content_hash: str, size: float) -> int:
    """The object-size's own seed: a hash of (run seed, object content hash, size), so results do
    not depend on the order of the objects or on resuming."""
    h = hashlib.sha256(f"{int(seed)}:{content_hash}:{size_tag(size)}".encode()).digest()
    return int.from_bytes(h[:4], "little") & 0x7FFFFFFF


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# --------------------------------------------------------------------------- reading back

def load_unit(path: str | os.PathLike) -> dict:
    """All arrays of one object-size file as a dict (numpy; 0-d arrays as Python scalars)."""
    with np.load(path, allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    for k, v in list(out.items()):
        if v.ndim == 0:
            out[k] = v.item()
    return out


def unit_pieces(unit: Mapping[str, np.ndarray]) -> list[np.ndarray]:
    """The object's convex pieces stored in an object-size file: (n_i, 3) float64 vertices each,
    split from ``object_piece_vertices`` by ``object_piece_sizes``."""
    sizes = np.asarray(unit["object_piece_sizes"])
    verts = np.asarray(unit["object_piece_vertices"], np.float64)
    return np.split(verts, np.cumsum(sizes)[:-1])


def verify_unit(path: str | os.PathLike, unit_key: str) -> bool:
    """True when ``path`` is a complete, readable object-size file for ``unit_key``."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["unit_key"]) != unit_key or str(z["format"]) != FORMAT:
                return False
            for k in z.files:  # CRC check of every member
                z[k]
        return True
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError):
        return False


def find_units(run_dir: str | os.PathLike) -> list[Path]:
    return sorted((Path(run_dir) / GRASP_DIR).glob("*/size_*.npz"))


def read_manifest(run_dir: str | os.PathLike) -> dict | None:
    p = Path(run_dir) / "manifest.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except ValueError:
        return None

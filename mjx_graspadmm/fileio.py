"""Atomic file writes (the one way this package writes a file in place) and YAML reads.

A file is written to a temporary name in the same folder (``.<name>.tmp-<pid>``), flushed and
fsynced, then moved into place with ``os.replace``, so a killed process leaves either the old
file, the new one, or a stray temp file matching :data:`TEMP_GLOB` (removed by
:func:`remove_stale_temp_files` at the next run's start) -- never a truncated file under the
real name.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

TEMP_GLOB = ".*.tmp-*"  # every temp file of write_bytes_atomic matches this


def temp_name(path: Path) -> Path:
    """The temp file :func:`write_bytes_atomic` writes before renaming it to ``path``."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def write_bytes_atomic(path: str | os.PathLike, data: bytes, hook=None) -> Path:
    """Write ``data`` to ``path`` via a temp file in the same folder + fsync + ``os.replace``.
    ``hook(name)`` (tests) is called between writing the temp file and renaming it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        if hook is not None:
            hook("before_replace")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # nothing partial is left (a SIGKILL leaves it: see resume)
        raise
    return path


def write_text_atomic(path, text: str, hook=None) -> Path:
    return write_bytes_atomic(path, text.encode(), hook)


def remove_stale_temp_files(root: str | os.PathLike) -> int:
    """Delete ``.*.tmp-*`` files left by a killed run below ``root``; returns how many."""
    n = 0
    root = Path(root)
    if not root.is_dir():
        return 0
    for p in root.rglob(TEMP_GLOB):
        if p.is_file():
            p.unlink(missing_ok=True)
            n += 1
    return n


def read_yaml(path: str | os.PathLike, error: type[Exception], label: str) -> Any:
    """The parsed YAML file at ``path``; a missing file or invalid YAML raises ``error`` with a
    message that starts with ``label`` and the path (configs, hand specs, templates)."""
    p = Path(path)
    if not p.is_file():
        raise error(f"{label} {p}: file not found")
    try:
        return yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise error(f"{label} {p}: invalid YAML ({exc})") from exc

"""Recorded digests of the built-in demo's outputs: refactors must leave them bit-identical.

``tests/data/golden.json`` holds, per check, the SHA-256 of every output array (dtype, shape and
bytes) and the environment it was recorded in (jax, jaxlib, numpy, mujoco, CPU model and
instruction-set flags). XLA compiles for the host's instruction set, so float results are
bit-identical only in the same environment: there the check is exact; elsewhere it skips and
says what differs. Re-record (after a change meant to alter the outputs, and said so in its
commit) with ``MJX_GRASPADMM_RECORD_GOLDEN=1 python -m pytest tests/test_pipeline.py
tests/test_admm.py -k digest``.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "data" / "golden.json"
RECORD = os.environ.get("MJX_GRASPADMM_RECORD_GOLDEN") == "1"


def environment() -> dict:
    """What float bit-identity depends on: library versions and the CPU's instruction set."""
    import jax
    import jaxlib
    import mujoco
    model, flags = platform.processor(), ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and model in ("", platform.processor()):
                model = line.split(":", 1)[1].strip()
            if line.startswith("flags"):
                flags = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"jax": jax.__version__, "jaxlib": jaxlib.__version__, "numpy": np.__version__,
            "mujoco": mujoco.__version__, "cpu": model,
            "cpu_flags_sha256": hashlib.sha256(" ".join(sorted(flags.split())).encode())
            .hexdigest()[:16]}


def array_digests(arrays: dict) -> dict:
    """``{name: sha256(dtype | shape | bytes)}`` of every array (strings and lists too)."""
    out = {}
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        h = hashlib.sha256(f"{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes() if a.dtype != object else repr(a.tolist()).encode())
        out[name] = h.hexdigest()
    return out


def check(name: str, arrays: dict) -> None:
    """Assert that ``arrays`` hash to the digests recorded under ``name`` (exact), or record
    them when MJX_GRASPADMM_RECORD_GOLDEN=1; skip in an environment other than the recorded."""
    digests = array_digests(arrays)
    book = json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}
    if RECORD:
        book[name] = {"environment": environment(), "digests": digests}
        GOLDEN.write_text(json.dumps(book, indent=1, sort_keys=True) + "\n")
        return
    assert name in book, f"no digest recorded for {name!r} in {GOLDEN}"
    env, here = book[name]["environment"], environment()
    if env != here:
        differ = {k: (env.get(k), here.get(k)) for k in env if env.get(k) != here.get(k)}
        pytest.skip(f"golden digests of {name!r} were recorded elsewhere: {differ}")
    want = book[name]["digests"]
    changed = sorted(k for k in set(want) | set(digests) if want.get(k) != digests.get(k))
    assert not changed, f"{name}: {len(changed)} of {len(want)} outputs changed: {changed}"

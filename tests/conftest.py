"""Shared test fixtures.

Real reference data lives in ``../shared/data`` beside the repository (never copied into it);
tests that need it use the ``shared_data`` fixture and skip cleanly when it is absent.
JAX's persistent compilation cache is on for the whole suite: compiles dominate its run time.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("MJX_GRASPADMM_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_compilation_cache_dir", str(REPO_ROOT / ".cache" / "jax"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ``../shared/data``; skips the test when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"reference data not found at {SHARED_DATA}")
    return SHARED_DATA


def pose_models(q, *pairs) -> None:
    """Set ``qpos = q`` on every ``(MjModel, MjData)`` pair and run forward kinematics, so two
    models of one hand can be compared frame by frame."""
    import mujoco

    for m, d in pairs:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)

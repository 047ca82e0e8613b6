"""Pictures: convergence plots from the stored traces and offscreen grasp images."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import REPO_ROOT
from tests.test_pipeline import reference_run


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    return reference_run(tmp_path_factory)


def test_render_writes_plot_and_grasp_images(ref, tmp_path):
    import matplotlib.image
    out = tmp_path / "pics"
    env = dict(os.environ)
    env.pop("MUJOCO_GL", None)  # the module picks egl (GPU) or osmesa (CPU)
    env.pop("PYOPENGL_PLATFORM", None)
    r = subprocess.run([sys.executable, "-m", "mjx_graspadmm.render", str(ref), "--max", "2",
                        "--out", str(out), "--size", "160"], cwd=REPO_ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    # The convergence plot needs no OpenGL: 3 panels drawn from the (2, 8) traces.
    plot = matplotlib.image.imread(out / "convergence.png")
    assert plot.shape[0] > 200 and plot.shape[1] > 600 and plot[..., :3].std() > 0.05
    images = sorted((out / "grasps").rglob("*.png")) if (out / "grasps").exists() else []
    if not images:
        assert "offscreen rendering unavailable" in r.stderr, r.stderr[-2000:]
        pytest.skip(f"grasp images: no OpenGL here ({r.stderr.strip().splitlines()[-1]}); "
                    "install libosmesa6")
    assert len(images) == 8  # 2 per object-size, 4 object-sizes
    img = matplotlib.image.imread(images[0])
    assert img.shape[:2] == (160, 160)
    # Hand (tan) and object (blue) both visible: several distinct colours, not a blank frame.
    px = (img[..., :3] * 255).astype(int).reshape(-1, 3)
    assert len(np.unique(px // 32, axis=0)) >= 5
    tan = (px[:, 0] > px[:, 2] + 40).mean()
    blue = (px[:, 2] > px[:, 0] + 40).mean()
    assert tan > 0.005 and blue > 0.005, (tan, blue)

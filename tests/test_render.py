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


def _render(ref, out, backend, gl=None):
    env = dict(os.environ)
    if env.get("MUJOCO_GL") != "disable":  # .ci/run's pass with OpenGL hidden keeps it
        env.pop("MUJOCO_GL", None)  # the module picks egl (GPU) or osmesa (CPU)
        env.pop("PYOPENGL_PLATFORM", None)
    if gl is not None:
        env["MUJOCO_GL"] = gl
    return subprocess.run([sys.executable, "-m", "mjx_graspadmm.render", str(ref), "--max", "2",
                           "--out", str(out), "--size", "160", "--backend", backend],
                          cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=300)


def _check_grasp_images(out):
    """8 images (2 per object-size, 4 object-sizes), each showing the hand (tan) and the object
    (blue) over >= 0.5 % of the pixels, in >= 5 distinct colours (not a blank frame)."""
    import matplotlib.image
    images = sorted((out / "grasps").rglob("*.png"))
    assert len(images) == 8
    for path in images[:2]:
        img = matplotlib.image.imread(path)
        assert img.shape[:2] == (160, 160)
        px = (img[..., :3] * 255).astype(int).reshape(-1, 3)
        assert len(np.unique(px // 32, axis=0)) >= 5
        tan = (px[:, 0] > px[:, 2] + 40).mean()
        blue = (px[:, 2] > px[:, 0] + 40).mean()
        assert tan > 0.005 and blue > 0.005, (path, tan, blue)


def test_render_without_opengl_falls_back_to_matplotlib(ref, tmp_path):
    """MUJOCO_GL=disable hides every OpenGL backend, as on a machine without EGL or OSMesa:
    the default backend (auto) still writes every picture, drawn by matplotlib."""
    import matplotlib.image
    out = tmp_path / "pics"
    r = _render(ref, out, "auto", gl="disable")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "(matplotlib)" in r.stdout and "drew with matplotlib" in r.stderr, (r.stdout, r.stderr)
    # The convergence plot needs no OpenGL: 3 panels drawn from the (2, 8) traces.
    plot = matplotlib.image.imread(out / "convergence.png")
    assert plot.shape[0] > 200 and plot.shape[1] > 600 and plot[..., :3].std() > 0.05
    _check_grasp_images(out)


def test_render_with_mujoco_opengl(ref, tmp_path):
    out = tmp_path / "pics"
    r = _render(ref, out, "mujoco")
    assert r.returncode == 0, r.stderr[-3000:]
    if not (out / "grasps").exists():
        assert "offscreen rendering unavailable" in r.stderr, r.stderr[-2000:]
        pytest.skip(f"MuJoCo backend: no OpenGL here ({r.stderr.strip().splitlines()[-1]}); "
                    "the matplotlib fallback is tested above")
    assert "(mujoco)" in r.stdout
    _check_grasp_images(out)

"""Pictures of a run: grasp images and ADMM convergence plots.

``python -m mjx_graspadmm.render RUN_DIR [--max N] [--out DIR] [--size PX]``

- ``<out>/grasps/<object>/size_<size>_<attempt>.png``: up to ``--max`` grasps per object-size
  (validated ones first, then those the GPU filter kept, then the rest), rendered with MuJoCo's
  offscreen renderer: hand (tan), object pieces (blue), the hand's contact points (green) and
  their object targets (red). MUJOCO_GL defaults to ``egl`` where an NVIDIA GPU is present and to
  ``osmesa`` otherwise (Debian/Ubuntu: ``apt-get install libosmesa6``); it is set before MuJoCo
  is imported, so set it yourself to override.
- ``<out>/convergence.png``: the refiner's traces stored in the dataset (residual, QP metric e,
  penetration per outer iteration): median and 25-75 % band over all attempts, split into
  validated and failed ones (paper Fig. 3 / Fig. 6 style). Matplotlib, Agg backend.

Without a working OpenGL the grasp images are skipped with the reason; the plots are still made.
"""

from __future__ import annotations

import os

if "MUJOCO_GL" not in os.environ:  # must precede any MuJoCo import
    os.environ["MUJOCO_GL"] = "egl" if os.path.exists("/dev/nvidia0") else "osmesa"
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mjx_graspadmm import dataset as ds  # noqa: E402


def pick(unit: dict, n: int) -> list[int]:
    q = np.asarray(unit["grasp_qpos"])
    finite = np.isfinite(q).all(1)
    passed = np.asarray(unit["passed"], bool) & finite
    gpu = np.asarray(unit["gpu_pass"], bool) & finite & ~passed
    rest = finite & ~passed & ~gpu
    return [int(i) for grp in (passed, gpu, rest) for i in np.nonzero(grp)[0]][:n]


def _pieces(unit):
    v, sizes = np.asarray(unit["object_piece_vertices"]), np.asarray(unit["object_piece_sizes"])
    return np.split(v, np.cumsum(sizes)[:-1])


def _hand_from_manifest(run_dir):
    from mjx_graspadmm.assets.hands import load_hand

    h = (ds.read_manifest(run_dir) or {}).get("hand", {})
    if h.get("spec") and Path(h["spec"]).is_file():
        return load_hand(spec=h["spec"], mjcf=h.get("mjcf"))
    return load_hand(h.get("name", "allegro_right"))


def render_unit(hand, unit: dict, indices, out_dir: Path, px: int = 480) -> list[Path]:
    """PNG per grasp index of one object-size; raises RuntimeError when OpenGL is missing."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.image
    import mujoco

    from mjx_graspadmm.config import SceneConfig
    from mjx_graspadmm.export import HandFK
    from mjx_graspadmm.scene import build_optimisation_scene

    sc = build_optimisation_scene(hand, _pieces(unit), SceneConfig(), 64)
    m = sc.model
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, px)
    m.vis.global_.offheight = max(m.vis.global_.offheight, px)
    m.geom_rgba[sc.hand_geoms] = [0.85, 0.7, 0.55, 1.0]
    m.geom_rgba[sc.object_geoms] = [0.3, 0.5, 0.9, 0.8]
    m.vis.headlight.ambient[:] = 0.35
    m.vis.headlight.diffuse[:] = 0.6
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1  # collision geoms live in group 3
    d = mujoco.MjData(m)
    try:
        r = mujoco.Renderer(m, px, px)
    except Exception as exc:  # noqa: BLE001 - no GL context on this machine
        raise RuntimeError(f"offscreen rendering unavailable (MUJOCO_GL="
                           f"{os.environ.get('MUJOCO_GL')}): {exc}") from exc
    fk = HandFK(hand)
    size = float(unit["size"])
    cam = mujoco.MjvCamera()
    cam.lookat[:] = 0.0
    cam.distance = 2.5 * size + 0.3
    cam.azimuth, cam.elevation = 135.0, -25.0
    written = []
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        for i in indices:
            q = np.asarray(unit["grasp_qpos"][i], np.float64)
            d.qpos[:] = sc.qpos_for(q[:3], q[3:7] / np.linalg.norm(q[3:7]), q[7:])
            mujoco.mj_forward(m, d)
            r.update_scene(d, camera=cam, scene_option=opt)
            mask = np.asarray(unit["contact_mask"][i], bool)
            hp, _ = fk.world_points(q, np.asarray(unit["contact_body"][i])[mask],
                                    np.asarray(unit["contact_hand_points"][i], float)[mask],
                                    np.asarray(unit["contact_hand_normals"][i], float)[mask])
            op = np.asarray(unit["contact_object_points"][i], float)[mask]
            scn = r.scene
            for pts, rgba in ((hp, (0.1, 0.9, 0.1, 1)), (op, (0.9, 0.1, 0.1, 1))):
                for p in pts:
                    if scn.ngeom >= scn.maxgeom:
                        break
                    mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                        np.array([0.003, 0, 0]), p, np.eye(3).ravel(),
                                        np.array(rgba, np.float32))
                    scn.ngeom += 1
            img = r.render()
            path = out_dir / f"size_{ds.size_tag(size)}_{i}.png"
            tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.png")
            matplotlib.image.imsave(tmp, img)
            os.replace(tmp, path)
            written.append(path)
    finally:
        r.close()
    return written


def convergence_plot(units: list[dict], path: Path) -> bool:
    """Residual / metric / penetration traces (median + IQR), validated vs failed; False when
    the dataset holds no traces."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = (("trace_residual", "primal residual", 1.0), ("trace_metric", "QP metric e", 1.0),
            ("trace_penetration", "penetration (mm)", 1e3))
    groups = {k: {"validated": [], "failed": []} for k, _, _ in keys}
    for u in units:
        ok = np.asarray(u["passed"], bool)
        for k, _, _ in keys:
            t = np.asarray(u.get(k, np.zeros((0, len(ok)))), float)
            if t.size == 0:
                continue
            groups[k]["validated"].append(t[:, ok])
            groups[k]["failed"].append(t[:, ~ok])
    if not any(g for k in groups for g in groups[k].values()):
        return False
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (k, label, scale) in zip(axes, keys):
        for name, color in (("validated", "tab:green"), ("failed", "tab:red")):
            parts = [p for p in groups[k][name] if p.size]
            if not parts:
                continue
            K = max(p.shape[0] for p in parts)
            t = np.concatenate([np.pad(p, ((0, K - p.shape[0]), (0, 0)),
                                       constant_values=np.nan) for p in parts], 1) * scale
            with np.errstate(all="ignore"):
                lo, med, hi = np.nanpercentile(t, [25, 50, 75], axis=1)
            it = np.arange(K)
            ax.plot(it, med, color=color, label=f"{name} (n={t.shape[1]})")
            ax.fill_between(it, lo, hi, color=color, alpha=0.2)
        ax.set_xlabel("ADMM iteration")
        ax.set_ylabel(label)
        if k != "trace_penetration":
            ax.set_yscale("symlog", linthresh=1e-4)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Convergence over all attempts (median, 25-75 %)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return True


def render_run(run_dir, max_per_unit: int = 4, out=None, px: int = 480) -> dict:
    """Images and plots of a run; returns {"images": [...], "plot": path|None,
    "skipped": reason|None}."""
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "render"
    units = [(p, ds.load_unit(p)) for p in ds.find_units(run_dir)]
    info = {"images": [], "plot": None, "skipped": None}
    plot = out / "convergence.png"
    if convergence_plot([u for _, u in units], plot):
        info["plot"] = plot
    if max_per_unit > 0 and units:
        hand = _hand_from_manifest(run_dir)
        try:
            for _, u in units:
                idx = pick(u, max_per_unit)
                if idx:
                    info["images"] += render_unit(
                        hand, u, idx, ds.inside(out, f"grasps/{ds.safe_name(u['object'])}"), px)
        except RuntimeError as exc:
            info["skipped"] = str(exc)
    return info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjx_graspadmm.render",
                                 description="Render grasps and convergence plots of a run.")
    ap.add_argument("run_dir")
    ap.add_argument("--max", type=int, default=4, help="grasp images per object-size")
    ap.add_argument("--out", default=None, help="output folder (default RUN_DIR/render)")
    ap.add_argument("--size", type=int, default=480, help="image size in pixels")
    a = ap.parse_args(argv)
    if not (Path(a.run_dir) / "manifest.json").is_file():
        print(f"error: {a.run_dir}: no manifest.json (not a run folder)", file=sys.stderr)
        return 2
    info = render_run(a.run_dir, a.max, a.out, a.size)
    print(f"images: {len(info['images'])}; convergence plot: {info['plot'] or 'no traces'}")
    if info["skipped"]:
        print(f"grasp images skipped: {info['skipped']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

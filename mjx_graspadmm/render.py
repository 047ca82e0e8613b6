"""Pictures of a run: grasp images and ADMM convergence plots.

``python -m mjx_graspadmm.render RUN_DIR [--max N] [--out DIR] [--size PX]``

- ``<out>/grasps/<object>/size_<size>_<attempt>.png``: up to ``--max`` grasps per object-size
  (validated ones first, then those the GPU filter kept, then the rest), rendered with MuJoCo's
  offscreen renderer: hand (tan), object pieces (blue), the hand's contact points (green) and
  their object targets (red). ``--backend`` (``run.render_backend`` in a run): ``mujoco``
  renders with MuJoCo's offscreen OpenGL renderer (MUJOCO_GL defaults to ``egl`` where an NVIDIA
  GPU is present and to ``osmesa`` otherwise, set before MuJoCo is imported, so set it yourself
  to override); ``matplotlib`` draws the same collision geometry as a depth-sorted 3D polygon
  collection in pure Python (no OpenGL, slower, painter's-algorithm occlusion); ``auto`` (default)
  tries MuJoCo and falls back to matplotlib when no GL context can be made.
- ``<out>/convergence.png``: the refiner's traces stored in the dataset (residual, QP metric e,
  penetration per outer iteration): median and 25-75 % band over all attempts, split into
  validated and failed ones (paper Fig. 3 / Fig. 6 style). Matplotlib, Agg backend.

With ``--backend mujoco`` and no working OpenGL the grasp images are skipped with the reason;
the plots are still made. :func:`render_hand_pose` draws a hand alone at a joint pose with the
matplotlib renderer (the template pictures of scenes/templates/).
"""

from __future__ import annotations

import os

if "MUJOCO_GL" not in os.environ:  # must precede any MuJoCo import
    os.environ["MUJOCO_GL"] = "egl" if os.path.exists("/dev/nvidia0") else "osmesa"
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import argparse  # noqa: E402
import io  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from mjx_graspadmm import dataset as ds  # noqa: E402
from mjx_graspadmm.config import RENDER_BACKENDS  # noqa: E402
from mjx_graspadmm.fileio import write_bytes_atomic  # noqa: E402


def pick(unit: dict, n: int) -> list[int]:
    q = np.asarray(unit["grasp_qpos"])
    finite = np.isfinite(q).all(1)
    passed = np.asarray(unit["passed"], bool) & finite
    gpu = np.asarray(unit["gpu_pass"], bool) & finite & ~passed
    rest = finite & ~passed & ~gpu
    return [int(i) for grp in (passed, gpu, rest) for i in np.nonzero(grp)[0]][:n]


def _hand_from_manifest(run_dir):
    from mjx_graspadmm.assets.hands import load_hand

    h = (ds.read_manifest(run_dir) or {}).get("hand", {})
    if h.get("spec") and Path(h["spec"]).is_file():
        return load_hand(spec=h["spec"], mjcf=h.get("mjcf"))
    return load_hand(h.get("name", "allegro_right"))


HAND_RGBA = (0.85, 0.7, 0.55, 1.0)
OBJECT_RGBA = (0.3, 0.5, 0.9, 0.8)
HAND_POINT_RGBA = (0.1, 0.9, 0.1, 1.0)
# ``hand check``: one colour per spec group (fingers, palm), cycled.
GROUP_RGBA = ((0.85, 0.35, 0.2, 1.0), (0.95, 0.7, 0.15, 1.0), (0.45, 0.7, 0.25, 1.0),
              (0.3, 0.6, 0.9, 1.0), (0.6, 0.35, 0.75, 1.0), (0.6, 0.6, 0.6, 1.0))
TARGET_RGBA = (0.9, 0.1, 0.1, 1.0)


class _GraspFrames:
    """The optimisation scene of one object-size, posed at each stored grasp."""

    def __init__(self, hand, unit: dict):
        import mujoco

        from mjx_graspadmm.config import SceneConfig
        from mjx_graspadmm.export import HandFK
        from mjx_graspadmm.scene import build_optimisation_scene

        self.unit = unit
        self.scene = build_optimisation_scene(hand, ds.unit_pieces(unit), SceneConfig(), 64)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self.fk = HandFK(hand)
        self.size = float(unit["size"])

    def pose(self, i: int):
        """Set the scene to grasp ``i``; returns (hand contact points, object targets), (k, 3)."""
        import mujoco

        u = self.unit
        q = np.asarray(u["grasp_qpos"][i], np.float64)
        self.data.qpos[:] = self.scene.qpos_for(q[:3], q[3:7] / np.linalg.norm(q[3:7]), q[7:])
        mujoco.mj_forward(self.model, self.data)
        mask = np.asarray(u["contact_mask"][i], bool)
        hp, _ = self.fk.world_points(q, np.asarray(u["contact_body"][i])[mask],
                                     np.asarray(u["contact_hand_points"][i], float)[mask],
                                     np.asarray(u["contact_hand_normals"][i], float)[mask])
        return hp, np.asarray(u["contact_object_points"][i], float)[mask]

    def path(self, out_dir: Path, i: int) -> Path:
        return out_dir / f"size_{ds.size_tag(self.size)}_{i}.png"


def _save_png(img: np.ndarray, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.image

    buf = io.BytesIO()
    matplotlib.image.imsave(buf, img, format="png")
    write_bytes_atomic(path, buf.getvalue())


def render_unit_mujoco(hand, unit: dict, indices, out_dir: Path, px: int = 480) -> list[Path]:
    """MuJoCo offscreen renderer; raises RuntimeError when no OpenGL backend works."""
    import mujoco

    fr = _GraspFrames(hand, unit)
    m, sc = fr.model, fr.scene
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, px)
    m.vis.global_.offheight = max(m.vis.global_.offheight, px)
    m.geom_rgba[sc.hand_geoms] = HAND_RGBA
    m.geom_rgba[sc.object_geoms] = OBJECT_RGBA
    m.vis.headlight.ambient[:] = 0.35
    m.vis.headlight.diffuse[:] = 0.6
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 1  # collision geoms live in group 3
    try:
        r = mujoco.Renderer(m, px, px)
    except Exception as exc:  # noqa: BLE001 - no GL context on this machine
        raise RuntimeError(f"offscreen rendering unavailable (MUJOCO_GL="
                           f"{os.environ.get('MUJOCO_GL')}): {exc}") from exc
    cam = mujoco.MjvCamera()
    cam.lookat[:] = 0.0
    cam.distance = 2.5 * fr.size + 0.3
    cam.azimuth, cam.elevation = 135.0, -25.0
    written = []
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        for i in indices:
            hp, op = fr.pose(i)
            r.update_scene(fr.data, camera=cam, scene_option=opt)
            scn = r.scene
            for pts, rgba in ((hp, HAND_POINT_RGBA), (op, TARGET_RGBA)):
                for p in pts:
                    if scn.ngeom >= scn.maxgeom:
                        break
                    mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                        np.array([0.003, 0, 0]), p, np.eye(3).ravel(),
                                        np.array(rgba, np.float32))
                    scn.ngeom += 1
            path = fr.path(out_dir, i)
            _save_png(r.render(), path)
            written.append(path)
    finally:
        r.close()
    return written


def _geom_mesh(model, g: int):
    """Local-frame triangle mesh (vertices (V, 3), faces (F, 3)) of geom ``g``."""
    import mujoco
    import trimesh

    t, size = int(model.geom_type[g]), np.asarray(model.geom_size[g], float)
    G = mujoco.mjtGeom
    if t == G.mjGEOM_MESH:
        k = int(model.geom_dataid[g])
        v0, nv = int(model.mesh_vertadr[k]), int(model.mesh_vertnum[k])
        f0, nf = int(model.mesh_faceadr[k]), int(model.mesh_facenum[k])
        return np.asarray(model.mesh_vert[v0:v0 + nv], float), np.asarray(
            model.mesh_face[f0:f0 + nf], int)
    if t == G.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif t == G.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    elif t == G.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=16)
    elif t == G.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif t == G.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.vertices *= size
    else:  # planes, height fields: not part of a hand or an object here
        return np.zeros((0, 3)), np.zeros((0, 3), int)
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)


def _subdivided(v: np.ndarray, f: np.ndarray, max_edge: float):
    import trimesh

    if not len(f):
        return v, f
    return trimesh.remesh.subdivide_to_size(v, f, max_edge=max_edge, max_iter=6)


def _shaded_triangles(data, geoms, local, light):
    """World triangles of the posed ``geoms`` ((geom, rgba) pairs; local meshes in ``local``)
    and their Lambert-shaded colours: two lists of (F, 3, 3) and (F, 4) arrays."""
    tris, colours = [], []
    for g, rgba in geoms:
        v, f = local[g]
        if not len(f):
            continue
        tris.append((v @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])[f])
        colours.append(_shade(tris[-1], rgba, light))
    return tris, colours


def _shade(tri: np.ndarray, rgba, light) -> np.ndarray:
    """Lambert-shaded colours (F, 4) of triangles (F, 3, 3)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    c = np.tile(np.asarray(rgba, float), (len(tri), 1))
    c[:, :3] *= (0.35 + 0.65 * np.abs(n @ light))[:, None]
    return c


def _light(azim: float, elev: float) -> np.ndarray:
    """Unit light direction for a matplotlib view: from the viewer, a little from above."""
    a, e = np.radians(azim), np.radians(elev)
    to_viewer = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    light = to_viewer + np.array([0.0, 0.0, 0.5])
    return light / np.linalg.norm(light)


def _matplotlib_image(tris, colours, point_sets, centre, half, px, azim, elev) -> np.ndarray:
    """RGB image (px, px, 3) of triangles ((F, 3, 3) arrays, (F, 4) colours) drawn as one
    depth-sorted ``Poly3DCollection`` in the cube ``centre`` +- ``half``, and (points, rgba)
    sets on top."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(px / 100, px / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1), projection="3d")
    ax.computed_zorder = False  # contact points stay on top of the (one) mesh collection
    ax.add_collection3d(Poly3DCollection(np.concatenate(tris), facecolors=np.concatenate(
        colours), edgecolors="none", linewidths=0))
    for pts, rgba in point_sets:
        if len(pts):
            ax.scatter(*np.asarray(pts).T, color=rgba[:3], s=12, depthshade=False, zorder=10)
    for k, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
        set_lim(centre[k] - half, centre[k] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


def render_unit_matplotlib(hand, unit: dict, indices, out_dir: Path, px: int = 480) -> list[Path]:
    """Pure-Python fallback (no OpenGL): the hand's and the object's collision geometry as one
    depth-sorted, Lambert-shaded ``Poly3DCollection``, same colours and viewpoint as the MuJoCo
    renderer, contact points drawn on top."""
    fr = _GraspFrames(hand, unit)
    m, sc = fr.model, fr.scene
    geoms = [(int(g), HAND_RGBA) for g in sc.hand_geoms] + [
        (int(g), OBJECT_RGBA) for g in sc.object_geoms]
    # Large faces (box sides, hull facets) are split so the per-triangle depth sort of the
    # painter's algorithm orders them correctly against the small finger triangles.
    local = {g: _subdivided(*_geom_mesh(m, g), fr.size / 8) for g, _ in geoms}
    azim, elev = 135.0, 25.0  # MuJoCo camera azimuth 135, elevation -25 (looking down)
    light = _light(azim, elev)
    half = 1.25 * fr.size / 2 + 0.09
    written = []
    out_dir.mkdir(parents=True, exist_ok=True)
    for i in indices:
        hp, op = fr.pose(i)
        tris, colours = _shaded_triangles(fr.data, geoms, local, light)
        img = _matplotlib_image(tris, colours, ((hp, HAND_POINT_RGBA), (op, TARGET_RGBA)),
                                np.zeros(3), half, px, azim, elev)
        path = fr.path(out_dir, i)
        _save_png(img, path)
        written.append(path)
    return written


def render_hand_pose(hand, joints, path: Path, points=(), px: int = 320, object_mesh=None,
                     view: tuple[float, float] = (-65.0, 20.0), by_group: bool = False) -> Path:
    """PNG of ``hand`` alone (fixed base, MJCF root pose) at ``joints`` (spec order), drawn
    with matplotlib (no OpenGL): its collision geometry, ``points`` ((k, 3) world) in green and
    an optional object (``object_mesh`` = world vertices (V, 3), faces (F, 3)) in blue; ``view``
    = (azimuth, elevation) in degrees; ``by_group``: each spec group in its own colour
    (``hand check``). Draws the template pictures of scenes/templates/design_shadow.py."""
    import mujoco

    from mjx_graspadmm.assets.geom_primitives import is_collision_geom

    model = hand.model()
    data = mujoco.MjData(model)
    hand.pose(model, data, joints)
    groups = list(hand.groups)

    def rgba(g):
        grp = hand.group_of_body(model.body(model.geom_bodyid[g]).name)
        return GROUP_RGBA[groups.index(grp) % len(GROUP_RGBA)] if by_group and grp else HAND_RGBA

    geoms = [(g, rgba(g)) for g in range(model.ngeom) if is_collision_geom(model, g)]
    local = {g: _subdivided(*_geom_mesh(model, g), 0.01) for g, _ in geoms}
    light = _light(*view)
    tris, colours = _shaded_triangles(data, geoms, local, light)
    if object_mesh is not None:
        v, f = _subdivided(*object_mesh, 0.01)
        tris.append(v[f])
        colours.append(_shade(tris[-1], OBJECT_RGBA, light))
    lo = np.concatenate(tris).reshape(-1, 3).min(0)
    hi = np.concatenate(tris).reshape(-1, 3).max(0)
    img = _matplotlib_image(tris, colours, ((np.asarray(points).reshape(-1, 3),
                            HAND_POINT_RGBA),), (lo + hi) / 2, 0.55 * (hi - lo).max(), px, *view)
    _save_png(img, Path(path))
    return Path(path)


def render_unit(hand, unit: dict, indices, out_dir: Path, px: int = 480,
                backend: str = "mujoco") -> list[Path]:
    """PNG per grasp index of one object-size with ``backend`` ("mujoco" raises RuntimeError
    when OpenGL is missing; "matplotlib" always works)."""
    if backend == "matplotlib":
        return render_unit_matplotlib(hand, unit, indices, out_dir, px)
    if backend == "mujoco":
        return render_unit_mujoco(hand, unit, indices, out_dir, px)
    raise ValueError(f"render backend {backend!r}: expected mujoco or matplotlib")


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
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())
    return True


def render_run(run_dir, max_per_unit: int = 4, out=None, px: int = 480,
               backend: str = "auto") -> dict:
    """Images and plots of a run; returns {"images": [...], "plot": path|None,
    "backend": the one that drew the images|None, "skipped": reason|None}.

    ``backend``: "mujoco" (OpenGL; no GL = images skipped with the reason), "matplotlib"
    (pure Python) or "auto" (MuJoCo, falling back to matplotlib when no GL context can be made;
    the reason is kept in ``fallback``)."""
    if backend not in RENDER_BACKENDS:
        raise ValueError(f"render backend {backend!r}: expected one of {RENDER_BACKENDS}")
    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "render"
    units = [(p, ds.load_unit(p)) for p in ds.find_units(run_dir)]
    info = {"images": [], "plot": None, "backend": None, "skipped": None, "fallback": None}
    plot = out / "convergence.png"
    if convergence_plot([u for _, u in units], plot):
        info["plot"] = plot
    if max_per_unit > 0 and units:
        hand = _hand_from_manifest(run_dir)
        chosen = "mujoco" if backend == "auto" else backend
        try:
            for _, u in units:
                idx = pick(u, max_per_unit)
                if not idx:
                    continue
                where = ds.inside(out, f"grasps/{ds.safe_name(u['object'])}")
                try:
                    info["images"] += render_unit(hand, u, idx, where, px, chosen)
                except RuntimeError as exc:
                    if backend != "auto" or chosen != "mujoco":
                        raise
                    info["fallback"], chosen = str(exc), "matplotlib"
                    info["images"] += render_unit(hand, u, idx, where, px, chosen)
                info["backend"] = chosen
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
    ap.add_argument("--backend", choices=RENDER_BACKENDS, default="auto",
                    help="grasp images: MuJoCo's OpenGL renderer, the matplotlib fallback, or "
                         "auto (MuJoCo, else matplotlib)")
    a = ap.parse_args(argv)
    if not (Path(a.run_dir) / "manifest.json").is_file():
        print(f"error: {a.run_dir}: no manifest.json (not a run folder)", file=sys.stderr)
        return 2
    info = render_run(a.run_dir, a.max, a.out, a.size, a.backend)
    print(f"images: {len(info['images'])} ({info['backend'] or 'none'}); "
          f"convergence plot: {info['plot'] or 'no traces'}")
    if info["fallback"]:
        print(f"no OpenGL, drew with matplotlib: {info['fallback']}", file=sys.stderr)
    if info["skipped"]:
        print(f"grasp images skipped: {info['skipped']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""An MJX-friendly collision model fitted to a hand's own (``hand init --capsules``).

MJX collides capsules (as sphere chains, ``scene.mjx_capsule_spheres``) several times faster
than boxes and meshes: a box-link hand stepped at about 1/3-1/5 of a capsule-link hand's rate.
So every link's collision geometry (boxes, meshes, anything) is replaced by primitives fitted
to it. Kinematics, inertias (frozen from the original compiled model, so mass that came from
the removed geoms is kept), joints, actuators and visual geoms are the original's.

Two fits (``--primitives``):

* ``capsule``: one capsule per link, the palm (the root) one box, as the built-in Allegro's.
* ``mixed``: up to :data:`MIXED_MAX_GEOMS` primitives per link, each a capsule or a box,
  whichever lies closer to its share of the surface; a link takes a second primitive only when
  one leaves a mean deviation above :data:`MIXED_TOLERANCE_MM`. Hands built from boxes (the
  LEAP hand's brackets and servo housings) are not capsules: one capsule leaves 2-4 mm mean
  there, where a box or two match to about 1 mm.

The fit: points sampled on the outer surface of the body's collision geoms (area-weighted, a
point inside another geom of the same body dropped); a capsule by least squares on the
distance of those points to its surface (from the principal axis), a box by least squares on
the box's signed distance (from the oriented bounding box), several primitives by alternating
the assignment of each point to the primitive whose surface is nearest with the refit of each
(Lloyd). :class:`FittedLink` reports how far the original surface lies from the fitted one
and back: max and mean of |signed distance| over the samples, in mm.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import trimesh
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from mjx_graspadmm.assets.geom_primitives import (box_sdf, capsule_sdf, geom_frame, geom_mesh,
                                                  geom_sdf, is_collision_geom)
from mjx_graspadmm.assets.hands import freeze_inertias

SAMPLES_PER_BODY = 3000
# Samples not at least this far outside every other geom of the same body are interior
# (overlaps, and faces where two geoms abut).
INTERIOR_MARGIN = 1e-4
# The mixed fit: at most this many primitives per link, a second one only while the link's mean
# deviation stays above the tolerance (mm), and a capsule kept over a box unless the box lies
# closer by this factor (capsules are the cheaper MJX geom).
MIXED_MAX_GEOMS = 2
MIXED_TOLERANCE_MM = 1.0
CAPSULE_PREFERENCE = 0.8
LLOYD_ROUNDS = 5
PRIMITIVES = ("capsule", "mixed")      # the fits of ``hand init --primitives``


@dataclasses.dataclass(frozen=True)
class Primitive:
    """One fitted geom in its body's frame: kind "capsule" (size (radius, half-length)) or
    "box" (size = half-extents); pos (3,), quat (4,) wxyz."""

    kind: str
    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray

    def sdf(self, x: np.ndarray) -> np.ndarray:
        """(n,) signed distance of body-frame points ``x`` (n, 3) to this geom."""
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, self.quat)
        local = (x - self.pos) @ R.reshape(3, 3)
        if self.kind == "capsule":
            return capsule_sdf(local, self.size[0], self.size[1])
        return box_sdf(local, self.size)


@dataclasses.dataclass(frozen=True)
class FittedLink:
    """The fitted geoms of one body; max_mm, mean_mm: |distance| of the original surface
    samples to the fitted surface (the union of ``geoms``); back_max_mm, back_mean_mm: of the
    fitted surface's samples to the original surface (where the fit bulges into empty space)."""

    body: str
    geoms: tuple[Primitive, ...]
    max_mm: float
    mean_mm: float
    back_max_mm: float = 0.0
    back_mean_mm: float = 0.0

    @property
    def kinds(self) -> str:
        return "+".join(g.kind for g in self.geoms)


def surface_samples(model: mujoco.MjModel, body: int, n: int = SAMPLES_PER_BODY,
                    seed: int = 0) -> np.ndarray:
    """(k, 3) body-frame points on the outer surface of the body's collision geoms."""
    geoms = [g for g in np.nonzero(model.geom_bodyid == body)[0] if is_collision_geom(model, g)]
    meshes = {g: geom_mesh(model, g) for g in geoms}
    meshes = {g: m for g, m in meshes.items() if m is not None}
    if not meshes:
        return np.zeros((0, 3))
    area = sum(m.area for m in meshes.values())
    frames = {g: geom_frame(model, g) for g in meshes}
    pts = []
    for i, (g, m) in enumerate(meshes.items()):
        local = m.sample(max(16, int(n * m.area / area)), seed=seed + i)
        R, p = frames[g]
        world = local @ R.T + p
        keep = np.ones(len(world), bool)
        for g2 in meshes:
            if g2 != g:
                R2, p2 = frames[g2]
                keep &= geom_sdf(model, g2, (world - p2) @ R2) > INTERIOR_MARGIN
        pts.append(world[keep])
    return np.concatenate(pts)


def _segment_distance(x, c, a, h):
    t = np.clip((x - c) @ a, -h, h)
    return np.linalg.norm(x - c - t[:, None] * a, axis=1)


def fit_capsule(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(centre (3,), unit axis (3,), radius, half-length) minimising the squared distances of
    ``pts`` to the capsule surface, from their principal axis."""
    c0 = pts.mean(0)
    a0 = np.linalg.svd(pts - c0, full_matrices=False)[2][0]
    s = (pts - c0) @ a0
    radial = np.linalg.norm(pts - c0 - s[:, None] * a0, axis=1)
    r0 = float(np.median(radial))
    h0 = max(1e-4, 0.5 * (s.max() - s.min()) - r0)
    c0 = c0 + 0.5 * (s.max() + s.min()) * a0

    half = 0.5 * (s.max() - s.min())

    def residual(x):
        a = x[3:6] / np.linalg.norm(x[3:6])
        return _segment_distance(pts, x[:3], a, x[6]) - x[7]

    lo = np.concatenate([c0 - half - 0.01, [-2.0] * 3, [0.0, 1e-3]])
    hi = np.concatenate([c0 + half + 0.01, [2.0] * 3, [half, half + 0.01]])
    x0 = np.clip(np.concatenate([c0, a0, [h0, min(r0, half)]]), lo + 1e-9, hi - 1e-9)
    sol = least_squares(residual, x0, bounds=(lo, hi), x_scale=0.01)
    a = sol.x[3:6] / np.linalg.norm(sol.x[3:6])
    return sol.x[:3], a, float(sol.x[7]), float(sol.x[6])


def _quat_z_to(a: np.ndarray) -> np.ndarray:
    """wxyz quaternion turning +z onto the unit vector ``a``."""
    q = np.zeros(4)
    mujoco.mju_quatZ2Vec(q, np.asarray(a, np.float64))
    return q


def capsule_primitive(pts: np.ndarray) -> Primitive:
    c, a, r, h = fit_capsule(pts)
    return Primitive("capsule", c, _quat_z_to(a), np.array([r, h]))


def box_primitive(pts: np.ndarray, refine: bool = True) -> Primitive:
    """The oriented bounding box of ``pts``; with ``refine``, moved by least squares on the
    box's signed distance of the points (centre, rotation vector, half-extents)."""
    T, extents = trimesh.bounds.oriented_bounds(pts)
    to_body = np.linalg.inv(T)            # oriented_bounds maps points into the box frame
    x0 = np.concatenate([to_body[:3, 3], Rotation.from_matrix(to_body[:3, :3]).as_rotvec(),
                         0.5 * extents])
    if refine:
        def residual(x):
            R = Rotation.from_rotvec(x[3:6]).as_matrix()
            return box_sdf((pts - x[:3]) @ R, np.abs(x[6:9]))
        x0 = least_squares(residual, x0, x_scale=0.01).x
    quat = np.roll(Rotation.from_rotvec(x0[3:6]).as_quat(), 1)      # xyzw -> wxyz
    return Primitive("box", x0[:3], quat, np.maximum(np.abs(x0[6:9]), 1e-4))


def _closest_kind(pts: np.ndarray, kinds) -> Primitive:
    """The primitive of ``kinds`` fitted closest to ``pts`` (a capsule unless a box is closer
    by :data:`CAPSULE_PREFERENCE`)."""
    fits = [capsule_primitive(pts) if k == "capsule" else box_primitive(pts) for k in kinds]
    cost = [np.abs(f.sdf(pts)).mean() * (CAPSULE_PREFERENCE if f.kind == "capsule" else 1.0)
            for f in fits]
    return fits[int(np.argmin(cost))]


def union_sdf(geoms, pts: np.ndarray) -> np.ndarray:
    """(n,) signed distance of body-frame points to the union of ``geoms``."""
    return np.min([g.sdf(pts) for g in geoms], axis=0)


def fit_primitives(pts: np.ndarray, k: int, kinds, seed: int = 0) -> tuple[Primitive, ...]:
    """``k`` primitives of ``kinds`` fitted to ``pts``: k-means clusters of the points, then
    :data:`LLOYD_ROUNDS` rounds of assigning each point to the nearest surface and refitting."""
    if k == 1:
        return (_closest_kind(pts, kinds),)
    rng = np.random.default_rng(seed)
    centres = pts[rng.choice(len(pts), k, replace=False)]
    for _ in range(10):
        label = np.argmin(((pts[:, None] - centres[None]) ** 2).sum(-1), 1)
        centres = np.stack([pts[label == j].mean(0) if np.any(label == j) else centres[j]
                            for j in range(k)])
    min_points = 30
    geoms = [_closest_kind(pts[label == j], kinds) for j in range(k)
             if np.sum(label == j) > min_points]
    for _ in range(LLOYD_ROUNDS):
        label = np.argmin(np.abs(np.stack([g.sdf(pts) for g in geoms], 1)), 1)
        geoms = [_closest_kind(pts[label == j], kinds) for j in range(len(geoms))
                 if np.sum(label == j) > min_points]
    return tuple(geoms)


def _mm(d: np.ndarray) -> tuple[float, float]:
    return round(1e3 * float(np.abs(d).max()), 3), round(1e3 * float(np.abs(d).mean()), 3)


def _primitive_mesh(g: Primitive) -> trimesh.Trimesh:
    if g.kind == "capsule":
        mesh = trimesh.creation.capsule(height=2 * g.size[1], radius=g.size[0], count=[32, 32])
    else:
        mesh = trimesh.creation.box(extents=2 * g.size)
    R = np.eye(4)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, g.quat)
    R[:3, :3], R[:3, 3] = rot.reshape(3, 3), g.pos
    return mesh.apply_transform(R)


def _report(model, body: int, geoms: tuple[Primitive, ...], pts: np.ndarray) -> FittedLink:
    """The fit of ``body`` with its deviations both ways (``pts``: the original samples)."""
    surface = []
    for i, g in enumerate(geoms):
        x = _primitive_mesh(g).sample(SAMPLES_PER_BODY // len(geoms), seed=i)
        others = [h for h in geoms if h is not g]
        surface.append(x if not others else x[union_sdf(others, x) > INTERIOR_MARGIN])
    x = np.concatenate(surface)
    back = np.full(len(x), np.inf)
    for gid in np.nonzero(model.geom_bodyid == body)[0]:
        if is_collision_geom(model, gid):
            Rg, pg = geom_frame(model, gid)
            back = np.minimum(back, geom_sdf(model, gid, (x - pg) @ Rg))
    (mx, mean), (bmx, bmean) = _mm(union_sdf(geoms, pts)), _mm(back)
    return FittedLink(body=model.body(body).name, geoms=tuple(geoms), max_mm=mx, mean_mm=mean,
                      back_max_mm=bmx, back_mean_mm=bmean)


def fit_report(fits: list[FittedLink]) -> dict:
    """``fit.json``: per link its geoms and deviations (mm); over the hand the largest and the
    mean of the links' means, each way."""
    links = {f.body: {"kind": f.kinds,
                      "size_mm": [[round(1e3 * float(v), 2) for v in g.size] for g in f.geoms],
                      "max_mm": f.max_mm, "mean_mm": f.mean_mm, "back_max_mm": f.back_max_mm,
                      "back_mean_mm": f.back_mean_mm} for f in fits}
    return {"links": links,
            "geoms": {k: sum(g.kind == k for f in fits for g in f.geoms)
                      for k in ("capsule", "box")},
            "max_mm": max(f.max_mm for f in fits),
            "mean_mm": round(float(np.mean([f.mean_mm for f in fits])), 3),
            "back_max_mm": max(f.back_max_mm for f in fits),
            "back_mean_mm": round(float(np.mean([f.back_mean_mm for f in fits])), 3)}


def format_report(report: dict) -> str:
    rows = ["fitted collision model (mm; original -> fit | fit -> original):"]
    for b, r in report["links"].items():
        rows.append(f"  {b:20s} {r['kind']:11s} mean {r['mean_mm']:5.2f} max {r['max_mm']:6.2f}"
                    f" | mean {r['back_mean_mm']:5.2f} max {r['back_max_mm']:6.2f}")
    rows.append(f"  hand: mean {report['mean_mm']:.2f} max {report['max_mm']:.2f} | mean "
                f"{report['back_mean_mm']:.2f} max {report['back_max_mm']:.2f}")
    return "\n".join(rows)


def fit_body(model: mujoco.MjModel, body: int, is_root: bool,
             primitives: str = "capsule") -> FittedLink | None:
    """The fitted geoms of one body (None when it has no collision geometry): ``capsule``, one
    capsule (the root: its oriented bounding box); ``mixed``, see the module docstring."""
    pts = surface_samples(model, body)
    if not len(pts):
        return None
    if primitives == "capsule":
        geoms = (box_primitive(pts, refine=False) if is_root else capsule_primitive(pts),)
        return _report(model, body, geoms, pts)
    best, best_mean = None, np.inf
    for k in range(1, MIXED_MAX_GEOMS + 1):
        geoms = fit_primitives(pts, k, ("capsule", "box"))
        mean = _mm(union_sdf(geoms, pts))[1]      # as the report rounds it
        if mean < best_mean:
            best, best_mean = geoms, mean
        if best_mean <= MIXED_TOLERANCE_MM:
            break
    return _report(model, body, best, pts)


def fit_hand(model: mujoco.MjModel, root: int, bodies,
             primitives: str = "capsule") -> list[FittedLink]:
    """Fitted geoms of ``bodies`` (ids), ``root`` the palm."""
    out = [fit_body(model, b, b == root, primitives) for b in bodies]
    return [f for f in out if f is not None]


def write_fitted_mjcf(mjcf: str | Path, fits: list[FittedLink], out_path: str | Path,
                      excludes=()) -> Path:
    """``mjcf`` with each fitted body's collision geoms replaced by its fitted geoms
    (``<body>_fit``, ``<body>_fit1``, colliding like the geoms they replace), every body's
    inertia frozen as the original compiles it and contacts excluded between the body pairs
    ``excludes``.
    Mesh and texture paths are made absolute."""
    mjcf = Path(mjcf).resolve()
    spec = mujoco.MjSpec.from_file(str(mjcf))
    full = freeze_inertias(spec)
    for f in fits:
        bid = full.body(f.body).id
        geoms = [g for g in np.nonzero(full.geom_bodyid == bid)[0] if is_collision_geom(full, g)]
        g0 = geoms[0]
        kept = dict(contype=int(full.geom_contype[g0]), conaffinity=int(full.geom_conaffinity[g0]),
                    condim=int(full.geom_condim[g0]), friction=full.geom_friction[g0].copy())
        for el in [_spec_geom(spec, full, g) for g in geoms]:
            spec.delete(el)
        for i, g in enumerate(f.geoms):
            kind = (mujoco.mjtGeom.mjGEOM_CAPSULE if g.kind == "capsule"
                    else mujoco.mjtGeom.mjGEOM_BOX)
            size = [g.size[0], g.size[1], 0.0] if g.kind == "capsule" else list(g.size)
            spec.body(f.body).add_geom(name=f"{f.body}_fit{i or ''}", type=kind, size=size,
                                       pos=g.pos, quat=g.quat, rgba=[0.85, 0.55, 0.2, 0.5],
                                       **kept)
    return _write(spec, mjcf, out_path, excludes)


def write_with_excludes(mjcf: str | Path, excludes, out_path: str | Path) -> Path:
    """A copy of ``mjcf`` with contacts excluded between the body pairs ``excludes``."""
    mjcf = Path(mjcf).resolve()
    return _write(mujoco.MjSpec.from_file(str(mjcf)), mjcf, out_path, excludes)


def _write(spec: mujoco.MjSpec, mjcf: Path, out_path, excludes) -> Path:
    have = {frozenset((e.bodyname1, e.bodyname2)) for e in spec.excludes}
    for b1, b2 in excludes:
        if frozenset((b1, b2)) not in have:
            spec.add_exclude(bodyname1=b1, bodyname2=b2)
    spec.meshdir = str((mjcf.parent / (spec.meshdir or "")).resolve())
    spec.texturedir = str((mjcf.parent / (spec.texturedir or "")).resolve())
    spec.compile()
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(spec.to_xml())
    return out


def rest_contacts(model: mujoco.MjModel) -> list[tuple[str, str, float]]:
    """(body, body, depth m) of the hand's own bodies that penetrate each other at the open
    pose (every joint at 0, clipped to its range): modelling overlaps, such as the LEAP hand's
    finger bases reaching into their middle links, which no pose can clear."""
    from mjx_graspadmm.assets.hand_draft import open_pose

    data = mujoco.MjData(model)
    data.qpos[:] = open_pose(model)
    mujoco.mj_forward(model, data)
    out = {}
    for c in data.contact[:data.ncon]:
        if c.dist < 0:
            pair = tuple(model.body(model.geom_bodyid[g]).name for g in c.geom)
            out[pair] = max(out.get(pair, 0.0), float(-c.dist))
    return [(a, b, d) for (a, b), d in out.items()]


def _spec_geom(spec: mujoco.MjSpec, full: mujoco.MjModel, g: int):
    """The MjSpec element of compiled geom ``g`` (named ones by name, others by their rank
    among their body's geoms, the order both keep)."""
    if full.geom(g).name:
        return spec.geom(full.geom(g).name)
    bid = full.geom_bodyid[g]
    rank = int(np.sum(full.geom_bodyid[:g] == bid))
    return spec.body(full.body(bid).name).geoms[rank]

"""Object loading, normalisation, convex pieces, mesh-tensor shapes, cache and broken inputs."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
import trimesh

from mjx_graspadmm.config import ObjectConfig
from mjx_graspadmm.assets.object_inputs import ObjectError, read_mesh
from mjx_graspadmm.assets.objects import load_object
from mjx_graspadmm.assets.procedural import builtin_object, builtin_objects


@pytest.fixture(scope="session")
def obj_cfg(tmp_path_factory):
    return ObjectConfig(cache_dir=str(tmp_path_factory.getbasetemp() / "objcache"))


def _shapes(a):
    return {k: np.shape(v) for k, v in vars(a.tensors).items()}


def _check_asset(a, cfg):
    v = a.vertices
    lo, hi = v.min(0), v.max(0)
    assert np.abs((lo + hi) / 2).max() < 1e-9
    assert abs(np.linalg.norm(hi - lo) / 2 - 1) < 1e-9
    assert np.all(np.abs(a.center_of_mass) <= 1.0)
    P, V = cfg.num_pieces, cfg.gpu_max_hull_vertices
    assert a.gpu_pieces.shape == (P, V, 3) and a.gpu_piece_mask.shape == (P,)
    assert 1 <= a.gpu_piece_mask.sum() <= P
    assert all(2 <= len(p) <= cfg.cpu_max_hull_vertices for p in a.pieces)
    # pieces share the surface transform: they lie (nearly) within its bounding box (some
    # decompositions shipped with the data overhang it by ~0.1 normalised units)
    allp = np.concatenate(a.pieces)
    assert np.all(allp.min(0) > lo - 0.2) and np.all(allp.max(0) < hi + 0.2)
    assert np.all(np.isfinite(a.tensors.triangles)) and a.tensors.face_mask.sum() <= cfg.max_faces
    for s in cfg.sizes:
        sc = a.scaled(s)
        assert abs(np.linalg.norm(np.ptp(sc.vertices, 0)) / 2 - s) < 1e-9
        assert float(sc.tensors.scale) == pytest.approx(s)


def test_builtin_objects(obj_cfg):
    objs = builtin_objects(obj_cfg)
    assert {a.name for a in objs} >= {"builtin_box", "builtin_sphere", "builtin_torus", "builtin_mug"}
    ref = _shapes(objs[0])
    for a in objs:
        _check_asset(a, obj_cfg)
        assert a.info["pieces_source"] == "input"  # analytic pieces, no CoACD
        assert 200 <= len(a.faces) <= 2048
        assert a.watertight
        assert _shapes(a) == ref
        print(a.name, len(a.faces), "faces,", int(a.gpu_piece_mask.sum()), "pieces, gpu hull dev",
              round(a.info["gpu_hull_max_deviation"], 4))
    torus = next(a for a in objs if a.name == "builtin_torus")
    assert abs(torus.center_of_mass).max() < 1e-6  # symmetric


def _all_object_dirs(root):
    return sorted(p for kind in ("ycb", "contactdb", "dexgraspnet")
                  for p in (root / "objects" / kind).iterdir() if p.is_dir())


def test_all_shared_objects(shared_data, obj_cfg):
    dirs = _all_object_dirs(shared_data)
    assert len(dirs) == 43
    ref = None
    worst = {"gpu_hull_max_deviation": 0.0, "cpu_hull_max_deviation": 0.0}
    margins = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for d in dirs:
            a = load_object(d, obj_cfg)
            _check_asset(a, obj_cfg)
            assert a.info["pieces_source"] == "input"
            ref = ref or _shapes(a)
            assert _shapes(a) == ref
            for k in worst:
                worst[k] = max(worst[k], a.info[k])
            margins.append(a.info["tensor_certified_margin"])
    print("hull deviations (normalised):", worst, "certified margin min/median:",
          round(min(margins), 3), round(float(np.median(margins)), 3))
    assert worst["gpu_hull_max_deviation"] < 0.1


def test_dexgraspnet_layout(shared_data, obj_cfg):
    d = sorted((shared_data / "objects" / "dexgraspnet").iterdir())[0]
    a = load_object(d, obj_cfg)
    assert "meshprocess" in a.info and a.norm_scale == pytest.approx(1.0, abs=0.05)
    com = np.asarray(a.info["meshprocess"]["gravity_center"])
    assert np.linalg.norm((com - a.norm_center) / a.norm_scale - a.center_of_mass) < 0.02


def test_cache_hit_and_corrupt_entry(tmp_path):
    cfg = ObjectConfig(cache_dir=str(tmp_path / "c"))
    a = builtin_object("sphere", cfg)
    assert not a.from_cache
    b = builtin_object("sphere", cfg)
    assert b.from_cache
    np.testing.assert_array_equal(a.tensors.cell_faces, b.tensors.cell_faces)
    np.testing.assert_array_equal(a.gpu_pieces, b.gpu_pieces)
    (entry,) = list((tmp_path / "c").glob("*.npz"))
    entry.write_bytes(entry.read_bytes()[:1000])  # truncate
    with pytest.warns(UserWarning, match="corrupt"):
        c = builtin_object("sphere", cfg)
    assert not c.from_cache
    assert builtin_object("sphere", cfg).from_cache
    # a different parameter is a different entry
    assert not builtin_object("sphere", ObjectConfig(cache_dir=cfg.cache_dir,
                                                     num_pieces=8)).from_cache


def test_mesh_file_with_coacd_and_scene(tmp_path):
    cfg = ObjectConfig(cache_dir=str(tmp_path / "c"))
    a_box = trimesh.creation.box(extents=(0.1, 0.06, 0.04))
    b_box = trimesh.creation.box(extents=(0.02, 0.02, 0.1))
    b_box.apply_translation((0.04, 0, 0.07))
    scene = trimesh.Scene([a_box, b_box])
    path = tmp_path / "two.glb"
    scene.export(path)
    v, f = read_mesh(path)
    assert len(f) == 24
    stl = tmp_path / "box.stl"
    a_box.export(stl)
    a = load_object(stl, cfg)
    assert a.info["pieces_source"] == "coacd" and a.gpu_piece_mask.sum() >= 1
    _check_asset(a, cfg)
    assert np.abs(a.center_of_mass).max() < 1e-9


def _write(path, text):
    path.write_text(text)
    return path


CUBE_V = "".join(f"v {x} {y} {z}\n" for x in (0, 1) for y in (0, 1) for z in (0, 1))


@pytest.mark.parametrize("case,match", [
    ("missing", "not found"),
    ("empty", "empty mesh"),
    ("nan", "non-finite"),
    ("flat", "zero volume"),
    ("garbage", "unreadable"),
    ("unknown_ext", "unreadable"),
])
def test_broken_inputs(tmp_path, case, match):
    cfg = ObjectConfig(cache_dir=str(tmp_path / "c"))
    if case == "missing":
        p = tmp_path / "nope.obj"
    elif case == "empty":
        p = _write(tmp_path / "empty.obj", "# nothing\n" + CUBE_V)
    elif case == "nan":
        p = _write(tmp_path / "nan.obj", "v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                   "f 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    elif case == "flat":
        p = _write(tmp_path / "flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    elif case == "garbage":
        p = tmp_path / "junk.ply"
        p.write_bytes(os.urandom(300))
    else:
        p = _write(tmp_path / "mesh.xyz123", CUBE_V)
    with pytest.raises(ObjectError, match=match) as exc:
        load_object(p, cfg)
    assert p.name in str(exc.value)


def test_refinement_surface_follows_fat_pieces(obj_cfg):
    """With ``objects.surface=auto``, pieces standing out of the mesh (here a box's piece 6 % larger: 3.5 % of the
    half-diagonal beyond its faces, like the YCB pieces' 1.8-10 mm at 0.1 m) make the
    pieces' union the refinement surface: the tensors' surface then lies on the pieces
    (the pieces' corners within the 1e-3 seam growth of it, were >= 0.02 off the mesh), while the mesh stays
    the normalised input; pieces equal to the mesh keep the mesh (deviation <= 0)."""
    import jax.numpy as jnp

    from mjx_graspadmm import geometry
    from mjx_graspadmm.assets.objects import make_asset
    from mjx_graspadmm.assets.pieces import UNION_SEAM

    import dataclasses

    auto = dataclasses.replace(obj_cfg, surface="auto")
    box = trimesh.creation.box((0.1, 0.06, 0.04))
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    fat = make_asset("fat_box", v, f, [v * 1.06], cfg=auto)
    same = make_asset("same_box", v, f, [v], cfg=auto)
    mesh = dataclasses.replace(obj_cfg, surface="mesh")
    assert make_asset("fat_box", v, f, [v * 1.06], cfg=mesh).info["surface"] == "mesh"
    assert fat.info["surface"] == "pieces" and fat.info["piece_mesh_p90"] > 0.02
    assert same.info["surface"] == "mesh" and same.info["piece_mesh_p90"] <= 1e-6
    _check_asset(fat, auto)
    corners = fat.pieces[0]
    d = np.asarray(geometry.closest_point(fat.tensors, jnp.asarray(corners, jnp.float32))
                   .distance)
    assert d.max() < UNION_SEAM + 1e-5, d.max()   # the union's seam growth, 1e-3
    sv, sf = fat.scaled(0.1).surface()
    assert np.allclose(np.abs(sv).max(0), (np.abs(corners).max(0) + UNION_SEAM) * 0.1,
                       atol=1e-6)
    assert same.scaled(0.1).surface()[0] is not None


def _can_hull(radius=0.04, height=0.03, rim=0.004, segments=32, rings=4):
    """Vertices of a can (a YCB tuna can's shape): a 32-gon prism (``rings=0``), or with rims
    rounded by ``rings`` steps, where many facets meet at each rim vertex."""
    pts = []
    for k in range(rings + 1):
        a = 0.5 * np.pi * k / max(rings, 1)      # rim profile: a quarter circle of radius rim
        r, z = (radius - rim + rim * np.cos(a), height / 2 - rim + rim * np.sin(a)) if rings \
            else (radius, height / 2)
        for t in np.linspace(0, 2 * np.pi, segments, endpoint=False):
            pts += [(r * np.cos(t), r * np.sin(t), z), (r * np.cos(t), r * np.sin(t), -z)]
    return np.array(pts)


@pytest.mark.parametrize("shape", ["box", "prism", "can"])
def test_inflated_hull_moves_every_face_by_the_distance(shape):
    """``inflate_hull(p, 1 mm)``: 2,000 points sampled on the hull (trimesh) lie 1 mm +- 0.06 mm
    inside the inflated hull's boundary for 98 % of them and never more than 1.3 mm (box and
    prism: all exactly 1 mm, three planes at every vertex); the vertex count is unchanged. The
    former mean-normal offset moved the prism's faces by up to 3.8 mm (median 1.7 mm: the
    triangles of the 32-gon cap outweighed the side), as it did the YCB cans' pieces."""
    from scipy.spatial import ConvexHull

    from mjx_graspadmm.assets.pieces import inflate_hull

    pts = {"box": lambda: np.asarray(trimesh.creation.box((0.1, 0.06, 0.04)).vertices),
           "prism": lambda: _can_hull(rings=0), "can": _can_hull}[shape]()
    hull = ConvexHull(pts)
    fat = inflate_hull(pts, 1e-3)
    assert len(fat) == len(hull.vertices)
    eq = ConvexHull(fat).equations
    surf, _ = trimesh.sample.sample_surface(trimesh.Trimesh(pts, hull.simplices), 2000, seed=0)
    gap = -np.max(surf @ eq[:, :3].T + eq[:, 3], axis=1)
    lo, hi = np.percentile(gap, [1, 99])
    assert 0.94e-3 <= lo and hi <= 1.06e-3 and gap.max() <= 1.3e-3, (lo, hi, gap.max())
    if shape != "can":
        assert np.abs(gap - 1e-3).max() < 1e-9, np.abs(gap - 1e-3).max()

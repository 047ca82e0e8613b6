"""Export to the Dexonomy / DexGraspBench formats; exported Allegro grasps replay in the MuJoCo
Menagerie Allegro model (free joint on its root) with fingertips and contacts within 1 mm."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjx_graspadmm import dataset as ds, export, grasp_io, peer_frames
from mjx_graspadmm.assets.hands import load_hand
from tests.conftest import pose_models
from tests.test_pipeline import reference_run

MENAGERIE_ALLEGRO = "hands/wonik_allegro/right_hand.xml"
TIPS = ("ff_tip", "mf_tip", "rf_tip", "th_tip")
HAND = load_hand("allegro_right")


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    return reference_run(tmp_path_factory)


def _free(xml_path, root="palm"):
    spec = mujoco.MjSpec.from_file(str(xml_path))
    spec.body(root).add_freejoint(name="root_free")
    m = spec.compile()
    return m, mujoco.MjData(m)


def test_both_formats_round_trip_through_the_peer_loader(ref, tmp_path):
    units = {(str(u["object"]), float(u["size"])): u
             for u in map(ds.load_unit, ds.find_units(ref))}
    n_all = sum(int(np.isfinite(u["grasp_qpos"]).all(1).sum()) for u in units.values())
    n_ok = sum(int(u["passed"].sum()) for u in units.values())
    assert export.main([str(ref), "--format", "dexgraspbench", "--out",
                        str(tmp_path / "ok")]) == 0
    assert len(grasp_io.find_grasp_files(tmp_path / "ok")) == n_ok  # default: validated only
    for fmt in export.FORMATS:
        out = tmp_path / fmt
        paths = export.export_run(ref, fmt, out, include_all=True)
        assert len(paths) == n_all == 32
        for p in paths:
            (g,) = grasp_io.load_grasp_file(p)
            obj = p.parts[-3]
            size = float(p.parent.name[len("scale"):len("scale") + 3]) / 100
            u = units[(obj, size)]
            i = int(p.stem)
            if fmt == "dexonomy":
                np.testing.assert_array_equal(g.grasp, u["grasp_qpos"][i])
            else:   # the peer's root frame: composing the offset back gives our pose
                back = grasp_io.compose_root(g.grasp, peer_frames.root_offset(HAND))
                np.testing.assert_allclose(back, u["grasp_qpos"][i], atol=1e-12)
            np.testing.assert_array_equal(g.obj_pose, [0, 0, 0, 1, 0, 0, 0])
            assert p.parent.name == export.scale_folder(size)
        d = np.load(paths[0], allow_pickle=True).item()
        if fmt == "dexonomy":
            assert d["grasp_qpos"].shape == (1, 23) and d["pregrasp_qpos"].shape[1] == 23
            assert d["hand_cpn_w"].shape == (len(d["hand_cbody"]), 6) and d["tmpl_name"]
        else:
            assert d["grasp_qpos"].shape == (23,) and d["pregrasp_qpos"].shape == (23,)


def test_exported_allegro_grasps_replay_in_menagerie_within_1mm(ref, tmp_path, shared_data):
    from mjx_graspadmm.assets.hands import load_hand
    hand = load_hand("allegro_right")
    mm, md = _free(shared_data / MENAGERIE_ALLEGRO)
    om, od = _free(hand.mjcf_path)
    assert [mm.joint(j).name for j in range(1, mm.njnt)] == list(hand.joint_names)
    paths = export.export_run(ref, "dexonomy", tmp_path / "x", include_all=True)
    units = {(str(u["object"]), float(u["size"])): u
             for u in map(ds.load_unit, ds.find_units(ref))}
    worst_tip = worst_contact = 0.0
    for p in paths:
        d = np.load(p, allow_pickle=True).item()
        q = d["grasp_qpos"][0]
        pose_models(q, (mm, md), (om, od))
        for t in TIPS:
            worst_tip = max(worst_tip, np.linalg.norm(md.body(t).xpos - od.body(t).xpos))
        # The file's world contact points = the Menagerie link frames applied to the
        # link-frame contact points stored in the dataset.
        u = units[(p.parts[-3], float(d["obj_scale"]))]
        i = int(p.stem)
        mask = u["contact_mask"][i]
        local = u["contact_hand_points"][i][mask]
        for b, pl, pn in zip(d["hand_cbody"], local, d["hand_cpn_w"]):
            world = md.body(b).xpos + md.body(b).xmat.reshape(3, 3) @ pl
            worst_contact = max(worst_contact, np.linalg.norm(world - pn[:3]))
    print(f"{len(paths)} grasps: fingertips within {worst_tip * 1e3:.3f} mm, "
          f"contact points within {worst_contact * 1e3:.3f} mm of the Menagerie replay")
    assert len(paths) == 32
    assert worst_tip < 1e-3 and worst_contact < 1e-3


def _peer_model(hand_xml, obj_path, obj_scale):
    """DexGraspBench's loading rules (its ``MjHO``, as documented for exporters): the hand
    file's worldbody attached as one body with a free joint, then the object as
    ``<obj_path>/urdf/meshes/*.obj`` scaled by ``obj_scale`` on a free joint; qpos is
    ``[grasp_qpos, obj_pose]``."""
    spec = mujoco.MjSpec()
    child = mujoco.MjSpec.from_file(str(hand_xml))
    world = spec.worldbody.add_frame().attach_body(child.worldbody, "child-", "")
    world.add_freejoint(name="hand_freejoint")
    obj = spec.worldbody.add_body(name="object")
    obj.add_freejoint(name="obj_freejoint")
    files = sorted((Path(obj_path) / "urdf" / "meshes").glob("*.obj"))
    for f in files:
        spec.add_mesh(name=f.stem, file=str(f), scale=[obj_scale] * 3)
        obj.add_geom(name=f"object_collision_{f.stem}", type=mujoco.mjtGeom.mjGEOM_MESH,
                     meshname=f.stem)
    m = spec.compile()
    return m, mujoco.MjData(m), len(files)


def test_dexgraspbench_export_loads_in_the_peer_frames_within_1e9(ref, tmp_path):
    """Export -> the peer's loading rules -> every hand body and every object piece where our
    model has them (in the peer's world: ours + the object shift), within 1e-9 m."""
    import trimesh

    from mjx_graspadmm.assets.procedural import builtin_object
    from mjx_graspadmm.config import load_config

    paths = export.export_run(ref, "dexgraspbench", tmp_path, include_all=True)
    om, od = _free(HAND.mjcf_path)
    cfg = load_config(ref / "config.yaml")
    worst_body = worst_piece = 0.0
    checked = set()
    for p in paths[::4]:
        d = np.load(p, allow_pickle=True).item()
        assert Path(d["obj_path"]).is_dir()
        unit_size = float(p.parent.name[len("scale"):len("scale") + 3]) / 100
        u = next(u for u in map(ds.load_unit, ds.find_units(ref))
                 if u["object"] == p.parts[-3] and float(u["size"]) == unit_size)
        ours = u["grasp_qpos"][int(p.stem)]
        pm, pd, n_pieces = _peer_model(HAND.mjcf_path, d["obj_path"], d["obj_scale"])
        pd.qpos[:] = np.concatenate([d["grasp_qpos"], d["obj_pose"]])
        mujoco.mj_kinematics(pm, pd)
        od.qpos[:7], od.qpos[7:] = ours[:7], ours[7:]
        mujoco.mj_kinematics(om, od)
        for b in HAND.body_names:   # built-in objects: no shift
            worst_body = max(worst_body, np.abs(pd.body(f"child-{b}").xpos
                                                - od.body(b).xpos).max())
        if p.parts[-3] in checked:
            continue
        checked.add(p.parts[-3])
        asset = builtin_object(str(p.parts[-3]).removeprefix("builtin_"), cfg.objects)
        scaled = asset.scaled(unit_size)
        assert n_pieces == len(scaled.pieces)
        # The piece files x obj_scale (MuJoCo keeps mesh vertices in float32, ~3e-9 m here,
        # so the files are compared, not the compiled copy).
        files = sorted((Path(d["obj_path"]) / "urdf" / "meshes").glob("*.obj"))
        for f, piece in zip(files, scaled.pieces):
            peer = np.asarray(trimesh.load(f, force="mesh", process=False).vertices)
            peer = peer * d["obj_scale"]
            gap = np.linalg.norm(peer[:, None] - piece[None], axis=-1).min(1).max()
            worst_piece = max(worst_piece, gap)
    print(f"{len(paths)} exported; bodies within {worst_body:.2e} m, hull vertices within "
          f"{worst_piece:.2e} m of ours")
    assert len(checked) >= 2
    assert worst_body < 1e-9 and worst_piece < 1e-9


def test_dexgraspnet_object_keeps_its_folder_and_raw_frame(shared_data, tmp_path):
    """A DexGraspNet object exports as its own folder: the peer's pieces (raw file x obj_scale)
    are ours (normalised x size) shifted by the frame's shift, within 1e-9 m."""
    from mjx_graspadmm.assets.objects import load_object

    folder = shared_data / "objects/dexgraspnet/core_jar_58c9d6575d62fbaf12bc68f36f3bdd45"
    asset = load_object(folder)
    entry = {"name": asset.name, "sources": list(asset.sources),
             "norm_center": list(asset.norm_center), "norm_scale": asset.norm_scale}
    frame = peer_frames.object_frame(entry, lambda: None, tmp_path)
    assert Path(frame.obj_path) == folder.resolve()
    size = 0.08
    assert abs(frame.obj_scale(size) - size / asset.norm_scale) < 1e-15
    import trimesh
    files = sorted((folder / "urdf/meshes").glob("convex_piece_*.obj"))
    scaled = asset.scaled(size)
    assert len(files) == len(scaled.pieces)
    worst = 0.0
    for f, piece in zip(files, scaled.pieces):
        raw = np.asarray(trimesh.load(f, force="mesh", process=False).vertices)
        peer = raw * frame.obj_scale(size)
        gap = np.linalg.norm(peer[:, None] - (piece + frame.shift(size))[None], axis=-1).min(0).max()
        worst = max(worst, gap)
    print(f"{len(files)} pieces within {worst:.2e} m")
    assert worst < 1e-9

"""Export to the Dexonomy / DexGraspBench formats; exported Allegro grasps replay in the MuJoCo
Menagerie Allegro model (free joint on its root) with fingertips and contacts within 1 mm."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjx_graspadmm import dataset as ds, export, grasp_io
from tests.conftest import pose_models
from tests.test_pipeline import reference_run

MENAGERIE_ALLEGRO = "hands/wonik_allegro/right_hand.xml"
TIPS = ("ff_tip", "mf_tip", "rf_tip", "th_tip")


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
            size = float(g.obj_scale)
            u = units[(obj, size)]
            i = int(p.stem)
            np.testing.assert_array_equal(g.grasp, u["grasp_qpos"][i])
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

"""Template bootstrapping (mjx_graspadmm.template_library): the library grows within its bounds,
new templates are the grasps they came from, initialisation draws only filled slots, and a run
with bootstrapping gives the same dataset with or without ``run.overlap`` and after losing
object-size files (the library is rebuilt from the files that remain).

The pipeline runs use the identity refiner of test_pipeline and a validation that passes every
candidate the initialisation kept, so grasps reach the library without CPU physics; the
library's own path (files -> templates -> frames -> initialisation) is the real one.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_graspadmm import dataset as ds
from mjx_graspadmm import init, template_library
from mjx_graspadmm.config import load_config
from tests.test_pipeline import TINY, assert_same_dataset, builtin, identity_refine

BOOT = [*TINY, "templates.bootstrap=true", "templates.buffer=3", "templates.max_generations=1",
        "objects.sizes=[0.08, 0.1, 0.12]"]


def pass_initialised(self, scaled, res, errors, cfg=None):
    """Validation stand-in: every GPU-filter survivor passes (stage "ok")."""
    from mjx_graspadmm import schema, stages
    stage, keep = stages.first_stages(res, errors)
    v = schema.empty_verdicts(len(stage), len(self.templates.group_names),
                              len(self.hand.body_names), self.hand.num_joints,
                              self.cfg.validate.pregrasp_waypoints)
    v["stage"] = np.where(keep, "ok", stage).astype("<U16")
    v["passed"] = keep.copy()
    return v


def boot_pipeline(out, extra=()):
    from mjx_graspadmm.pipeline import Pipeline

    class PassingPipeline(Pipeline):
        validate = pass_initialised

    cfg = load_config(None, BOOT + [f"run.output={out}", *extra])
    return PassingPipeline(cfg, objects=builtin(), refine_fn=identity_refine)


@pytest.fixture(scope="module")
def boot_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("boot") / "run"
    pipe = boot_pipeline(out)
    pipe.run()
    return out, pipe


def _units_in_order(out, pipe):
    return [ds.load_unit(ds.inside(out, u.relpath)) for u in _unit_list(pipe)]


def _unit_list(pipe):
    from mjx_graspadmm.run_state import Unit
    objs = pipe.load_objects()
    return [Unit(o, float(s)) for o in objs for s in pipe.cfg.objects.sizes]


def test_library_grows_within_its_bounds_from_the_grasps_before_k_minus_1(boot_run):
    out, pipe = boot_run
    lib = pipe.library
    units = _units_in_order(out, pipe)
    B = 3
    # the last object-size (k = 5) was initialised with the units before k - 1 = 4
    assert lib.units == [u["unit_key"] for u in units[:-2]]
    assert (lib.fill <= B).all() and (lib.fill >= 1).all() and lib.generation.max() <= 1
    # the first two object-sizes draw the originals only; later ones bootstrapped templates too
    assert not units[0]["template_generation"].any() and not units[1]["template_generation"].any()
    later = np.concatenate([u["template_generation"] for u in units[2:]])
    assert later.max() == 1 and set(np.unique(later)) <= {0, 1}
    # generation-1 grasps never become templates (max_generations = 1), generation-0 ones do
    offered = units[:-2]
    eligible = sum(int((u["passed"] & (u["template_generation"] == 0)).sum()) for u in offered)
    assert int(lib.added.sum()) == eligible > 0
    # each type holds min(1 + added, B) templates; the ring keeps the newest B - 1
    np.testing.assert_array_equal(lib.fill, np.minimum(1 + lib.added, B))
    # the originals (slot t B) are untouched
    np.testing.assert_array_equal(lib.slots.joints[::B], pipe.templates.joints)
    np.testing.assert_array_equal(lib.generation[::B], 0)


def test_a_bootstrapped_template_is_the_grasp_it_came_from(boot_run):
    """The newest template of a type has the joints of the last eligible grasp of that type
    and its frames equal template_frames of that grasp's pose (MuJoCo forward kinematics)."""
    out, pipe = boot_run
    lib, B = pipe.library, 3
    grasps = {}
    for u in _units_in_order(out, pipe)[:-2]:
        for i in np.flatnonzero(u["passed"] & (u["template_generation"] == 0)):
            grasps.setdefault(int(u["template"][i]), []).append(u["grasp_qpos"][i, 7:])
    t = max(grasps, key=lambda k: len(grasps[k]))
    newest = t * B + 1 + int((lib.added[t] - 1) % (B - 1))
    np.testing.assert_allclose(lib.slots.joints[newest], grasps[t][-1], atol=0)
    one = init.template_frames(pipe.hand, _one(lib.slots, newest))
    fr = lib.frames()
    np.testing.assert_allclose(np.asarray(fr.points[newest]), np.asarray(one.points[0]),
                               atol=1e-6)
    np.testing.assert_allclose(np.asarray(fr.spheres[newest]), np.asarray(one.spheres[0]),
                               atol=1e-6)


def _one(ts, k):
    return dataclasses.replace(ts, names=(ts.names[k],), joints=ts.joints[k:k + 1],
                               body_index=ts.body_index[k:k + 1], points=ts.points[k:k + 1],
                               normals=ts.normals[k:k + 1], mask=ts.mask[k:k + 1],
                               required=ts.required[k:k + 1], categories=())


def test_overlap_and_lost_files_give_the_same_dataset(boot_run, tmp_path):
    """run.overlap=false gives the files of the overlapped run; deleting the last two files
    and running again rebuilds the library from the rest and recomputes them identically."""
    out, _ = boot_run
    serial = tmp_path / "serial"
    boot_pipeline(serial, ["run.overlap=false"]).run()
    assert_same_dataset(out, serial, units=6)
    resumed = tmp_path / "resumed"
    pipe = boot_pipeline(resumed)
    pipe.run()
    for u in _unit_list(pipe)[-2:]:
        ds.inside(resumed, u.relpath).unlink()
    boot_pipeline(resumed).run()
    assert_same_dataset(out, resumed, units=6)


def test_placement_draws_only_filled_slots_of_the_drawn_type(boot_run):
    _, pipe = boot_run
    fr = pipe.library.frames()
    fill = jnp.asarray([1, 3, 2, 3, 1][:len(pipe.templates.names)], jnp.int32)
    fr = dataclasses.replace(fr, fill=fill)
    sp = jnp.tile(jnp.asarray([[0.0, 0.0, 0.05]]), (64, 1))
    sn = jnp.tile(jnp.asarray([[0.0, 0.0, -1.0]]), (64, 1))
    _, _, t_idx, slot = init.place(fr, sp, sn, jax.random.PRNGKey(0), 8, 8192)
    t_idx, slot = np.asarray(t_idx), np.asarray(slot)
    B = 3
    np.testing.assert_array_equal(slot // B, t_idx)
    assert (slot % B < np.asarray(fill)[t_idx]).all()
    # uniform over a type's filled slots: each share within 0.05 of 1 / fill
    for t in np.flatnonzero(np.asarray(fill) == 3):
        share = np.bincount(slot[t_idx == t] % B, minlength=B) / (t_idx == t).sum()
        assert np.abs(share - 1 / 3).max() < 0.05


def test_hybrid_moves_each_template_contact_onto_a_near_real_contact_of_its_link(
        boot_run, monkeypatch):
    """hybrid: a contact moves onto the first real contact of its link within 3 cm and 45 deg;
    real: the deepest real contacts, at most m; orig: the parent's contacts."""
    out, pipe = boot_run
    u = _units_in_order(out, pipe)[0]
    i = int(np.flatnonzero(u["passed"])[0])
    c = int(np.flatnonzero(u["contact_mask"][i])[0])
    b, p, n = u["contact_body"][i, c], u["contact_hand_points"][i, c], u["contact_hand_normals"][i, c]
    tilt = np.array([n[1], -n[0], 0.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0, 0])
    far_angle = n * np.cos(1.0) + tilt / np.linalg.norm(tilt) * np.sin(1.0)   # 57 deg off
    real = [(np.array([b + 1, b, b, b]),
             np.array([p, p + [0.05, 0, 0], p + [0.001, 0, 0], p + [0.002, 0, 0]]),
             np.array([n, n, far_angle, n]), np.array([-0.001, -0.003, 0.0, 0.001]))]
    monkeypatch.setattr(template_library, "_real_contacts", lambda lib, a, take: real)
    take = np.array([i])
    hyb = template_library._contacts(pipe.library, u, take, "hybrid")
    np.testing.assert_allclose(hyb["points"][0, c], p + [0.002, 0, 0], atol=1e-7)  # 4th: near
    got = template_library._contacts(pipe.library, u, take, "real")
    m = u["contact_mask"].shape[1]
    k = min(4, m)
    assert got["mask"][0].sum() == k
    np.testing.assert_allclose(got["points"][0, 0], p + [0.05, 0, 0], atol=1e-7)  # deepest
    assert not got["points"][0][~got["mask"][0]].any()            # padded contacts are zero
    orig = template_library._contacts(pipe.library, u, take, "orig")
    np.testing.assert_array_equal(orig["points"][0], u["contact_hand_points"][i])
    none = [(np.zeros(0, np.int32), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))]
    monkeypatch.setattr(template_library, "_real_contacts", lambda lib, a, take: none)
    kept = template_library._contacts(pipe.library, u, take, "real")  # no contact: the parent's
    np.testing.assert_array_equal(kept["points"][0], u["contact_hand_points"][i])

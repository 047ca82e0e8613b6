"""Batched Dexonomy-style initialisation on the built-in objects (one compile shared)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_graspadmm import init
from mjx_graspadmm.assets.hands import load_hand
from mjx_graspadmm.assets.procedural import builtin_objects
from mjx_graspadmm.assets.templates import load_templates, stack_templates
from mjx_graspadmm.config import InitConfig, QualityConfig

SIZE = 0.1
CFG = dataclasses.replace(InitConfig(), hypotheses=512, attempts=24, align_steps=100)
QCFG = QualityConfig()


@pytest.fixture(scope="module")
def setup():
    hand = load_hand("allegro_right")
    # The fingertip templates up to 9 cm aperture: the 12 and 15 cm ones are for objects of
    # 0.14 m and more, and at 0.1 m they leave the median contact 7.0 mm off the box.
    names = [f"fingertip_{k}_{a}" for k in (2, 3, 4) for a in ("small", "mid", "large")]
    templates = stack_templates(load_templates(hand, names=names), hand)
    frames = init.template_frames(hand, templates)
    return hand, templates, frames, {o.name: o.scaled(SIZE) for o in builtin_objects()}


def _run(frames, obj, seed, cfg=CFG):
    sp, sn = init.sample_surface(obj.vertices, obj.faces, 64, seed)
    return init.initialise(obj.tensors.to_jax(), frames, sp, sn,
                           jnp.asarray(obj.center_of_mass, jnp.float32),
                           jax.random.PRNGKey(seed), cfg, QCFG)


def test_alignment_brings_contacts_within_5mm(setup):
    _, _, frames, objs = setup
    for name in ("builtin_box", "builtin_sphere", "builtin_mug"):
        c = _run(frames, objs[name], 0)
        assert c.root_pos.shape == (24, 3) and c.joints.shape == (24, 16)
        med = float(np.median(np.asarray(c.contact_distance)[np.asarray(c.mask)]))
        assert med < 5e-3, (name, med)  # median over all contacts of all candidates
        # Every object yields candidates passing all filters (measured with 512 hypotheses:
        # box 3/24 -- its flat faces clash with the curved fingertip templates -- sphere 24/24,
        # mug 22/24); the rest are the best rejected ones, flagged invalid.
        assert int(c.valid.sum()) >= 3, name
        assert bool(jnp.all(jnp.isfinite(c.root_quat)))


def test_same_seed_same_candidates_other_seed_differs(setup):
    _, _, frames, objs = setup
    a, b = _run(frames, objs["builtin_box"], 3), _run(frames, objs["builtin_box"], 3)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    c = _run(frames, objs["builtin_box"], 4)
    assert not np.allclose(np.asarray(a.root_pos), np.asarray(c.root_pos))


def test_hand_inside_object_is_filtered(setup):
    """A hand whose root sits at the box centre: its covering spheres penetrate more than 4x
    the 5 mm of ``init.max_penetration`` and its skeleton (the spheres' centres) lies more than
    5 mm deep; 30 cm away, both are 0. Every candidate kept as valid passes the check chosen:
    its skeleton outside the box (``init.penetration_check=skeleton``, the default: 0.0 mm) or
    its spheres within 5 mm (``spheres``), and the skeleton check keeps at least as many."""
    from mjx_graspadmm.rotations import quat_to_mat

    _, _, frames, objs = setup
    box = objs["builtin_box"]
    tensors = box.tensors.to_jax()
    depth_fn = jax.jit(init.hand_depths)
    spheres, core = (float(x) for x in depth_fn(tensors, frames, 0, jnp.eye(3), jnp.zeros(3)))
    assert spheres > 4 * CFG.max_penetration and core > 5e-3, (spheres, core)
    far = depth_fn(tensors, frames, 0, jnp.eye(3), jnp.array([0.3, 0, 0]))
    assert [float(x) for x in far] == [0.0, 0.0]
    valid = {}
    for check in ("skeleton", "spheres"):
        c = _run(frames, box, 0, dataclasses.replace(CFG, penetration_check=check))
        keep = np.nonzero(np.asarray(c.valid))[0]
        rot = quat_to_mat(c.root_quat)
        depths = np.array([[float(x) for x in depth_fn(tensors, frames, c.slot[i], rot[i],
                                                       c.root_pos[i])] for i in keep])
        if check == "skeleton":
            assert (depths[:, 1] <= 0.0).all(), depths[:, 1].max()
        else:
            assert (depths[:, 0] <= CFG.max_penetration + 1e-6).all(), depths[:, 0].max()
        valid[check] = len(keep)
    assert valid["skeleton"] >= valid["spheres"] >= 1, valid


def test_random_hand_poses_keep_distance_and_lose_alignment(setup):
    """The no-initialisation ablation: root distance to the centre kept within 1e-5 m, targets
    on the surface (|p - closest(p)| <= 1e-6 m), and the rotations are spread (mean angle to the
    original pose > 60 degrees; uniform SO(3) has mean 126 degrees)."""
    _, _, frames, objs = setup
    obj = objs["builtin_mug"]
    c = _run(frames, obj, 0)
    center = jnp.asarray(obj.center_of_mass, jnp.float32)
    r = init.random_hand_poses(obj.tensors.to_jax(), c, center, jax.random.PRNGKey(5))
    d0 = np.linalg.norm(np.asarray(c.root_pos - center), axis=1)
    d1 = np.linalg.norm(np.asarray(r.root_pos - center), axis=1)
    assert np.abs(d0 - d1).max() < 1e-5
    again = init.geometry.closest_point(obj.tensors.to_jax(), r.object_points).point
    assert float(jnp.abs(again - r.object_points).max()) <= 1e-6
    dots = np.abs(np.sum(np.asarray(c.root_quat) * np.asarray(r.root_quat), axis=1))
    angle = np.degrees(2 * np.arccos(np.clip(dots, 0, 1)))
    assert angle.mean() > 60, angle.mean()
    np.testing.assert_array_equal(np.asarray(r.joints), np.asarray(c.joints))


def _selection_case():
    rng = np.random.default_rng(0)
    H = 200
    R = jnp.tile(jnp.eye(3), (H, 1, 1))
    trans = jnp.asarray(rng.normal(size=(H, 3)), jnp.float32)
    template = jnp.asarray(rng.choice(4, size=H, p=[0.85, 0.1, 0.04, 0.01]))
    valid = jnp.asarray(rng.random(H) < 0.5)
    loss = jnp.asarray(rng.random(H), jnp.float32)
    return R, trans, template, valid, loss


def test_per_template_selection_gives_every_template_its_share():
    """200 hypotheses of 4 templates (170 / 18 / 9 / 3), valid ones 78 / 8 / 5 / 1: pooled
    farthest-point selection of 16 takes only valid ones; per template, every template gets
    its 4, its valid hypotheses first, then rejected ones, as Dexonomy pads each template's run:
    the last one all 3 it has (1 valid), the first the pick left over (5)."""
    R, trans, template, valid, loss = _selection_case()
    t, v = np.asarray(template), np.asarray(valid)
    assert np.bincount(t, minlength=4).tolist() == [170, 18, 9, 3]
    assert [int(np.sum((t == k) & v)) for k in range(4)] == [78, 8, 5, 1]
    sel = np.asarray(init.select(R, trans, valid, loss, 1.0, 16, template, 4))
    assert len(set(sel.tolist())) == 16
    assert np.bincount(t[sel], minlength=4).tolist() == [5, 4, 4, 3]
    assert [int(v[sel][t[sel] == k].sum()) for k in range(4)] == [5, 4, 4, 1]
    pooled = np.asarray(init.select(R, trans, valid, loss, 1.0, 16))
    assert len(set(pooled.tolist())) == 16 and v[pooled].all()


def test_per_category_selection_balances_categories_then_templates():
    """The same hypotheses, templates 0 and 1 of category 0, template 2 of category 1 and 3 of
    category 2: the 18 attempts go round the categories, category 2 taking all 3 hypotheses it
    has, categories 0 and 1 sharing the rest 8 / 7 (category 0's 4 / 4 between its two
    templates)."""
    R, trans, template, valid, loss = _selection_case()
    t = np.asarray(template)
    sel = np.asarray(init.select(R, trans, valid, loss, 1.0, 18, template, 4,
                                 jnp.asarray([0, 0, 1, 2])))
    assert len(set(sel.tolist())) == 18
    assert np.bincount(t[sel], minlength=4).tolist() == [4, 4, 7, 3]
    assert init.category_index(("power", "power", "precision", "intermediate"), 4).tolist() \
        == [0, 0, 1, 2]
    assert init.category_index((), 3).tolist() == [0, 0, 0]


def test_selection_pool_keeps_the_lowest_residual_valid_hypotheses():
    """200 hypotheses, 100 valid, residuals a permutation of 0..199: a pool of 20 is exactly the
    20 valid ones of lowest residual, the selection of 16 draws only from them, and pool 0
    keeps every valid hypothesis."""
    rng = np.random.default_rng(1)
    H = 200
    valid = np.zeros(H, bool)
    valid[rng.choice(H, 100, replace=False)] = True
    metric = rng.permutation(H).astype(np.float32)
    loss = jnp.asarray(rng.random(H), jnp.float32)
    pool = np.asarray(init.selection_pool(jnp.asarray(valid), jnp.asarray(metric), loss, 20))
    expected = np.zeros(H, bool)
    expected[np.flatnonzero(valid)[np.argsort(metric[valid])[:20]]] = True
    np.testing.assert_array_equal(pool, expected)
    R = jnp.tile(jnp.eye(3), (H, 1, 1))
    trans = jnp.asarray(rng.normal(size=(H, 3)), jnp.float32)
    sel = np.asarray(init.select(R, trans, jnp.asarray(pool), loss, 1.0, 16))
    assert len(set(sel.tolist())) == 16 and pool[sel].all()
    everything = init.selection_pool(jnp.asarray(valid), jnp.asarray(metric), loss, 0)
    np.testing.assert_array_equal(np.asarray(everything), valid)


def test_rejected_fill_ins_are_the_lowest_loss_ones_spread_out():
    """200 hypotheses, 3 valid: 16 attempts take the 3 valid ones, then 13 of the backup pool
    (the 40 rejected ones of lowest loss, ``init.fill=best``), not hypotheses in index order
    (``random``, the float32 fallback); and with none valid the first pick is the lowest-loss
    rejected one. The 13 are spread: their smallest pairwise distance is at least that of the 13
    lowest-loss ones (farthest points, not a clump)."""
    rng = np.random.default_rng(3)
    H = 200
    valid = np.zeros(H, bool)
    valid[[5, 50, 150]] = True
    loss = rng.random(H).astype(np.float32)
    R = jnp.tile(jnp.eye(3), (H, 1, 1))
    trans = jnp.asarray(rng.normal(size=(H, 3)), jnp.float32)
    backup = np.asarray(init.backup_pool(jnp.asarray(valid), jnp.asarray(loss), 40))
    rejected = np.flatnonzero(~valid)
    assert set(np.flatnonzero(backup)) == set(rejected[np.argsort(loss[rejected])[:40]])
    sel = np.asarray(init.select(R, trans, jnp.asarray(valid), jnp.asarray(loss), 1.0, 16,
                                 backup=jnp.asarray(backup)))
    assert len(set(sel.tolist())) == 16 and set(sel[:3]) <= {5, 50, 150}
    assert valid[sel].sum() == 3 and backup[sel].sum() == 13
    old = np.asarray(init.select(R, trans, jnp.asarray(valid), jnp.asarray(loss), 1.0, 16))
    assert backup[old].sum() < 13

    def spread(idx):
        p = np.asarray(trans)[idx]
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        return d[np.triu_indices(len(idx), 1)].min()

    fill = sel[~valid[sel]]
    assert spread(fill) >= spread(rejected[np.argsort(loss[rejected])[:13]])
    none = np.asarray(init.select(R, trans, jnp.zeros(H, bool), jnp.asarray(loss), 1.0, 4,
                                  backup=jnp.asarray(backup | valid)))
    assert none[0] == int(np.argmin(loss)) and (backup | valid)[none].all()


def test_per_template_pool_takes_each_templates_lowest_residuals():
    """Per template, a pool of 20 over 4 templates is the 5 valid hypotheses of lowest residual
    of each template (all of a template's valid ones when it has fewer), not the 20 lowest
    overall, which here would all be template 0's."""
    rng = np.random.default_rng(2)
    H = 200
    template = np.repeat(np.arange(4), [140, 40, 17, 3])
    valid = rng.random(H) < 0.6
    metric = np.where(template == 0, 0.0, 1.0) + rng.random(H).astype(np.float32)
    loss = jnp.asarray(rng.random(H), jnp.float32)
    pool = np.asarray(init.selection_pool(jnp.asarray(valid), jnp.asarray(metric, jnp.float32),
                                          loss, 20, jnp.asarray(template), 4))
    for t in range(4):
        ok = np.flatnonzero(valid & (template == t))
        want = ok[np.argsort(metric[ok])[:5]]
        assert set(np.flatnonzero(pool & (template == t))) == set(want.tolist()), t
    assert pool.sum() == sum(min(5, int((valid & (template == t)).sum())) for t in range(4))


def test_balanced_placement_gives_every_template_its_hypotheses(setup):
    """Per-template placement: hypothesis i uses template i mod T, so each of T templates gets
    exactly H / T hypotheses (Dexonomy initialises every template with its own)."""
    _, _, frames, objs = setup
    obj = objs["builtin_box"]
    sp, sn = init.sample_surface(obj.vertices, obj.faces, 64, 0)
    T = frames.fill.shape[0]
    _, _, t_idx, slot = init.place(frames, sp, sn, jax.random.PRNGKey(3), 8, 64 * T,
                                   balanced=True)
    assert np.bincount(np.asarray(t_idx), minlength=T).tolist() == [64] * T
    np.testing.assert_array_equal(np.asarray(slot), np.asarray(t_idx))

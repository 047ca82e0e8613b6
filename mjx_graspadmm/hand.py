"""Onboarding a hand from its MJCF alone.

    python -m mjx_graspadmm.hand init HAND.xml [--out DIR] [--name NAME] [--capsules]
        [--primitives capsule|mixed] [--apertures small,mid,large,xlarge,xxlarge]
    python -m mjx_graspadmm.hand check HAND.yaml [--mjcf HAND.xml] [--png OUT.png] [--worlds N]

``init`` writes into ``DIR`` (default ``./<name>``):

* ``<name>_rerooted.xml`` when the palm is not the worldbody's child or has a wrist above it:
  the palm's subtree alone, wrist joints dropped, as the peers do;
* with ``--capsules``, ``<name>_capsules.xml``: every link's collision geometry replaced by a
  fitted capsule and the palm's by a box (:mod:`mjx_graspadmm.assets.capsule_fit`), MJX's fast
  path, or with ``--primitives mixed`` by up to two capsules or boxes per link, whichever lie
  closer (for hands built from boxes); the spec's ``validation_mjcf`` then names the original
  geometry, so validation judges the real model; ``fit.json`` has each link's fitted-surface
  deviation. Body pairs that overlap at the open pose are excluded from colliding
  (:func:`rest_overlaps`; the original then as ``<name>_collision.xml``);
* ``<name>.yaml``, the draft spec (:mod:`mjx_graspadmm.assets.hand_draft`); its header lists
  every guess to check;
* ``templates/fingertip_<k>_<aperture>.yaml``, fingertip grasps designed for the hand
  (:mod:`mjx_graspadmm.assets.fingertip_design`); ``run.templates=auto`` runs them.

``check`` loads the spec against its MJCF (every check of ``load_hand``), prints the joint limits,
the groups and candidates, the hand's self-contacts at the open pose and the MJX rate of a
batched step of ``N`` worlds (default 1,024), and draws the hand with its groups coloured and
its contact candidates as points (``--png``, default ``<spec>.png``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import yaml

from mjx_graspadmm.assets.capsule_fit import PRIMITIVES
from mjx_graspadmm.assets.hands import HandError, compile_mjcf, load_hand

GENERIC_STEMS = ("right_hand", "left_hand", "hand", "model", "scene", "scene_right",
                 "scene_left")


def default_name(xml: Path) -> str:
    """The hand's name: the MJCF's stem, or its folder's for a generic stem (right_hand.xml)."""
    if xml.stem in GENERIC_STEMS:
        return xml.resolve().parent.name + ("_left" if "left" in xml.stem else "")
    return xml.stem


def spec_text(draft, header: list[str]) -> str:
    """The draft spec as YAML under a header of comments (what was guessed, what to check)."""
    lines = [f"# {h}" for h in header] + [f"# GUESSED: {n}" for n in draft.notes]
    body = yaml.safe_dump(draft.spec, sort_keys=False, default_flow_style=None, width=100)
    return "\n".join(lines) + "\n" + body


def init(args) -> int:
    from mjx_graspadmm.assets import fingertip_design, hand_draft
    from mjx_graspadmm.assets.link_geometry import hand_layout
    from mjx_graspadmm.grasp_io import reroot_mjcf

    xml = Path(args.mjcf).resolve()
    original = compile_mjcf(xml)
    name = args.name or default_name(xml)
    out = Path(args.out or name).resolve()
    lay = hand_layout(original, str(xml))
    (out / "templates").mkdir(parents=True, exist_ok=True)
    palm = original.body(lay.palm).name
    base = xml
    if lay.above or lay.dropped_joints:
        base = reroot_mjcf(xml, palm, out / f"{name}_rerooted.xml",
                           remove_joints=lay.dropped_joints)
        print(f"re-rooted at {palm!r} (dropped bodies "
              f"{[original.body(b).name for b in lay.above]}, joints {list(lay.dropped_joints)})"
              f" -> {base}")
    model = compile_mjcf(base)
    run_xml, extra = base, {}
    if args.capsules:
        run_xml, extra = fit_capsules(model, base, out, name, args.primitives)
        model = compile_mjcf(run_xml)
    draft = hand_draft.draft_spec(model, name, os.path.relpath(run_xml, out), str(run_xml),
                                  actuation_model=original)
    draft.spec.update({"templates": "fingertip", "template_dir": "templates", **extra})
    spec_path = out / f"{name}.yaml"
    spec_path.write_text(spec_text(draft, [
        f"Draft hand spec written by `python -m mjx_graspadmm.hand init` from {xml}.",
        "Check the lines marked GUESSED below, then run `python -m mjx_graspadmm.hand check "
        f"{spec_path.name}`", "and look at its picture. Points and normals are in their "
        "body's frame (m); normals point out of the hand."]))
    load_hand(spec=spec_path)                    # the draft must load as it stands
    print(f"wrote {spec_path}")
    apertures = [a for a in fingertip_design.APERTURE_FRACTIONS
                 if not args.apertures or a[0] in args.apertures.split(",")]
    print("designing fingertip templates:")
    recs = fingertip_design.design_fingertip_templates(str(spec_path), draft.thumb,
                                                       out / "templates", apertures,
                                                       starts=args.design_starts)
    print(f"wrote {sum(r['written'] for r in recs)} templates to {out / 'templates'}")
    print(f"next: python -m mjx_graspadmm.hand check {spec_path}\n"
          f"      python -m mjx_graspadmm.run run.hand={spec_path}")
    return 0


def fit_capsules(model: mujoco.MjModel, base: Path, out: Path, name: str,
                 primitives: str = "capsule") -> tuple[Path, dict]:
    """``init --capsules``: the fitted model of ``base`` (compiled as ``model``) with its
    open-pose overlaps excluded, ``fit.json``; returns (its path, the spec entries it adds)."""
    from mjx_graspadmm.assets import capsule_fit
    from mjx_graspadmm.assets.link_geometry import hand_layout

    lay2 = hand_layout(model, str(base))
    fits = capsule_fit.fit_hand(model, lay2.palm, [lay2.palm] + [b for ch in lay2.chains
                                                                 for b in ch], primitives)
    fitted = capsule_fit.write_fitted_mjcf(base, fits, out / f"{name}_capsules.xml")
    real, artefacts = rest_overlaps(model, compile_mjcf(fitted), lay2)
    if real:
        print(f"excluded contacts between {sorted(real)} (they overlap at the open pose)")
        base = capsule_fit.write_with_excludes(base, real, out / f"{name}_collision.xml")
    if artefacts:
        print(f"excluded contacts between {sorted(artefacts)} in the fitted model only "
              "(its capsules overlap at the open pose, the original's geoms do not)")
    run_xml = capsule_fit.write_fitted_mjcf(base, fits, fitted, excludes=real | artefacts)
    report = capsule_fit.fit_report(fits)
    report["excluded_pairs"] = sorted(map(list, real))
    report["excluded_pairs_fitted_only"] = sorted(map(list, artefacts))
    (out / "fit.json").write_text(json.dumps(report, indent=2) + "\n")
    print(capsule_fit.format_report(report))
    return run_xml, {"validation_mjcf": os.path.relpath(base, out)}


def rest_overlaps(original: mujoco.MjModel, fitted: mujoco.MjModel, layout):
    """(pairs to exclude in both models, pairs to exclude in the fitted one only), body-name
    pairs, sorted within each: bodies of one finger, or a finger and the palm, that overlap at
    the open pose in the original are modelling overlaps no pose can clear (as the Menagerie
    models exclude palm-finger pairs); any pair that overlaps only in the fitted model is an
    artefact of the fit (a capsule's round end where a cylinder was flat)."""
    from mjx_graspadmm.assets.capsule_fit import rest_contacts

    palm = original.body(layout.palm).name
    own = [{original.body(b).name for b in ch} | {palm} for ch in layout.chains]
    found = {m: {tuple(sorted((a, b))) for a, b, _ in rest_contacts(m)}
             for m in (original, fitted)}
    real = {p for p in found[original] if any(set(p) <= chain for chain in own)}
    return real, found[fitted] - found[original]


def self_contacts(hand) -> list[tuple[str, str, float]]:
    """(body, body, deepest m) of the hand's self-penetrating body pairs at the open pose."""
    from mjx_graspadmm.assets.capsule_fit import rest_contacts

    return rest_contacts(hand.model())


def mjx_step_rate(hand, worlds: int, repeats: int = 3) -> float:
    """Hand-object world steps per second of the refinement's step (``mjx.step`` through
    :mod:`mjx_graspadmm.mjx_collision` at the default pair budget), vmapped over ``worlds``
    worlds of the optimisation scene (an object of 16 cube pieces, as the refiner compiles it)."""
    import jax
    from mujoco import mjx

    from mjx_graspadmm import mjx_collision
    from mjx_graspadmm.admm import Refiner
    from mjx_graspadmm.config import Config

    cfg = Config()
    ref = Refiner(hand, cfg)
    mx = ref.base
    d0 = mjx.make_data(mx)
    batch = jax.tree_util.tree_map(lambda x: jax.numpy.broadcast_to(x, (worlds,) + x.shape), d0)
    budget = mjx_collision.PairBudget.from_config(cfg.scene)
    step = jax.jit(jax.vmap(lambda m, d: mjx_collision.step(m, d, budget), in_axes=(None, 0)))
    jax.block_until_ready(step(mx, batch))
    t0 = time.perf_counter()
    for _ in range(repeats):
        batch = step(mx, batch)
    jax.block_until_ready(batch)
    return worlds * repeats / (time.perf_counter() - t0)


def check(args) -> int:
    from mjx_graspadmm.render import render_hand_pose

    hand = load_hand(spec=args.spec, mjcf=args.mjcf)
    print(f"hand {hand.name}: {hand.mjcf_path} (spec {hand.spec_path}) loads and matches")
    print("joints (deg):")
    for n, (lo, hi) in zip(hand.joint_names, np.degrees(hand.joint_ranges)):
        print(f"  {n:16s} [{lo:7.1f}, {hi:7.1f}]")
    for g, bodies in hand.groups.items():
        cands = [c for c, b in zip(hand.candidate_names, hand.candidate_bodies) if b in bodies]
        print(f"group {g}: {len(bodies)} bodies, candidates {cands}")
    pen = self_contacts(hand)
    print(f"self-contacts at the open pose: {len(pen)}"
          + "".join(f"\n  {a} - {b}: {1e3 * d:.2f} mm deep" for a, b, d in pen))
    if args.worlds:
        print(f"MJX step, {args.worlds} worlds: {mjx_step_rate(hand, args.worlds):,.0f} "
              "world-steps/s")
    png = Path(args.png or Path(hand.spec_path).with_suffix(".png"))
    model = hand.model()
    data = mujoco.MjData(model)
    q = np.clip(0.0, hand.joint_ranges[:, 0], hand.joint_ranges[:, 1])
    hand.pose(model, data, q)
    ids = [model.body(b).id for b in hand.candidate_bodies]
    pts = np.array([data.xpos[i] + data.xmat[i].reshape(3, 3) @ p
                    for i, p in zip(ids, hand.candidate_points)])
    render_hand_pose(hand, q, png, points=pts, px=480, view=(-40.0, 50.0), by_group=True)
    print(f"wrote {png} (groups coloured, contact candidates green)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mjx_graspadmm.hand", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("init", help="draft a spec, fitted model and templates from an MJCF")
    p.add_argument("mjcf")
    p.add_argument("--out", default="")
    p.add_argument("--name", default="")
    p.add_argument("--capsules", action="store_true", help="fit an MJX-friendly collision model")
    p.add_argument("--primitives", choices=PRIMITIVES, default="capsule",
                   help="with --capsules: one capsule per link (box palm), or up to two "
                   "capsules or boxes per link, whichever fits")
    p.add_argument("--apertures", default="", help="comma-separated subset of "
                   "small,mid,large,xlarge,xxlarge (default: all)")
    p.add_argument("--design-starts", type=int, default=12,
                   help="random starts of each template's least-squares design")
    p = sub.add_parser("check", help="validate a spec and draw the hand")
    p.add_argument("spec")
    p.add_argument("--mjcf", default=None)
    p.add_argument("--png", default="")
    p.add_argument("--worlds", type=int, default=1024, help="MJX timing batch (0 = skip)")
    args = ap.parse_args(argv)
    try:
        return init(args) if args.command == "init" else check(args)
    except HandError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

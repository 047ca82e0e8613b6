"""Fingertip grasp templates for any hand, designed from its spec (``hand init``).

For k = 2 (pinch: index and thumb), 3 (tripod), 4 and, on a five-fingered hand, 5 fingers: the
``<finger>_tip_pad`` candidates of the first k - 1 fingers and the thumb's, put on a sphere
(k = 2) or a cylinder (k > 2) by :class:`~mjx_graspadmm.assets.template_design.Designer`, as
the built-in Allegro's fingertip templates (``scenes/templates/design_allegro.py``), named
``fingertip_<k>_<aperture>`` like them so ``run.templates=fingertip_4`` reads the same.

The apertures scale with the hand: fractions of its reach, the open-pose length of the index
finger from its base to its pad (the Allegro's 4, 6, 9, 12 and 15 cm are 0.27 - 1.0 of its
15 cm). The design starts from a rest pose: the fingers' flexion joints (those with more travel
one way than the other) a fifth of their range flexed, the thumb's joints at mid-range. Links
closer than the design margin in that pose (a Shadow hand's fingers lie 2 - 3 mm apart) need
only stay as far apart as there (:meth:`Designer.keep_apart_as_at`).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjx_graspadmm.assets.hands import HandAsset
from mjx_graspadmm.assets.template_design import Designer, Shape, write

APERTURE_FRACTIONS = (("small", 0.27), ("mid", 0.4), ("large", 0.6), ("xlarge", 0.8),
                      ("xxlarge", 1.0))
# Links pulled towards this far apart while designing (as design_allegro.py).
DESIGN_MARGIN = 0.004
# A design whose worst contact misses the shape by more than this is not written (m).
MAX_FIT_ERROR = 0.005


def finger_joints(hand: HandAsset, model: mujoco.MjModel) -> dict[str, list[int]]:
    """Group name -> indices (into ``hand.joint_names``) of the joints on its bodies."""
    out = {}
    for g, bodies in hand.groups.items():
        ids = {model.body(b).id for b in bodies}
        out[g] = [i for i, n in enumerate(hand.joint_names) if model.jnt_bodyid[model.joint(n).id]
                  in ids]
    return out


def rest_pose(hand: HandAsset, joints_of: dict, thumb: str) -> np.ndarray:
    lo, hi = hand.joint_ranges[:, 0], hand.joint_ranges[:, 1]
    q = np.clip(0.0, lo, hi)
    flex = np.abs(hi + lo) > 0.2 * (hi - lo)            # more travel one way: a flexion joint
    sign = np.where(hi >= -lo, 1.0, -1.0)
    q = np.where(flex, q + sign * 0.2 * (hi - lo), q)
    th = joints_of[thumb]
    q[th] = 0.5 * (lo[th] + hi[th])
    return np.clip(q, lo + 0.05, hi - 0.05)


def reach(hand: HandAsset, model: mujoco.MjModel, finger: str) -> float:
    """Open-pose length (m) of ``finger`` from its base body to its tip pad."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body, p, _ = hand.candidate(f"{finger}_tip_pad")
    b = model.body(body).id
    pad = data.xpos[b] + data.xmat[b].reshape(3, 3) @ p
    chain = [model.body(n).id for n in hand.groups[finger]]
    pts = [data.xpos[c] for c in chain if c != b] + [pad]
    return float(sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def design_fingertip_templates(hand_ref: str, thumb: str, out_dir: str | Path,
                               apertures=APERTURE_FRACTIONS, starts: int = 12,
                               log=print) -> list[dict]:
    """Design and write the fingertip templates of the hand ``hand_ref`` (a spec path or
    ``MJCF:SPEC``) into ``out_dir``, each from ``starts`` random starts; returns one record
    per design (name, fit error and self-clash in mm, written or not)."""
    designer = Designer(hand_ref, margin=DESIGN_MARGIN)
    hand, model = designer.hand, designer.hand.model()
    joints_of = finger_joints(hand, model)
    fingers = [g for g in hand.groups if g not in (thumb, "palm")
               and f"{g}_tip_pad" in hand.candidate_names]
    q_rest = rest_pose(hand, joints_of, thumb)
    designer.keep_apart_as_at(q_rest)
    span = reach(hand, model, fingers[0])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    for k in range(2, min(len(fingers), 4) + 2):
        used = fingers[:k - 1]
        names = [f"{f}_tip_pad" for f in used] + [f"{thumb}_tip_pad"]
        free = np.zeros(hand.num_joints, bool)
        for f in used + [thumb]:
            free[joints_of[f]] = True
        kind = "cylinder" if k > 2 else "sphere"
        for size, frac in apertures:
            diameter = round(frac * span, 3)
            fit = designer.design(names, Shape(kind, diameter), q_rest, free, starts=starts)
            name = f"fingertip_{k}_{size}"
            ok = fit.err <= MAX_FIT_ERROR
            if ok:
                write(out, name, "fingertip", fit.q, names, used + [thumb],
                      f"{k}-finger fingertip grasp, pads on a {diameter * 100:.1f} cm {kind} "
                      f"(fit error {fit.err * 1e3:.1f} mm; designed by hand init)")
            records.append({"name": name, "diameter_m": diameter,
                            "fit_error_mm": round(fit.err * 1e3, 2),
                            "clash_mm": round(fit.clash * 1e3, 2), "written": ok})
            log(f"  {name}: {diameter * 100:.1f} cm {kind}, fit error {fit.err * 1e3:.2f} mm"
                + ("" if ok else f" > {MAX_FIT_ERROR * 1e3:.0f} mm, not written"))
    return records

"""Designs the built-in Allegro grasp templates (writes scenes/templates/allegro_right/*.yaml).

Each template is a joint pose whose chosen contact candidates (hand spec points with outward
normals) lie on a sphere of a given diameter with their normals pointing at its centre: the
fingertip pads of k fingers opposing the thumb for fingertip grasps (apertures small / mid /
large), and phalanges + palm + thumb wrapped around a cylinder for the power grasp (3+ fingers
fit a cylinder, whose axis is free, rather than a sphere). Solved by
least squares over the joint angles (within limits) and the sphere centre, from several starts.

Run from the repository root:  python scenes/templates/design_allegro.py
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import yaml
from scipy.optimize import least_squares

from mjx_graspadmm.assets.hands import load_hand

OUT = Path(__file__).resolve().parent / "allegro_right"
HAND = load_hand("allegro_right")
MODEL = HAND.model()
MODEL.geom_margin[:] = 0.004  # keep links >= 4 mm apart while designing
DATA = mujoco.MjData(MODEL)
LO, HI = HAND.joint_ranges[:, 0], HAND.joint_ranges[:, 1]


def contact_world(q, names):
    DATA.qpos[:] = q
    mujoco.mj_kinematics(MODEL, DATA)
    pts, nrm = [], []
    for n in names:
        body, p, nv = HAND.candidate(n)
        b = MODEL.body(body).id
        R = DATA.xmat[b].reshape(3, 3)
        pts.append(DATA.xpos[b] + R @ p)
        nrm.append(R @ nv)
    return np.array(pts), np.array(nrm)


def self_collision(q):
    """Depth of hand self-contact within the design margin (0 when links are >= 4 mm apart)."""
    DATA.qpos[:] = q
    mujoco.mj_forward(MODEL, DATA)
    depth = [0.004 - DATA.contact[i].dist for i in range(DATA.ncon)]
    return float(np.sqrt(np.sum(np.square(depth)))) if depth else 0.0


def _axis(angles):
    a, b = angles
    return np.array([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])


def design(names, diameter, q_init, free, seed=0, cylinder=False):
    """Joint pose putting ``names`` on a sphere (or a cylinder) of ``diameter`` with their
    normals pointing at its centre (axis), the thumb opposing the other contacts."""
    nf = int(free.sum())

    def off_centre(q, x):
        p, n = contact_world(q, names)
        c = x[nf:nf + 3]
        r = p + 0.5 * diameter * n - c
        # Opposition: the thumb (last) and the mean of the others straddle the centre.
        opposed = 0.5 * (p[-1] + p[:-1].mean(axis=0)) - c
        if cylinder:  # only the part perpendicular to the axis counts ...
            u = _axis(x[nf + 3:nf + 5])
            r = r - np.outer(r @ u, u)
            # ... normals lie across the axis, and the thumb sits level with the fingers.
            tilt = 0.5 * diameter * (n @ u)
            opposed = np.concatenate([opposed, [(p[-1] - p[:-1].mean(axis=0)) @ u], tilt])
            opposed = np.concatenate([opposed, np.zeros(-len(opposed) % 3)])
        return np.vstack([r, opposed.reshape(-1, 3)])

    rng = np.random.default_rng(seed)
    best = None
    for trial in range(12):
        q0 = q_init.copy()
        if trial:
            q0[free] = np.clip(q0[free] + rng.normal(0, 0.25, free.sum()), LO[free], HI[free])
        p, n = contact_world(q0, names)
        c0 = np.mean(p + 0.5 * diameter * n, axis=0)

        def residual(x):
            q = q_init.copy()
            q[free] = x[:nf]
            r = off_centre(q, x).ravel()
            reg = 0.02 * (q[free] - 0.5 * (LO[free] + HI[free]))  # prefer mid-range joints
            return np.concatenate([r * 100.0, reg, [300.0 * self_collision(q)]])

        # Cylinder axis starts along the line of fingers (palm-frame y in world coordinates).
        x0 = np.concatenate([q0[free], c0, [np.pi / 2, 0.0]])
        lb = np.concatenate([LO[free] + 0.05, [-1, -1, -1, -2 * np.pi, -np.pi / 2]])
        ub = np.concatenate([HI[free] - 0.05, [1, 1, 1, 2 * np.pi, np.pi / 2]])
        sol = least_squares(residual, np.clip(x0, lb, ub), bounds=(lb, ub))
        if best is None or sol.cost < best.cost:
            best = sol
    q = q_init.copy()
    q[free] = best.x[:nf]
    err = np.linalg.norm(off_centre(q, best.x), axis=1).max()
    return q, err, self_collision(q)


# Fingertip apertures (diameter of the sphere / cylinder the pads sit on). "xlarge" (12 cm)
# and "xxlarge" (15 cm) spread the hand for objects of 0.17-0.20 m half-diagonal, whose thinnest
# graspable section is often wider than the 9 cm of "large".
APERTURES = (("small", 0.04), ("mid", 0.06), ("large", 0.09), ("xlarge", 0.12),
             ("xxlarge", 0.15))

FINGER_JOINTS = {"ff": [0, 1, 2, 3], "mf": [4, 5, 6, 7], "rf": [8, 9, 10, 11],
                 "th": [12, 13, 14, 15]}
REST = np.array([0, 0.3, 0.3, 0.3] * 3 + [0.9, 0.3, 0.3, 0.3])


def write(name, category, q, contacts, groups, note):
    doc = {"name": name, "category": category,
           "joints": [round(float(v), 4) for v in q],
           "contacts": [{"candidate": c} for c in contacts],
           "required_groups": groups}
    text = f"# {note}\n" + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    (OUT / f"{name}.yaml").write_text(text)


def main():
    OUT.mkdir(exist_ok=True)
    fingers_by_k = {2: ["ff"], 3: ["ff", "mf"], 4: ["ff", "mf", "rf"]}
    for k, fingers in fingers_by_k.items():
        for size, diameter in APERTURES:
            names = [f"{f}_tip_pad" for f in fingers] + ["th_tip_pad"]
            free = np.zeros(16, bool)
            for f in fingers + ["th"]:
                free[FINGER_JOINTS[f]] = True
            shape = "cylinder" if k > 2 else "sphere"
            q, err, clash = design(names, diameter, REST, free, cylinder=k > 2)
            write(f"fingertip_{k}_{size}", "fingertip", q, names, fingers + ["th"],
                  f"{k}-finger fingertip grasp, pads on a {diameter * 100:.0f} cm {shape} "
                  f"(fit error {err * 1e3:.1f} mm)")
            print(f"fingertip_{k}_{size}: fit error {err * 1e3:.2f} mm, clash {clash * 1e3:.2f} mm")
    names = ["ff_proximal_pad", "ff_tip_pad", "mf_proximal_pad", "mf_tip_pad", "rf_proximal_pad",
             "rf_tip_pad", "th_medial_pad", "th_tip_pad", "palm_upper_mid"]
    q, err, clash = design(names, 0.08, REST, np.ones(16, bool), cylinder=True)
    write("power_cylinder", "power", q, names, ["ff", "mf", "rf", "th", "palm"],
          f"power grasp around an 8 cm cylinder: phalanges, palm and thumb (fit error "
          f"{err * 1e3:.1f} mm)")
    print(f"power_cylinder: fit error {err * 1e3:.2f} mm, clash {clash * 1e3:.2f} mm")


if __name__ == "__main__":
    main()

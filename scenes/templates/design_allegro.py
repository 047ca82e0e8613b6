"""Designs the built-in Allegro grasp templates (writes scenes/templates/allegro_right/*.yaml).

Each template is a joint pose whose chosen contact candidates (hand spec points with outward
normals) lie on a sphere of a given diameter with their normals pointing at its centre: the
fingertip pads of k fingers opposing the thumb for fingertip grasps (apertures small / mid /
large), and phalanges + palm + thumb wrapped around a cylinder for the power grasp (3+ fingers
fit a cylinder, whose axis is free, rather than a sphere). Solved by
least squares over the joint angles (within limits) and the sphere centre, from several starts
(mjx_graspadmm/assets/template_design.py, shared with design_shadow.py and `hand init`).

Run from the repository root:  python scenes/templates/design_allegro.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjx_graspadmm.assets.template_design import Designer, Shape, write

OUT = Path(__file__).resolve().parent / "allegro_right"
# Links pulled towards 4 mm apart while designing (two-sided: see template_design.Designer).
DESIGNER = Designer("allegro_right", margin=0.004)


# Fingertip apertures (diameter of the sphere / cylinder the pads sit on). "xlarge" (12 cm)
# and "xxlarge" (15 cm) spread the hand for objects of 0.17-0.20 m half-diagonal, whose thinnest
# graspable section is often wider than the 9 cm of "large".
APERTURES = (("small", 0.04), ("mid", 0.06), ("large", 0.09), ("xlarge", 0.12),
             ("xxlarge", 0.15))

FINGER_JOINTS = {"ff": [0, 1, 2, 3], "mf": [4, 5, 6, 7], "rf": [8, 9, 10, 11],
                 "th": [12, 13, 14, 15]}
REST = np.array([0, 0.3, 0.3, 0.3] * 3 + [0.9, 0.3, 0.3, 0.3])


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
            fit = DESIGNER.design(names, Shape(shape, diameter), REST, free)
            write(OUT, f"fingertip_{k}_{size}", "fingertip", fit.q, names, fingers + ["th"],
                  f"{k}-finger fingertip grasp, pads on a {diameter * 100:.0f} cm {shape} "
                  f"(fit error {fit.err * 1e3:.1f} mm)")
            print(f"fingertip_{k}_{size}: fit error {fit.err * 1e3:.2f} mm, "
                  f"clash {fit.clash * 1e3:.2f} mm")
    names = ["ff_proximal_pad", "ff_tip_pad", "mf_proximal_pad", "mf_tip_pad", "rf_proximal_pad",
             "rf_tip_pad", "th_medial_pad", "th_tip_pad", "palm_upper_mid"]
    fit = DESIGNER.design(names, Shape("cylinder", 0.08), REST, np.ones(16, bool))
    write(OUT, "power_cylinder", "power", fit.q, names, ["ff", "mf", "rf", "th", "palm"],
          f"power grasp around an 8 cm cylinder: phalanges, palm and thumb (fit error "
          f"{fit.err * 1e3:.1f} mm)")
    print(f"power_cylinder: fit error {fit.err * 1e3:.2f} mm, clash {fit.clash * 1e3:.2f} mm")


if __name__ == "__main__":
    main()

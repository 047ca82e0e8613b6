"""Designs the project's Shadow hand grasp templates, one per type of the Feix GRASP taxonomy
(writes scenes/templates/shadow_right/<feix number>_<Type_Name>.yaml and a picture of each,
pictures/<name>.png).

Each type names the hand parts that touch the object (the fingers and links Feix et al. and
Dexonomy's annotations use for it: wraps on the phalanges and the palm, pinches on the
fingertip pads or their ends, side grips on the radial / ulnar sides of the middle and distal
phalanges, given as explicit points) and the object they close on (a sphere or a cylinder of
a typical size). The pose comes from the least-squares design of mjx_graspadmm/assets/template_design.py:
every contact on the object's surface with its normal pointing at the centre (across the axis
of a cylinder), the thumb opposing the fingers where the type opposes them, no link inside the
object, the links >= 2 mm apart, and J1 = J2 on every finger (one tendon drives them). On balls
the finger contacts may roll round their links (explicit points on the capsules):
a pad's normal turns only in its finger's flexion plane, so fingertips side by side cannot all
face one centre with their pad centres.
The fingers a type does not use keep a rest pose (slightly flexed, or curled into the palm for
the side grips); the joints of the others are solved for.

Run from the repository root:  python scenes/templates/design_shadow.py [NAME ...]
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import trimesh

from mjx_graspadmm.render import render_hand_pose
from mjx_graspadmm.assets.template_design import Designer, Shape, write

OUT = Path(__file__).resolve().parent / "shadow_right"
DESIGNER = Designer("shadow_right", margin=0.002, one_sided=True)
HAND = DESIGNER.hand
FOUR = ("ff", "mf", "rf", "lf")
FINGERS = FOUR + ("th",)
FINGER_JOINTS = {f: [j for j, n in enumerate(HAND.joint_names)
                     if n.startswith(f"rh_{f.upper()}")] for f in FINGERS}

OPPOSED = (0.3, 1.0, 0.0, 0.0, 0.3)  # thumb (THJ5 ... THJ1) turned under the fingers
ADDUCTED = (0.0, 0.2, 0.0, 0.0, 0.2)  # thumb near the palm's plane, not opposing


def start_pose(moving, flex, curled=(), thumb=OPPOSED):
    """The pose a design starts from: the ``moving`` fingers at J3, J2 = J1 = ``flex``, the
    ``curled`` ones folded to 1.1 rad, the rest slightly flexed (0.3), the thumb at ``thumb``."""
    q = np.zeros(HAND.num_joints)
    for f in FOUR:
        j3, j21 = flex if f in moving else (1.1, 1.1) if f in curled else (0.3, 0.3)
        q[FINGER_JOINTS[f][-3:]] = (j3, j21, j21)
    q[FINGER_JOINTS["th"]] = thumb
    return q


def side(finger, link, sign):
    """Explicit contact on the radial (``sign`` +1, the thumb's side: local +x) or ulnar (-1)
    side of a finger's middle or distal link, at its mid-length."""
    r, z = (0.009, 0.0125) if link == "middle" else (0.008, 0.016)
    return {"body": f"rh_{finger}{link}", "point": [sign * r, 0.0, z],
            "normal": [float(sign), 0.0, 0.0]}


@dataclasses.dataclass(frozen=True)
class GraspType:
    """One Feix type: contacts (the opposing one last), the object, the fingers that move."""

    name: str
    category: str
    contacts: tuple
    shape: Shape
    moving: tuple[str, ...]
    note: str
    oppose: float = 1.0
    level: bool = True
    flex: tuple[float, float] = (1.2, 0.3)  # start of the moving fingers (J3, J2 = J1)
    curled: tuple[str, ...] = ()
    thumb: tuple[float, ...] = OPPOSED
    axis0: tuple[float, float] = (0.0, 0.0)  # cylinder axis to start from: across the fingers
    roll: bool = False  # finger contacts may roll round their links (explicit points)

    @property
    def q_init(self):
        return start_pose(self.moving, self.flex, self.curled, self.thumb)


def pads(fingers, *links):
    """Candidate names ``<finger>_<link>`` for every finger and link."""
    return tuple(f"{f}_{link}" for f in fingers for link in links)


WRAP = pads(FOUR, "proximal_pad", "middle_pad", "tip_pad")
POWER = (0.8, 0.8)

TYPES = (
    # ---- power: the palm and the phalanges wrap the object
    GraspType("1_Large_Diameter", "power",
              WRAP + ("th_middle_pad", "th_tip_pad", "palm_upper_mid"),
              Shape("cylinder", 0.07, 0.14), FINGERS, "phalanges, palm and thumb around a 7 cm "
              "cylinder", oppose=False, level=False, flex=POWER),
    GraspType("2_Small_Diameter", "power",
              WRAP + ("th_middle_pad", "palm_upper_mid"),
              Shape("cylinder", 0.03, 0.14), FINGERS, "fingers wrapped round a 3 cm cylinder "
              "against the palm, the thumb closing over it", oppose=False, level=False,
              flex=POWER),
    GraspType("3_Medium_Wrap", "power",
              WRAP + ("th_tip_pad", "palm_upper_mid"),
              Shape("cylinder", 0.05, 0.14), FINGERS, "fingers and palm round a 5 cm cylinder, "
              "the thumb tip on it", oppose=False, level=False, flex=POWER),
    GraspType("4_Adducted_Thumb", "power",
              pads(FOUR, "middle_pad", "tip_pad") + ("th_middle_pad", "palm_upper_mid"),
              Shape("cylinder", 0.045, 0.14), FINGERS, "fingers and palm round a 4.5 cm "
              "cylinder, the adducted thumb along it", oppose=False, level=False,
              flex=POWER, thumb=ADDUCTED),
    GraspType("5_Light_Tool", "power",
              pads(FOUR, "proximal_pad", "middle_pad") + ("th_middle_pad", "th_tip_pad",
                                                          "palm_upper_mid"),
              Shape("cylinder", 0.025, 0.14), FINGERS, "proximal and middle phalanges round "
              "a 2.5 cm handle against the palm, the adducted thumb along it", oppose=False,
              level=False, flex=POWER, thumb=ADDUCTED),
    GraspType("11_Power_Sphere", "power",
              pads(FOUR, "middle_pad", "tip_pad") + ("th_tip_pad", "palm_upper_mid"),
              Shape("sphere", 0.08), FINGERS, "middle phalanges, tips, thumb and palm on an "
              "8 cm ball", oppose=False, flex=POWER, roll=True),
    # ---- intermediate: side opposition
    GraspType("16_Lateral", "intermediate", (side("ff", "middle", 1), "th_tip_pad"),
              Shape("sphere", 0.015), ("ff", "th"), "thumb pad against the radial side of the "
              "flexed index (a 1.5 cm object)", curled=("mf", "rf", "lf")),
    GraspType("20_Writing_Tripod", "intermediate",
              ("ff_tip_pad", side("mf", "distal", 1), "th_tip_pad"),
              Shape("cylinder", 0.01, 0.08), ("ff", "mf", "th"), "a 1 cm pen between the "
              "index and thumb pads, on the radial side of the middle finger's tip",
              curled=("rf", "lf"), axis0=(np.pi / 2, -0.6)),
    GraspType("23_Adduction_Grip", "intermediate",
              (side("ff", "middle", -1), side("ff", "distal", -1), side("mf", "middle", 1),
               side("mf", "distal", 1)),
              Shape("cylinder", 0.012, 0.08), ("ff", "mf"), "a 1.2 cm rod between the sides of "
              "the index and middle fingers", oppose=False, level=False,
              curled=("rf", "lf"), thumb=ADDUCTED, axis0=(np.pi / 2, 0.0)),
    GraspType("25_Lateral_Tripod", "intermediate",
              ("ff_tip_pad", side("mf", "middle", 1), "th_tip_pad"),
              Shape("sphere", 0.025), ("ff", "mf", "th"), "thumb pad against the radial side "
              "of the middle finger, the index tip on top (a 2.5 cm object)",
              curled=("rf", "lf")),
    # ---- precision: pad opposition of the fingertips and the thumb
    GraspType("6_Prismatic_4_Finger", "precision", pads(FOUR, "tip_pad") + ("th_tip_pad",),
              Shape("cylinder", 0.05, 0.14), FINGERS, "four fingertips against the thumb on a "
              "5 cm cylinder"),
    GraspType("7_Prismatic_3_Finger", "precision", pads(FOUR[:3], "tip_pad") + ("th_tip_pad",),
              Shape("cylinder", 0.045, 0.14), ("ff", "mf", "rf", "th"), "three fingertips "
              "against the thumb on a 4.5 cm cylinder"),
    GraspType("8_Prismatic_2_Finger", "precision", pads(FOUR[:2], "tip_pad") + ("th_tip_pad",),
              Shape("cylinder", 0.04, 0.14), ("ff", "mf", "th"), "two fingertips against the "
              "thumb on a 4 cm cylinder"),
    GraspType("9_Palmar_Pinch", "precision", ("ff_tip_pad", "th_tip_pad"),
              Shape("sphere", 0.03), ("ff", "th"), "index and thumb pads on a 3 cm object"),
    GraspType("12_Precision_Disk", "precision", pads(FOUR, "tip_pad") + ("th_tip_pad",),
              Shape("sphere", 0.10), FINGERS, "five fingertips spread round a 10 cm disk "
              "(its rim taken as a 10 cm ball)",
              oppose=0.3, roll=True),
    GraspType("13_Precision_Sphere", "precision", pads(FOUR, "tip_pad") + ("th_tip_pad",),
              Shape("sphere", 0.07), FINGERS, "five fingertips on a 7 cm ball", oppose=0.3,
              roll=True),
    GraspType("14_Tripod", "precision", pads(FOUR[:2], "tip_pad") + ("th_tip_pad",),
              Shape("sphere", 0.04), ("ff", "mf", "th"), "index, middle and thumb pads on a "
              "4 cm ball", roll=True),
    GraspType("24_Tip_Pinch", "precision", ("ff_tip_end", "th_tip_end"),
              Shape("sphere", 0.01), ("ff", "th"), "index and thumb tip ends on a 1 cm object"),
    GraspType("27_Quadpod", "precision", pads(FOUR[:3], "tip_pad") + ("th_tip_pad",),
              Shape("sphere", 0.05), ("ff", "mf", "rf", "th"), "index, middle, ring and thumb "
              "pads on a 5 cm ball", roll=True),
)


def object_mesh(shape: Shape, fit):
    """World mesh (vertices, faces) of the object a template was designed around."""
    if shape.kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=shape.diameter / 2)
    else:
        mesh = trimesh.creation.cylinder(radius=shape.diameter / 2, height=shape.length,
                                         sections=24)
        mesh.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], fit.axis))
    return np.asarray(mesh.vertices) + fit.centre, np.asarray(mesh.faces)


def design_type(t: GraspType, seed=0):
    """Design one type: writes its template and its picture; returns the fit."""
    free = np.zeros(HAND.num_joints, bool)
    for f in t.moving:
        free[FINGER_JOINTS[f]] = True
    bodies = [c["body"] if isinstance(c, dict) else HAND.candidate(c)[0] for c in t.contacts]
    # Rolling keeps a point on its link's capsule (each finger link's runs along its z axis).
    roll = [i for i, b in enumerate(bodies) if t.roll and b not in ("rh_palm", "rh_lfmetacarpal")]
    fit = DESIGNER.design(list(t.contacts), t.shape, t.q_init, free, seed=seed, oppose=t.oppose,
                          level=t.level, clearance=True, axis0=t.axis0, starts=10,
                          spread=0.35, max_nfev=400, roll=roll)
    groups = []
    for b in bodies:
        if HAND.group_of_body(b) not in groups:
            groups.append(HAND.group_of_body(b))
    write(OUT, t.name, t.category, fit.q, fit.contacts, groups,
          f"Feix {t.name.split('_')[0]} ({t.category}): {t.note} (fit error {fit.err * 1e3:.1f} "
          f"mm; written by design_shadow.py)")
    points, _ = DESIGNER.contact_world(fit.q, fit.contacts)
    (OUT / "pictures").mkdir(exist_ok=True)
    render_hand_pose(HAND, fit.q, OUT / "pictures" / f"{t.name}.png", points, px=320,
                     object_mesh=object_mesh(t.shape, fit))
    return fit


def main(names=()):
    OUT.mkdir(exist_ok=True)
    for t in TYPES:
        if names and t.name not in names:
            continue
        fit = design_type(t)
        print(f"{t.name}: fit error {fit.err * 1e3:.2f} mm, clash {fit.clash * 1e3:.2f} mm, "
              f"object penetration {fit.depth * 1e3:.2f} mm", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

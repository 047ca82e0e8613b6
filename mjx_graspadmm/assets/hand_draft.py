"""A draft hand spec from an MJCF alone (``python -m mjx_graspadmm.hand init``).

What it reads off the model, and how (each guess is listed in :attr:`Draft.notes`, which the
written YAML repeats so the user can check it):

* root body and joints: the palm is the first body with two or more jointed child chains
  (:func:`~mjx_graspadmm.assets.link_geometry.hand_layout`); the joints below it, in qpos order.
* groups: one per finger chain, named by the common prefix of its body names (``if_bs``,
  ``if_px`` -> ``if``); the thumb is the group named ``th*`` or, failing that, the chain whose
  base lies farthest from the others'.
* contact candidates, on the collision surface with its outward normals (ray casts against
  :func:`~mjx_graspadmm.assets.link_geometry.body_surface`): ``<group>_tip_pad`` on each tip
  link's palmar side, ``PAD_SETBACK`` behind its far end, and a 2 x 3 grid ``palm_<row>_<col>``
  on the palm's front face. The palmar side is the way a fingertip moves when its last joint
  flexes (the joint's longer travel from 0), found at the open pose (every joint at 0, clipped
  to its range); the palm's front is the mean of that over the fingers other than the thumb.
* actuation: J1+J2-style couplings from actuators on fixed tendons of unit coefficients, the
  actuators' force limit when all share one, whether their targets are clipped, and their
  position and velocity gains when all are position servos of one kp and one kv > 0: a gain
  tuned with its damping, which DexGraspBench keeps (it evaluates LEAP with the Menagerie's own
  kp 3, kv 0.01); a bare kp it overrides (the Menagerie Allegro's 1 is 5 in its Allegro file),
  so that one is left to ``scene.eval_kp``.
"""

from __future__ import annotations

import dataclasses
import os

import mujoco
import numpy as np

from mjx_graspadmm.assets.hands import HandError
from mjx_graspadmm.assets.link_geometry import body_pose, body_surface, hand_layout

# How far behind the far end of a tip link its pad candidate lies (m): the middle of a
# fingertip pad, about where a human or robot fingertip touches in a pinch.
PAD_SETBACK = 0.010
# The palm grid: row heights as fractions of the palm's extent towards the fingers (upper, lower).
PALM_ROWS = {"upper": 0.75, "lower": 0.35}
# A palm hit counts only on a face within this angle of the palm's front (cosine).
MIN_FRONT_COSINE = 0.7


@dataclasses.dataclass(frozen=True)
class Draft:
    """spec: the hand-spec mapping (keys of :data:`~mjx_graspadmm.assets.hands.SPEC_KEYS`);
    thumb: its group name; notes: what was guessed, one line each."""

    spec: dict
    thumb: str
    notes: tuple[str, ...]


def open_pose(model: mujoco.MjModel) -> np.ndarray:
    """(nq,) every hinge and slide joint at 0, clipped to its range."""
    q = np.zeros(model.nq)
    for j in range(model.njnt):
        if model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-np.inf, np.inf)
            q[model.jnt_qposadr[j]] = np.clip(0.0, lo, hi)
    return q


def flexion_sign(model: mujoco.MjModel, j: int) -> float:
    """+1 when joint ``j`` travels farther positive than negative from 0 (its flexion side)."""
    lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-1.0, 1.0)
    return 1.0 if hi >= -lo else -1.0


def _common_prefix(names) -> str:
    return os.path.commonprefix(list(names))


def group_names(model, chains) -> list[str]:
    """Per chain: its bodies' common name prefix, less the prefix all chains share (``rh_``),
    stripped of ``_``; ``finger<i>`` where that leaves nothing or a duplicate."""
    prefixes = [_common_prefix([model.body(b).name for b in ch]) for ch in chains]
    shared = _common_prefix(prefixes) if len(prefixes) > 1 else ""
    out = []
    for i, p in enumerate(prefixes):
        name = p[len(shared):].strip("_") or p.strip("_")
        out.append(name if name and name not in out and name != "palm" else f"finger{i}")
    return out


def _thumb(names, bases) -> tuple[int, str]:
    named = [i for i, n in enumerate(names) if n.lower().startswith("th")]
    if len(named) == 1:
        return named[0], f"thumb: group {names[named[0]]!r} (by its name)"
    far = [np.linalg.norm(b - np.delete(bases, i, 0).mean(0)) for i, b in enumerate(bases)]
    i = int(np.argmax(far))
    return i, (f"thumb: group {names[i]!r}, the finger whose base lies farthest from the "
               "others' (no group is named th*); CHECK")


def _first_hit(mesh, origin, direction):
    """(point, outward face normal) of the first hit of a ray on ``mesh``, or None."""
    loc, _, tri = mesh.ray.intersects_location([origin], [direction])
    if not len(loc):
        return None
    k = int(np.argmin((loc - origin) @ direction))
    return loc[k], mesh.face_normals[tri[k]]


def _to_body(T: np.ndarray, v: np.ndarray, point: bool) -> np.ndarray:
    return T[:3, :3].T @ (v - T[:3, 3] if point else v)


def long_axis(mesh, anchor: np.ndarray) -> np.ndarray:
    """Unit principal axis of a link's surface (area-weighted samples), pointing away from
    ``anchor`` (its joint)."""
    pts = mesh.sample(2000, seed=0)
    c = pts - pts.mean(0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    return axis if (mesh.centroid - anchor) @ axis >= 0 else -axis


def tip_pad(model, data, chain, joint: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tip-body-frame pad point, its outward normal, the world palmar direction) of a chain's
    tip link, flexed by ``joint``; see the module docstring."""
    tip = chain[-1]
    mesh = body_surface(model, tip)
    if mesh is None:
        raise HandError(f"tip body {model.body(tip).name!r} has no collision geometry")
    T = body_pose(data, tip)
    centre_w = T[:3, :3] @ mesh.centroid + T[:3, 3]
    anchor_w = data.xanchor[joint]
    v_w = flexion_sign(model, joint) * np.cross(data.xaxis[joint], centre_w - anchor_w)
    anchor = _to_body(T, anchor_w, True)
    axis = long_axis(mesh, anchor)
    n = _to_body(T, v_w, False)
    n -= (n @ axis) * axis
    n /= np.linalg.norm(n)
    s = (mesh.vertices - anchor) @ axis
    s_pad = max(s.max() - PAD_SETBACK, s.min() + 0.5 * (s.max() - s.min()))
    line = mesh.centroid + (s_pad - (mesh.centroid - anchor) @ axis) * axis
    hit = _first_hit(mesh, line + n, -n)
    if hit is None:
        raise HandError(f"tip body {model.body(tip).name!r}: no surface on its palmar side")
    return hit[0], hit[1], v_w / np.linalg.norm(v_w)


def palm_grid(model, data, palm, front_w, bases_w, index_w):
    """{name: (palm-frame point, normal)} of the palm grid (see the module docstring)."""
    mesh = body_surface(model, palm)
    if mesh is None:
        return {}
    T = body_pose(data, palm)
    n = _to_body(T, front_w, False)
    bases = np.array([_to_body(T, b, True) for b in bases_w])
    up = bases.mean(0) - mesh.centroid
    up -= (up @ n) * n
    up /= np.linalg.norm(up)
    side = np.cross(n, up)
    if (_to_body(T, index_w, True) - bases.mean(0)) @ side < 0:
        side = -side                      # "left" is the index side, as the Allegro's spec
    u, w = mesh.vertices @ up, mesh.vertices @ side
    wb = bases @ side
    cols = {"left": wb.max(), "mid": 0.5 * (wb.max() + wb.min()), "right": wb.min()}
    out = {}
    for row, frac in PALM_ROWS.items():
        for col, wc in cols.items():
            wc = np.clip(wc, w.min() + 0.005, w.max() - 0.005)
            uc = u.min() + frac * (u.max() - u.min())
            across = mesh.centroid - (mesh.centroid @ up) * up - (mesh.centroid @ side) * side
            origin = across + uc * up + wc * side + n
            hit = _first_hit(mesh, origin, -n)
            if hit is not None and hit[1] @ n >= MIN_FRONT_COSINE:
                out[f"palm_{row}_{col}"] = hit
    return out


def draft_actuation(model: mujoco.MjModel, joints) -> dict | None:
    """The spec's ``actuation`` section from the model's actuators, None for one position
    actuator per joint with clipped targets and no force limit (the default)."""
    couplings, force, clipped = [], set(), []
    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON:
            t = model.actuator_trnid[a, 0]
            adr, num = model.tendon_adr[t], model.tendon_num[t]
            js = [model.wrap_objid[k] for k in range(adr, adr + num)
                  if model.wrap_type[k] == mujoco.mjtWrap.mjWRAP_JOINT]
            coef = model.wrap_prm[adr:adr + num]
            names = [model.joint(j).name for j in js]
            if len(js) == num and np.allclose(coef, 1.0) and set(names) <= set(joints):
                couplings.append(sorted(names, key=joints.index))
        if model.actuator_forcelimited[a]:
            force.add(float(np.abs(model.actuator_forcerange[a]).max()))
        clipped.append(bool(model.actuator_ctrllimited[a]))
    out = {}
    gains = position_gains(model)
    if gains is not None and gains[1] > 0:
        out["kp"], out["kv"] = gains
    if couplings:
        out["couplings"] = couplings
    if len(force) == 1:
        out["forcerange"] = force.pop()
    if clipped and not all(clipped):
        out["ctrl_limited"] = False
    return out or None


def position_gains(model: mujoco.MjModel) -> tuple[float, float] | None:
    """(kp, kv) when every actuator is a position servo (MuJoCo's ``<position>``: fixed gain
    kp, affine bias -kp q - kv qdot) and all share one kp and one kv, else None."""
    if model.nu == 0:
        return None
    kp, bias = model.actuator_gainprm[:, 0], model.actuator_biasprm[:, :3]
    servo = ((model.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED)
             & (model.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)
             & (kp > 0) & np.isclose(bias[:, 0], 0.0) & np.isclose(bias[:, 1], -kp))
    kv = -bias[:, 2]
    if not servo.all() or np.ptp(kp) > 1e-9 * kp.max() or np.ptp(kv) > 1e-12 or kv[0] < 0:
        return None
    return float(kp[0]), float(kv[0]) + 0.0   # + 0.0: no -0.0 in the YAML


def draft_spec(model: mujoco.MjModel, name: str, mjcf: str, where: str,
               actuation_model: mujoco.MjModel | None = None) -> Draft:
    """The draft spec of ``model`` (its palm must already be the worldbody's child: see
    :func:`~mjx_graspadmm.grasp_io.reroot_mjcf`); ``mjcf`` the spec's ``mjcf`` entry;
    ``actuation_model`` the model whose actuators to read (the original, before re-rooting
    dropped them; default ``model``)."""
    lay = hand_layout(model, where)
    if lay.above or lay.dropped_joints:
        raise HandError(f"{where}: the palm {model.body(lay.palm).name!r} is not the root "
                        "(re-root the model first)")
    data = mujoco.MjData(model)
    data.qpos[:] = open_pose(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    names = group_names(model, lay.chains)
    bases = np.array([data.xpos[ch[0]] for ch in lay.chains])
    ti, thumb_note = _thumb(names, bases)
    notes = [f"root_body: {model.body(lay.palm).name!r}, the first body with two or more "
             "jointed child chains",
             f"groups: {len(names)} fingers from the kinematic tree ({', '.join(names)}), "
             "named by their bodies' common prefix", thumb_note]
    cands, fronts = {}, []
    for i, (g, ch, js) in enumerate(zip(names, lay.chains, lay.chain_joints)):
        if not js:
            raise HandError(f"{where}: finger chain {g!r} has no joint")
        p, nrm, v_w = tip_pad(model, data, ch, js[-1])
        cands[f"{g}_tip_pad"] = (model.body(ch[-1]).name, p, nrm)
        if i != ti:
            fronts.append(v_w)
    front = np.mean(fronts, 0)
    front /= np.linalg.norm(front)
    index = next(i for i in range(len(names)) if i != ti)
    others = [b for i, b in enumerate(bases) if i != ti]
    grid = palm_grid(model, data, lay.palm, front, others, bases[index])
    palm = model.body(lay.palm).name
    cands.update({k: (palm, p, nrm) for k, (p, nrm) in grid.items()})
    notes.append(f"contact_candidates: a pad on each tip link's palmar side (the way its "
                 f"last joint flexes it), {len(grid)} on the palm's front; CHECK the picture "
                 "of `hand check`")
    joints = [model.joint(j).name for j in range(model.njnt)
              if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
    spec = {"name": name, "mjcf": mjcf, "root_body": palm, "templates": "",
            "joints": joints,
            "groups": {**{g: [model.body(b).name for b in ch] for g, ch in zip(names, lay.chains)},
                       "palm": [palm]},
            "contact_candidates": {k: {"body": b, "point": _r(p), "normal": _r(n, 6)}
                                   for k, (b, p, n) in cands.items()}}
    act = draft_actuation(actuation_model or model, joints)
    if act:
        spec["actuation"] = act
        notes.append(f"actuation: {act} from the model's actuators")
    return Draft(spec=spec, thumb=names[ti], notes=tuple(notes))


def _r(v, digits: int = 5) -> list[float]:
    return [round(float(x), digits) + 0.0 for x in v]

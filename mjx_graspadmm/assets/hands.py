"""Hands: an MJCF model plus a hand spec YAML, checked against each other.

A hand spec names the root body (which gets a free joint in every scene), the actuated joints in
qpos order, body groups (fingers and palm; templates require groups to touch), and contact
candidates: named points with outward normals in their body's frame. An optional ``actuation``
section says how the real hand drives its joints in the evaluation scene (:class:`Actuation`);
an optional ``templates`` entry names the hand's default templates (``run.templates=auto``).
Any MJCF + spec pair works,
no code changes; :func:`load_hand` rejects a spec that does not match its MJCF with a
:class:`HandError` naming the file and the bad entry.

Built-in hands live in ``scenes/hands/<name>.xml`` + ``<name>.yaml``.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np
from mjx_graspadmm.assets.geom_primitives import is_collision_geom, primitive_sdf
from mjx_graspadmm.fileio import read_yaml

SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
HANDS_DIR = SCENES_DIR / "hands"

# Candidate points farther than this from their body's collision geometry are rejected.
DEFAULT_POINT_TOLERANCE = 2e-3
# The CPU demo's object size when the spec names none: the middle of the paper's six sizes.
DEFAULT_DEMO_SIZE = 0.1


class HandError(ValueError):
    """The hand MJCF or its spec is invalid; the message names the file and the entry."""


@dataclasses.dataclass(frozen=True)
class Actuation:
    """How the evaluation scene drives the hand (spec section ``actuation``; the optimisation
    scene always gives each joint its own position actuator).

    couplings: joint-index tuples driven by one position actuator on the sum of their angles
      (a fixed tendon with coefficient 1, as the Shadow hand's J1 + J2 of each finger in the
      MuJoCo Menagerie model and in DexGraspBench's evaluator); every other joint has its own.
    forcerange: |actuator force| limit (N·m), None = unlimited. DexGraspBench's Shadow hand
      file sets 3; its Allegro file sets none.
    ctrl_limited: targets clipped to the joint ranges (sum of the ranges for a coupling), as
      the Allegro file's ``ctrlrange``; DexGraspBench's Shadow file sets no ``ctrlrange``.
    kp: position gain of every actuator (N·m/rad), None = ``scene.eval_kp``. DexGraspBench
      drives each hand with its MJCF's own actuators: kp 5 in its Allegro and Shadow files,
      the MuJoCo Menagerie LEAP hand's own kp 3 for LEAP.
    kv: velocity gain of every actuator (N·m·s/rad): the Menagerie LEAP's 0.01; 0 = none.
    """

    couplings: tuple[tuple[int, ...], ...] = ()
    forcerange: float | None = None
    ctrl_limited: bool = True
    kp: float | None = None
    kv: float = 0.0


# One actuator per joint, targets clipped to the joint ranges, no force limit.
PER_JOINT = Actuation()


@dataclasses.dataclass(frozen=True, eq=False)
class HandAsset:
    """A hand ready for scene building.

    Attributes:
      name: hand name.
      mjcf_path, spec_path: absolute source paths.
      root_body: body that carries the free joint in the scenes.
      joint_names: (nj,) actuated joints in qpos order.
      joint_ranges: (nj, 2) joint limits in radians.
      body_names: every body of the hand (root first, MJCF order).
      groups: group name -> body names (fingers and palm).
      candidate_names: (C,) contact-candidate names.
      candidate_bodies: (C,) body name of each candidate.
      candidate_points: (C, 3) points in their body frame (m).
      candidate_normals: (C, 3) unit outward normals in their body frame.
      actuation: how the evaluation scene drives the joints.
      default_templates: the ``run.templates`` that ``auto`` stands for (spec key
        ``templates``: name prefixes of the hand's built-in templates, "" = all of them).
      demo_size: the object size (m, bounding-box half-diagonal) of the CPU demo profile
        (``run.scale=auto``; spec key ``demo_size``, default 0.1): a size the hand's default
        templates were designed for.
      template_dir: the folder of the hand's own templates (spec key ``template_dir``, relative
        to the spec; default ``scenes/templates/<name>``).
      validation_mjcf: the model validation judges on when ``validate.hand_mjcf`` is ""
        (spec key ``validation_mjcf``, relative to the spec; None = this hand's own MJCF):
        ``hand init --capsules`` points it at the original collision geometry.
    """

    name: str
    mjcf_path: Path
    spec_path: Path
    root_body: str
    joint_names: tuple[str, ...]
    joint_ranges: np.ndarray
    body_names: tuple[str, ...]
    groups: Mapping[str, tuple[str, ...]]
    candidate_names: tuple[str, ...]
    candidate_bodies: tuple[str, ...]
    candidate_points: np.ndarray
    candidate_normals: np.ndarray
    actuation: Actuation = PER_JOINT
    default_templates: str = ""
    demo_size: float = DEFAULT_DEMO_SIZE
    template_dir: Path | None = None
    validation_mjcf: Path | None = None

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def group_of_body(self, body: str) -> str | None:
        """The finger group ``body`` belongs to (None: palm or an unlisted link)."""
        for g, bodies in self.groups.items():
            if body in bodies:
                return g
        return None

    def body_groups(self, group_names) -> list[int]:
        """Per body of ``body_names``: the index of its group in ``group_names`` (-1: none)."""
        return [group_names.index(self.group_of_body(b)) if self.group_of_body(b) is not None
                else -1 for b in self.body_names]

    def candidate(self, name: str) -> tuple[str, np.ndarray, np.ndarray]:
        """(body, point, normal) of a named contact candidate."""
        try:
            i = self.candidate_names.index(name)
        except ValueError:
            raise KeyError(f"hand {self.name}: unknown contact candidate {name!r}") from None
        return self.candidate_bodies[i], self.candidate_points[i], self.candidate_normals[i]

    def model(self) -> mujoco.MjModel:
        """The hand alone (fixed base) compiled from its MJCF."""
        return mujoco.MjModel.from_xml_path(str(self.mjcf_path))

    def pose(self, model: mujoco.MjModel, data: mujoco.MjData, joints) -> None:
        """Forward kinematics of :meth:`model` at ``joints`` (spec order; the root body at its
        MJCF pose): body and geom poses in ``data``."""
        data.qpos[:] = 0
        for j, name in enumerate(self.joint_names):
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = joints[j]
        mujoco.mj_kinematics(model, data)


def builtin_hands() -> list[str]:
    return sorted(p.stem for p in HANDS_DIR.glob("*.yaml"))


def resolve_hand(hand: str) -> tuple[Path, Path]:
    """``name`` of a built-in hand, or ``path/to/hand.xml:path/to/spec.yaml``, or a spec path."""
    if ":" in hand:
        mjcf, spec = hand.split(":", 1)
        return Path(mjcf), Path(spec)
    if hand.endswith((".yaml", ".yml")):
        return None, Path(hand)  # type: ignore[return-value]
    spec = HANDS_DIR / f"{hand}.yaml"
    if not spec.is_file():
        raise HandError(f"hand {hand!r}: not a built-in hand (known: {builtin_hands()}) "
                        "and not 'MJCF:SPEC' paths")
    return None, spec  # type: ignore[return-value]


# The keys a hand spec may have (any other is a typo, reported before anything is loaded).
SPEC_KEYS = {"name", "mjcf", "root_body", "joints", "groups", "contact_candidates",
             "point_tolerance", "actuation", "templates", "demo_size", "template_dir",
             "validation_mjcf"}
ACTUATION_KEYS = {"couplings", "forcerange", "ctrl_limited", "kp", "kv"}


def _read_spec(spec_path: Path) -> dict:
    """The spec mapping, with no unknown key."""
    raw = read_yaml(spec_path, HandError, "hand spec")
    if not isinstance(raw, dict):
        raise HandError(f"hand spec {spec_path}: expected a mapping")
    unknown = set(raw) - SPEC_KEYS
    if unknown:
        raise HandError(f"hand spec {spec_path}: unknown keys {sorted(unknown)}")
    return raw


def _need(raw: dict, key: str, spec_path: Path):
    if key not in raw:
        raise HandError(f"hand spec {spec_path}: missing key {key!r}")
    return raw[key]


def compile_mjcf(mjcf_path: Path, spec_path: Path | None = None) -> mujoco.MjModel:
    """The compiled hand MJCF, or a :class:`HandError` naming the file (and the spec naming it)."""
    if not mjcf_path.is_file():
        where = f" (from spec {spec_path})" if spec_path else ""
        raise HandError(f"hand MJCF {mjcf_path}: file not found{where}")
    try:
        return mujoco.MjModel.from_xml_path(str(mjcf_path))
    except Exception as exc:  # mujoco raises ValueError with the parser message
        raise HandError(f"hand MJCF {mjcf_path}: does not compile ({exc})") from exc


def _hand_bodies(model: mujoco.MjModel, body_ids: dict, root: str, where: str) -> list[str]:
    """The bodies under ``root``, which must be a free-joint-less child of the worldbody (the
    scenes give it their own free joint)."""
    if root not in body_ids:
        raise HandError(f"{where}: root_body {root!r} is not a body of the MJCF")
    if model.body_parentid[body_ids[root]] != 0:
        raise HandError(f"{where}: root_body {root!r} must be a direct child of the worldbody")
    if any(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for j in range(model.njnt)):
        raise HandError(f"{where}: the MJCF has a free joint; remove it (scenes add their own)")
    return [n for n, i in body_ids.items() if _is_descendant(model, i, body_ids[root])]


def _joints(model: mujoco.MjModel, joints: list[str], where: str):
    """(joint names, (nj, 2) ranges): the spec must list every MJCF joint, in qpos order;
    unlimited joints get (-π, π)."""
    model_joints = [model.joint(j).name for j in range(model.njnt)]
    for j in joints:
        if j not in model_joints:
            raise HandError(f"{where}: joint {j!r} is not a joint of the MJCF")
    if len(joints) != len(model_joints):
        raise HandError(f"{where}: joint-count mismatch: spec lists {len(joints)}, "
                        f"MJCF has {len(model_joints)} ({model_joints})")
    if joints != model_joints:
        raise HandError(f"{where}: joints must be listed in qpos order {model_joints}")
    jids = [model.joint(j).id for j in joints]
    ranges = np.array([model.jnt_range[j] if model.jnt_limited[j] else (-np.pi, np.pi)
                       for j in jids], dtype=np.float64)
    return joints, ranges


def _actuation(raw, joints: list[str], where: str) -> Actuation:
    if raw is None:
        return PER_JOINT
    if not isinstance(raw, dict) or set(raw) - ACTUATION_KEYS:
        raise HandError(f"{where}: actuation must be a mapping with keys {sorted(ACTUATION_KEYS)}")
    couplings, seen = [], set()
    for group in raw.get("couplings", []) or []:
        if not isinstance(group, (list, tuple)) or len(group) < 2:
            raise HandError(f"{where}: actuation.couplings entry {group!r}: list >= 2 joints")
        for j in group:
            if j not in joints:
                raise HandError(f"{where}: actuation.couplings names unknown joint {j!r}")
            if j in seen:
                raise HandError(f"{where}: actuation.couplings lists joint {j!r} twice")
            seen.add(j)
        couplings.append(tuple(joints.index(j) for j in group))
    force = raw.get("forcerange")
    if force is not None and not (_number(force) and force > 0):
        raise HandError(f"{where}: actuation.forcerange must be a positive number or null")
    limited = raw.get("ctrl_limited", True)
    if not isinstance(limited, bool):
        raise HandError(f"{where}: actuation.ctrl_limited must be true or false")
    kp, kv = raw.get("kp"), raw.get("kv", 0.0)
    if kp is not None and not (_number(kp) and kp > 0):
        raise HandError(f"{where}: actuation.kp must be a positive number or null")
    if not (_number(kv) and kv >= 0):
        raise HandError(f"{where}: actuation.kv must be a number >= 0")
    return Actuation(couplings=tuple(couplings),
                     forcerange=None if force is None else float(force), ctrl_limited=limited,
                     kp=None if kp is None else float(kp), kv=float(kv))


def _number(x) -> bool:
    """A finite int or float (not a bool, which YAML's true / false would give)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and bool(np.isfinite(x))


def _groups(groups_raw, body_ids: dict, where: str) -> dict[str, tuple[str, ...]]:
    if not isinstance(groups_raw, dict) or not groups_raw:
        raise HandError(f"{where}: groups must be a non-empty mapping name -> [bodies]")
    groups = {}
    for g, bodies in groups_raw.items():
        for b in bodies:
            if b not in body_ids:
                raise HandError(f"{where}: group {g!r} names unknown body {b!r}")
        groups[str(g)] = tuple(str(b) for b in bodies)
    return groups


def _candidate(model: mujoco.MjModel, body_ids: dict, entry, tol: float, cw: str):
    """(body, point, unit normal) of one contact candidate; the point must lie within ``tol``
    of its body's collision geometry."""
    if not isinstance(entry, dict) or set(entry) != {"body", "point", "normal"}:
        raise HandError(f"{cw}: expected {{body, point, normal}}")
    body = str(entry["body"])
    if body not in body_ids:
        raise HandError(f"{cw}: unknown body {body!r}")
    p = np.asarray(entry["point"], dtype=np.float64)
    n = np.asarray(entry["normal"], dtype=np.float64)
    if p.shape != (3,) or n.shape != (3,) or not (np.all(np.isfinite(p))
                                                   and np.all(np.isfinite(n))):
        raise HandError(f"{cw}: point and normal must be 3 finite numbers")
    if not 0.5 < np.linalg.norm(n) < 1.5:
        raise HandError(f"{cw}: normal {n.tolist()} is not a unit vector")
    n = n / np.linalg.norm(n)
    dist = _distance_to_body_geoms(model, body_ids[body], p)
    if dist is None:
        raise HandError(f"{cw}: body {body!r} has no collision geometry")
    if dist > tol:
        raise HandError(f"{cw}: point {p.tolist()} is {dist * 1e3:.1f} mm from the "
                        f"collision geometry of {body!r} (tolerance {tol * 1e3:.1f} mm)")
    return body, p, n


def _candidates(model: mujoco.MjModel, body_ids: dict, cands, tol: float, where: str):
    """(names, bodies, points, normals) of the spec's contact candidates, in spec order."""
    if not isinstance(cands, dict) or not cands:
        raise HandError(f"{where}: contact_candidates must be a non-empty mapping")
    names, bodies, points, normals = [], [], [], []
    for cname, entry in cands.items():
        body, p, n = _candidate(model, body_ids, entry, tol,
                                f"{where}: contact candidate {cname!r}")
        names.append(str(cname)); bodies.append(body); points.append(p); normals.append(n)
    return names, bodies, points, normals


def load_hand(hand: str | None = None, *, mjcf: str | Path | None = None,
              spec: str | Path | None = None,
              point_tolerance: float | None = None) -> HandAsset:
    """Load and cross-check a hand. Either ``hand`` (see :func:`resolve_hand`) or ``spec``
    (+ optional ``mjcf`` overriding the spec's own ``mjcf`` entry; ``point_tolerance``
    overriding the spec's)."""
    if hand is not None:
        mjcf, spec = resolve_hand(hand)
    if spec is None:
        raise HandError("load_hand: give a hand name or a spec path")
    spec_path = Path(spec).resolve()
    raw = _read_spec(spec_path)
    if mjcf is None:
        mjcf = spec_path.parent / str(_need(raw, "mjcf", spec_path))
    mjcf_path = Path(mjcf).resolve()
    model = compile_mjcf(mjcf_path, spec_path)

    where = f"hand spec {spec_path} (MJCF {mjcf_path.name})"
    body_ids = {model.body(i).name: i for i in range(1, model.nbody)}
    root = str(_need(raw, "root_body", spec_path))
    hand_bodies = _hand_bodies(model, body_ids, root, where)
    joints, ranges = _joints(model, [str(j) for j in _need(raw, "joints", spec_path)], where)
    groups = _groups(_need(raw, "groups", spec_path), body_ids, where)
    tol = float(raw.get("point_tolerance", DEFAULT_POINT_TOLERANCE)
                if point_tolerance is None else point_tolerance)
    names, bodies, points, normals = _candidates(
        model, body_ids, _need(raw, "contact_candidates", spec_path), tol, where)
    return HandAsset(
        name=str(raw.get("name", spec_path.stem)), mjcf_path=mjcf_path, spec_path=spec_path,
        root_body=root, joint_names=tuple(joints), joint_ranges=ranges,
        body_names=tuple(hand_bodies), groups=groups, candidate_names=tuple(names),
        candidate_bodies=tuple(bodies), candidate_points=np.array(points),
        candidate_normals=np.array(normals),
        actuation=_actuation(raw.get("actuation"), joints, where),
        default_templates=_default_templates(raw.get("templates", ""), where),
        demo_size=_demo_size(raw.get("demo_size", DEFAULT_DEMO_SIZE), where),
        template_dir=_path_key(raw, "template_dir", spec_path, where, "dir"),
        validation_mjcf=_path_key(raw, "validation_mjcf", spec_path, where, "file"))


def _path_key(raw, key: str, spec_path: Path, where: str, kind: str) -> Path | None:
    """Spec key ``key``: a path relative to the spec, which must exist (None when absent)."""
    if key not in raw:
        return None
    p = (spec_path.parent / str(raw[key])).resolve()
    if not (p.is_dir() if kind == "dir" else p.is_file()):
        raise HandError(f"{where}: {key} {raw[key]!r}: no such {kind} ({p})")
    return p


def _default_templates(raw, where: str) -> str:
    if not isinstance(raw, str):
        raise HandError(f"{where}: templates must be a string of comma-separated template "
                        f"name prefixes (\"\" = all), got {raw!r}")
    return raw


def _demo_size(raw, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not 0 < raw < np.inf:
        raise HandError(f"{where}: demo_size must be a positive number of metres (the CPU "
                        f"demo's object size), got {raw!r}")
    return float(raw)


@functools.lru_cache(maxsize=8)
def _hand_on(spec_path: Path, mjcf_path: Path) -> HandAsset:
    return load_hand(spec=spec_path, mjcf=mjcf_path, point_tolerance=float("inf"))


def validation_hand(hand: HandAsset, mjcf: str | Path = "") -> HandAsset:
    """The hand whose collision geometry validation judges on (``validate.hand_mjcf``):
    for "", the spec's ``validation_mjcf`` or else ``hand`` itself; otherwise its spec on
    ``mjcf``, which must have the same joints (order included) and the spec's bodies. Its
    contact candidates are not checked against that model (validation does not use them)."""
    if not str(mjcf):
        if hand.validation_mjcf is None:
            return hand
        mjcf = hand.validation_mjcf
    try:
        other = _hand_on(Path(hand.spec_path).resolve(), Path(mjcf).resolve())
    except HandError as exc:
        raise HandError(f"validate.hand_mjcf {mjcf}: not a model of the hand {hand.name} "
                        f"({exc})") from exc
    if other.joint_names != hand.joint_names or set(other.body_names) != set(hand.body_names):
        raise HandError(f"validate.hand_mjcf {mjcf}: its joints or bodies differ from the hand "
                        f"{hand.name}'s ({hand.mjcf_path})")
    return other


def freeze_inertias(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile ``spec`` and fix every body's mass and inertia to what that compile gives, so
    removing or replacing geoms afterwards keeps the dynamics (the Menagerie hands take their
    mass from their meshes). Returns the compiled model."""
    full = spec.compile()
    for b in range(1, full.nbody):
        body = spec.body(full.body(b).name)
        body.explicitinertial = True
        body.mass = float(full.body_mass[b])
        body.ipos = full.body_ipos[b].copy()
        body.iquat = full.body_iquat[b].copy()
        body.inertia = full.body_inertia[b].copy()
    return full


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return False


def _distance_to_body_geoms(model: mujoco.MjModel, body: int, p_body: np.ndarray) -> float | None:
    """Smallest |signed distance| from a body-frame point to the body's collision geoms."""
    best = None
    for g in np.nonzero(model.geom_bodyid == body)[0]:
        if not is_collision_geom(model, g):
            continue
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        local = rot.reshape(3, 3).T @ (p_body - model.geom_pos[g])
        try:
            d = abs(primitive_sdf(model, g, local))
        except ValueError as exc:      # a plane, heightfield or SDF geom on a hand link
            raise HandError(str(exc)) from exc
        best = d if best is None else min(best, d)
    return best

"""Grasp templates: a joint pose, hand contacts on named links, and required finger groups.

The project's own format (``scenes/templates/<hand>/*.yaml``)::

    name: fingertip_3_mid
    category: fingertip            # fingertip | power | intermediate | precision
    joints: [16 joint angles, spec order]
    contacts:                      # each: a named contact candidate of the hand spec, or
      - candidate: ff_tip_pad      #       an explicit point + outward normal in a body frame
      - {body: th_tip, point: [0.012, 0, 0.035], normal: [1, 0, 0]}
    required_groups: [ff, mf, th]  # every listed group must touch (default: contact groups)

Dexonomy's ``raw_anno/<type>.yaml`` format is read by :func:`load_dexonomy_templates` (and by
:func:`load_templates`, hence ``run.templates``, given the folder holding ``raw_anno/``): a joint
pose ``qpos`` and per-body contacts, each a keypoint id from ``keypoint.yaml`` (body frame) or
``[x, y, z, nx, ny, nz]`` in the hand MJCF's world frame at that pose (the root body at its MJCF
pose); body names map through ``body_map`` onto the hand spec. Explicit points are moved into
their body frame by forward kinematics and snapped onto the body's collision surface.

Errors name the template file and the bad field (:class:`TemplateError`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Mapping, Sequence

import mujoco
import numpy as np
import yaml

from mjx_graspadmm.assets.geom_primitives import is_collision_geom, primitive_sdf
from mjx_graspadmm.assets.hands import SCENES_DIR, HandAsset
from mjx_graspadmm.fileio import read_yaml

CATEGORIES = ("fingertip", "power", "intermediate", "precision")
TEMPLATES_DIR = SCENES_DIR / "templates"

# GRASP-taxonomy (Feix et al.) category of each of its 33 types, by number: Dexonomy names its
# annotations <number>_<Type_Name> (spellings vary between hands: 18_Extension_Type for the
# Allegro, 18_Extensior_Type for the Shadow hand).
FEIX_INTERMEDIATE = (16, 20, 21, 23, 25, 29, 32)
FEIX_PRECISION = (6, 7, 8, 9, 12, 13, 14, 22, 24, 27, 33)
FEIX_CATEGORIES = {n: "intermediate" if n in FEIX_INTERMEDIATE else "precision"
                   if n in FEIX_PRECISION else "power" for n in range(1, 34)}


class TemplateError(ValueError):
    """A template file is invalid; the message names the file and the field."""


@dataclasses.dataclass(frozen=True, eq=False)
class Template:
    """One grasp template for one hand.

    Attributes:
      name, category: identity; category is one of CATEGORIES.
      joints: (nj,) joint pose, hand-spec joint order.
      contact_bodies: (m,) hand body of each contact.
      contact_points: (m, 3) contact points in their body frame (m).
      contact_normals: (m, 3) outward unit normals in their body frame.
      required_groups: hand groups that must be in contact.
      source: file it came from.
    """

    name: str
    category: str
    joints: np.ndarray
    contact_bodies: tuple[str, ...]
    contact_points: np.ndarray
    contact_normals: np.ndarray
    required_groups: tuple[str, ...]
    source: str = ""

    @property
    def num_contacts(self) -> int:
        return len(self.contact_bodies)


@dataclasses.dataclass(frozen=True, eq=False)
class TemplateSet:
    """Templates stacked for batching, contacts padded to ``m`` with a mask.

    Attributes:
      names: (T,) template names (the grasp type); categories: (T,) their categories.
      joints: (T, nj) joint poses.
      body_index: (T, m) index into ``hand.body_names`` of each contact's body (0 if padded).
      points, normals: (T, m, 3) body-frame contact points and outward normals (0 if padded).
      mask: (T, m) True for real contacts.
      required: (T, G) True where group g (``group_names[g]``) must touch.
      group_names: (G,) hand group names.
      body_group: (nb,) group index of each hand body (-1 if none).
    """

    names: tuple[str, ...]
    joints: np.ndarray
    body_index: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    mask: np.ndarray
    required: np.ndarray
    group_names: tuple[str, ...]
    body_group: np.ndarray
    categories: tuple[str, ...] = ()

    def required_names(self, template_indices) -> list[list[str]]:
        """Per entry of ``template_indices``: the names of the groups its template requires."""
        return [[g for g, on in zip(self.group_names, self.required[t]) if on]
                for t in template_indices]


def _fail(source, field, msg):
    raise TemplateError(f"template {source}: {field}: {msg}")


def _vec3(value, source, field):
    v = np.asarray(value, dtype=np.float64) if isinstance(value, (list, tuple)) else None
    if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
        _fail(source, field, f"expected 3 finite numbers, got {value!r}")
    return v


# The fields of the project's template format.
TEMPLATE_FIELDS = {"name", "category", "joints", "contacts", "required_groups"}


def _check_fields(raw, source):
    if not isinstance(raw, Mapping):
        _fail(source, "(file)", "expected a mapping")
    for key in raw:
        if key not in TEMPLATE_FIELDS:
            _fail(source, key, f"unknown field (allowed: {sorted(TEMPLATE_FIELDS)})")
    for key in ("joints", "contacts"):
        if key not in raw:
            _fail(source, key, "missing")


def _parse_joints(value, hand: HandAsset, source) -> np.ndarray:
    """The joint pose: one finite angle per hand joint, within its range (+ 1e-6 slack)."""
    joints = np.asarray(value, dtype=np.float64)
    if joints.shape != (hand.num_joints,) or not np.all(np.isfinite(joints)):
        _fail(source, "joints", f"expected {hand.num_joints} finite joint angles for hand "
              f"{hand.name}, got {np.shape(value)}")
    lo, hi = hand.joint_ranges[:, 0] - 1e-6, hand.joint_ranges[:, 1] + 1e-6
    bad = np.nonzero((joints < lo) | (joints > hi))[0]
    if len(bad):
        _fail(source, "joints", f"joint {hand.joint_names[bad[0]]} = {joints[bad[0]]:.3f} is "
              f"outside its range {hand.joint_ranges[bad[0]].tolist()}")
    return joints


def _parse_contact(c, hand: HandAsset, source, field):
    """(body, point, unit normal) of ``{candidate: NAME}`` or ``{body, point, normal}``."""
    if isinstance(c, Mapping) and set(c) == {"candidate"}:
        try:
            return hand.candidate(str(c["candidate"]))
        except KeyError:
            _fail(source, field, f"unknown contact candidate {c['candidate']!r} of hand "
                  f"{hand.name}")
    if isinstance(c, Mapping) and set(c) == {"body", "point", "normal"}:
        body = str(c["body"])
        if body not in hand.body_names:
            _fail(source, field, f"unknown body {body!r} of hand {hand.name}")
        p = _vec3(c["point"], source, field + ".point")
        n = _vec3(c["normal"], source, field + ".normal")
        if not 0.5 < np.linalg.norm(n) < 1.5:
            _fail(source, field + ".normal", "not a unit vector")
        return body, p, n / np.linalg.norm(n)
    _fail(source, field, "expected {candidate: NAME} or {body, point, normal}")


def _groups_touched(hand: HandAsset, bodies) -> list[str]:
    """The hand groups of ``bodies``, in first-contact order."""
    groups = []
    for b in bodies:
        g = hand.group_of_body(b)
        if g is not None and g not in groups:
            groups.append(g)
    return groups


def _parse_required(required, hand: HandAsset, contact_groups: list[str], source):
    """Required groups: a list of hand groups, each touched by a contact of the template."""
    if not isinstance(required, list):
        _fail(source, "required_groups", "expected a list of group names")
    for g in required:
        if g not in hand.groups:
            _fail(source, "required_groups", f"unknown group {g!r} (hand groups: "
                  f"{sorted(hand.groups)})")
        if g not in contact_groups:
            _fail(source, "required_groups", f"group {g!r} has no contact in this template")
    return tuple(str(g) for g in required)


def parse_template(raw: Mapping, hand: HandAsset, source: str) -> Template:
    """Validate one template mapping (project format) against ``hand``."""
    _check_fields(raw, source)
    name = str(raw.get("name", Path(source).stem))
    category = str(raw.get("category", "fingertip"))
    if category not in CATEGORIES:
        _fail(source, "category", f"{category!r} is not one of {CATEGORIES}")
    joints = _parse_joints(raw["joints"], hand, source)
    contacts = raw["contacts"]
    if not isinstance(contacts, list) or not contacts:
        _fail(source, "contacts", "expected a non-empty list")
    bodies, points, normals = [], [], []
    for i, c in enumerate(contacts):
        body, p, n = _parse_contact(c, hand, source, f"contacts[{i}]")
        bodies.append(body); points.append(p); normals.append(n)
    contact_groups = _groups_touched(hand, bodies)
    required = _parse_required(raw.get("required_groups", contact_groups), hand,
                               contact_groups, source)
    return Template(name=name, category=category, joints=joints, contact_bodies=tuple(bodies),
                    contact_points=np.array(points), contact_normals=np.array(normals),
                    required_groups=required, source=str(source))


def load_template(path: str | Path, hand: HandAsset) -> Template:
    raw = read_yaml(path, TemplateError, "template")
    return parse_template(raw, hand, str(Path(path)))


def load_templates(hand: HandAsset, folder: str | Path | None = None,
                   names: Sequence[str] | None = None) -> list[Template]:
    """All templates in ``folder`` (default: the hand spec's ``template_dir``, else the
    built-in ones, ``scenes/templates/<hand name>/``), sorted by name; a folder holding Dexonomy's
    ``raw_anno/`` is read by :func:`load_dexonomy_templates`. ``names`` selects a subset
    (prefixes allowed, e.g. ``["fingertip"]``)."""
    folder = (Path(folder) if folder is not None else hand.template_dir
              or TEMPLATES_DIR / hand.name)
    if not folder.is_dir():
        raise TemplateError(f"template folder {folder}: not found")
    if (folder / "raw_anno").is_dir():
        out = load_dexonomy_templates(folder, hand)
    else:
        out = [load_template(p, hand) for p in sorted(folder.glob("*.yaml"))]
    if names:
        out = [t for t in out if any(t.name.startswith(n) for n in names)]
    if not out:
        raise TemplateError(f"template folder {folder}: no templates match {names}")
    return out


def run_templates(hand: HandAsset, spec: str) -> list[Template]:
    """The templates a ``run.templates`` value names (after "auto" is resolved): a folder
    (:func:`load_templates`), else comma-separated name prefixes of the hand's built-in
    templates ("" = all of them)."""
    t = spec.strip()
    if t and Path(t).is_dir():
        return load_templates(hand, folder=t)
    return load_templates(hand, names=[s.strip() for s in t.split(",") if s.strip()] or None)


def stack_templates(templates: Sequence[Template], hand: HandAsset,
                    max_contacts: int | None = None) -> TemplateSet:
    """Pad and stack templates into a :class:`TemplateSet` (numpy arrays)."""
    m = max(t.num_contacts for t in templates) if max_contacts is None else max_contacts
    if any(t.num_contacts > m for t in templates):
        raise TemplateError(f"a template has more than max_contacts={m} contacts")
    T, nj = len(templates), hand.num_joints
    group_names = tuple(hand.groups)
    body_index = np.zeros((T, m), np.int32)
    points = np.zeros((T, m, 3))
    normals = np.zeros((T, m, 3))
    mask = np.zeros((T, m), bool)
    required = np.zeros((T, len(group_names)), bool)
    joints = np.zeros((T, nj))
    for i, t in enumerate(templates):
        k = t.num_contacts
        body_index[i, :k] = [hand.body_names.index(b) for b in t.contact_bodies]
        points[i, :k] = t.contact_points
        normals[i, :k] = t.contact_normals
        mask[i, :k] = True
        required[i] = [g in t.required_groups for g in group_names]
        joints[i] = t.joints
    body_group = np.array(hand.body_groups(group_names), np.int32)
    return TemplateSet(names=tuple(t.name for t in templates), joints=joints,
                       body_index=body_index, points=points, normals=normals, mask=mask,
                       required=required, group_names=group_names, body_group=body_group,
                       categories=tuple(t.category for t in templates))


# ---------------------------------------------------------------------------------------------
# Dexonomy raw_anno format


def _dexonomy_entries(value, source, field):
    """A contact value -> list of ('kp', id) or ('xyz', 6 numbers)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return [("kp", value)]
    if isinstance(value, list) and len(value) == 6 and all(
            isinstance(v, (int, float)) for v in value):
        return [("xyz", np.asarray(value, dtype=np.float64))]
    if isinstance(value, list) and value:
        out = []
        for v in value:
            out.extend(_dexonomy_entries(v, source, field))
        return out
    _fail(source, field, f"expected a keypoint id or [x, y, z, nx, ny, nz], got {value!r}")


def _snap_to_body(model: mujoco.MjModel, body: int, p: np.ndarray, n: np.ndarray):
    """Project a body-frame point onto the nearest collision surface of the body (numerical
    gradient of the signed distance); returns the new point and the distance moved."""
    geoms = [g for g in np.nonzero(model.geom_bodyid == body)[0] if is_collision_geom(model, g)]
    if not geoms:
        return p, 0.0

    def sdf(x):
        best = np.inf
        for g in geoms:
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            best = min(best, primitive_sdf(model, g, rot.reshape(3, 3).T @ (x - model.geom_pos[g])))
        return best

    x = p.copy()
    for _ in range(20):
        d = sdf(x)
        if abs(d) < 1e-6:
            break
        grad = np.array([(sdf(x + e) - sdf(x - e)) / 2e-6 for e in np.eye(3) * 1e-6])
        norm = np.linalg.norm(grad)
        if norm < 1e-9:
            break
        x = x - d * grad / norm
    return x, float(np.linalg.norm(x - p))


def _read_keypoints(kp_path: Path) -> dict[str, np.ndarray]:
    """Dexonomy ``keypoint.yaml``: body -> (k, 6) rows [x, y, z, nx, ny, nz] (body frame);
    a string value is an alias of another body's entry."""
    keypoints_raw = yaml.safe_load(kp_path.read_text()) if kp_path.is_file() else {}
    keypoints = {}
    for b, v in (keypoints_raw or {}).items():
        while isinstance(v, str):  # aliases: mf_tip: ff_tip
            v = keypoints_raw[v]
        keypoints[b] = np.asarray(v, dtype=np.float64).reshape(-1, 6)
    return keypoints


def _dexonomy_contacts(contact: Mapping, hand, model, data, keypoints, body_map, kp_path,
                       source) -> list[dict]:
    """Project-format contacts (body frame, snapped onto the body) of one posed annotation."""
    contacts = []
    for dex_body, value in contact.items():
        body = body_map.get(dex_body, dex_body)
        field = f"contact.{dex_body}"
        if body not in hand.body_names:
            _fail(source, field, f"body {body!r} is not a body of hand {hand.name} "
                  "(give body_map)")
        bid = model.body(body).id
        rot = data.xmat[bid].reshape(3, 3)
        for kind, val in _dexonomy_entries(value, source, field):
            if kind == "kp":
                table = keypoints.get(dex_body)
                if table is None or not 0 <= val < len(table):
                    _fail(source, field, f"keypoint {val} not in {kp_path}")
                p, n = table[val, :3], table[val, 3:]
            else:  # world frame of the hand MJCF -> body frame
                p = rot.T @ (val[:3] - data.xpos[bid])
                n = rot.T @ val[3:]
            p, _ = _snap_to_body(model, bid, p, n)
            contacts.append({"body": body, "point": p.tolist(),
                             "normal": (n / np.linalg.norm(n)).tolist()})
    return contacts


def _dexonomy_category(name: str, category_of: Mapping[str, str] | None) -> str:
    if name.startswith(("fingertip", "default")):
        return "fingertip"
    if category_of and name in category_of:
        return category_of[name]
    number = name.split("_", 1)[0]
    return FEIX_CATEGORIES.get(int(number), "power") if number.isdigit() else "power"


def load_dexonomy_templates(folder: str | Path, hand: HandAsset,
                            body_map: Mapping[str, str] | None = None,
                            category_of: Mapping[str, str] | None = None) -> list[Template]:
    """Read Dexonomy's ``raw_anno/*.yaml`` (+ ``keypoint.yaml``, ``body_group.yaml``).

    ``body_map`` maps Dexonomy body names to the hand's (identity by default). The category is
    ``fingertip`` for names starting with "fingertip" or "default", else looked up in
    ``category_of`` (type name -> category), else the Feix category of the name's leading type
    number (:data:`FEIX_CATEGORIES`), else ``power`` (e.g. Dexonomy's Shadow ``mug``).
    """
    folder = Path(folder)
    anno_dir = folder / "raw_anno"
    if not anno_dir.is_dir():
        raise TemplateError(f"template folder {folder}: no raw_anno/ inside")
    body_map = dict(body_map or {})
    kp_path = folder / "keypoint.yaml"
    keypoints = _read_keypoints(kp_path)
    model = hand.model()
    data = mujoco.MjData(model)
    out = []
    for path in sorted(anno_dir.glob("*.yaml")):
        source = str(path)
        raw = read_yaml(path, TemplateError, "template")
        if not isinstance(raw, Mapping) or "qpos" not in raw or "contact" not in raw:
            _fail(source, "(file)", "expected 'qpos' and 'contact'")
        q = np.asarray(raw["qpos"], dtype=np.float64)
        if q.shape != (hand.num_joints,):
            _fail(source, "qpos", f"expected {hand.num_joints} values, got {q.shape}")
        q = np.clip(q, hand.joint_ranges[:, 0], hand.joint_ranges[:, 1])
        hand.pose(model, data, q)
        contacts = _dexonomy_contacts(raw["contact"], hand, model, data, keypoints, body_map,
                                      kp_path, source)
        groups = _groups_touched(hand, [c["body"] for c in contacts])
        out.append(parse_template({"name": f"dexonomy_{path.stem}",
                                   "category": _dexonomy_category(path.stem, category_of),
                                   "joints": q.tolist(), "contacts": contacts,
                                   "required_groups": groups}, hand, source))
    if not out:
        raise TemplateError(f"template folder {anno_dir}: no *.yaml templates")
    return out

"""Template bootstrapping: validated grasps of a grasp type become templates of that type for
later object-sizes (Dexonomy's template update, which GraspADMM keeps).

Dexonomy (``tmpl_upd_mode`` hybrid, ``tmpl_max_evo`` 2, ``tmpl_max_buf`` 1024 in its base
config): a grasp refined from a template of generation g is generation g + 1; a validated grasp
of generation <= ``max_generations`` joins its type's buffer of at most ``buffer`` templates,
and the initialisation draws each hypothesis' template uniformly from its type's buffer. The new
template keeps the grasp's joint pose; its contacts follow ``templates.mode``:

- ``orig``: the parent template's (same links, same link-frame points);
- ``real``: the grasp's own hand-object contacts in CPU MuJoCo (within
  ``validate.contact_tolerance``; at most m, the slot width, deepest first);
- ``hybrid`` (Dexonomy's default): the parent's, each moved onto the first real contact of the
  same link within 3 cm and 45 degrees, if there is one.

Shapes are static so one compiled initialisation serves the growing library: type t owns slots
[t B, (t + 1) B) of the slot arrays. Slot t B is the type's own template and is never dropped
(Dexonomy's loader puts the original back whenever it has left the buffer); slots t B + 1 ..
t B + B - 1 are a ring of bootstrapped ones, the oldest replaced first.

The library is a function of the run's finished object-sizes: object-size k is initialised with
the grasps of every finished object-size before k - 1 (in run order), added in that order. It is
therefore the same with and without ``run.overlap`` (object-size k - 1 may still be validating
while k is initialised) and after a resume, when it is rebuilt from the object-size files.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from mjx_graspadmm import dataset as ds
from mjx_graspadmm import init
from mjx_graspadmm.assets.hands import HandAsset
from mjx_graspadmm.assets.templates import TemplateSet
from mjx_graspadmm.config import Config

# Dexonomy's hybrid update: a real contact replaces a template contact of its link when it lies
# within 3 cm of it and its normal within 45 degrees (op/gen_grasp_admm.py).
HYBRID_MAX_DISTANCE = 0.03
HYBRID_MAX_ANGLE = np.pi / 4
_SLOT_FIELDS = ("points", "normals", "body_index", "mask", "spheres", "joints")


class TemplateLibrary:
    """The run's templates and their bootstrapped descendants, in slot arrays.

    ``types``: the run's TemplateSet (T grasp types); ``slots``: a TemplateSet of the K = T * B
    slots (unfilled slots repeat their type's template); ``generation`` (K,): 0 for an
    original, g for a template bootstrapped g times; ``fill`` (T,): filled slots per type;
    ``added`` (T,): bootstrapped templates so far per type (the ring position).
    """

    def __init__(self, hand: HandAsset, types: TemplateSet, cfg: Config):
        self.hand, self.types, self.cfg = hand, types, cfg
        tc = cfg.templates
        self.per_type = tc.buffer if tc.bootstrap else 1
        B, T = self.per_type, len(types.names)
        rep = lambda a: np.repeat(np.asarray(a), B, axis=0)  # noqa: E731
        self.slots = dataclasses.replace(
            types, names=tuple(n for n in types.names for _ in range(B)),
            joints=rep(types.joints), body_index=rep(types.body_index), points=rep(types.points),
            normals=rep(types.normals), mask=rep(types.mask), required=rep(types.required),
            categories=tuple(c for c in types.categories for _ in range(B)))
        base = init.template_frames(hand, types)
        self._frames = {f: rep(getattr(base, f)) for f in _SLOT_FIELDS}
        self._radius = np.asarray(base.sphere_radius)
        self._category = np.asarray(base.category)
        self.generation = np.zeros(T * B, np.int32)
        self.fill = np.ones(T, np.int32)
        self.added = np.zeros(T, np.int64)
        self.units: list[str] = []     # unit keys whose grasps were offered, in order
        self._jax = None

    def __len__(self) -> int:
        return int(self.fill.sum())

    @property
    def grows(self) -> bool:
        """Whether validated grasps can join (bootstrapping on, room beside the originals)."""
        return self.per_type > 1

    def frames(self) -> init.TemplateFrames:
        """The slots' TemplateFrames (jax arrays; rebuilt only after the library changed)."""
        if self._jax is None:
            f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
            fr = self._frames
            self._jax = init.TemplateFrames(
                points=f32(fr["points"]), normals=f32(fr["normals"]),
                body_index=jnp.asarray(fr["body_index"]), mask=jnp.asarray(fr["mask"]),
                spheres=f32(fr["spheres"]), sphere_radius=f32(self._radius),
                joints=f32(fr["joints"]), fill=jnp.asarray(self.fill),
                category=jnp.asarray(self._category))
        return self._jax

    def slot_info(self, slot: np.ndarray) -> dict:
        """Per candidate of template ``slot`` (N,): its generation and link-frame hand normals
        (N, m, 3), copied (the slot may be replaced before the candidate is written)."""
        slot = np.asarray(slot)
        return {"generation": self.generation[slot].copy(),
                "hand_normals": self.slots.normals[slot].astype(np.float32)}

    # ------------------------------------------------------------------ growth
    def add_unit(self, key: str, arrays) -> int:
        """Offer the validated grasps of one object-size file's ``arrays`` (in attempt order);
        returns how many became templates."""
        self.units.append(key)
        tc = self.cfg.templates
        if self.per_type <= 1:
            return 0
        gen = np.asarray(arrays["template_generation"]) + 1
        take = np.flatnonzero(np.asarray(arrays["passed"]) & (gen <= tc.max_generations))
        if not len(take):
            return 0
        new = _contacts(self, arrays, take, tc.mode)
        joints = np.asarray(arrays["grasp_qpos"])[take, 7:]
        entries = dataclasses.replace(
            self.types, names=tuple(str(i) for i in take), joints=joints,
            body_index=new["body_index"], points=new["points"], normals=new["normals"],
            mask=new["mask"], required=self.types.required[arrays["template"][take]],
            categories=())
        fr = init.template_frames(self.hand, entries)
        for j, i in enumerate(take):
            t = int(arrays["template"][i])
            k = t * self.per_type + 1 + int(self.added[t] % (self.per_type - 1))
            self.added[t] += 1
            self.fill[t] = min(1 + self.added[t], self.per_type)
            self.generation[k] = gen[i]
            for f in ("joints", "body_index", "points", "normals", "mask"):
                getattr(self.slots, f)[k] = getattr(entries, f)[j]
            for f in _SLOT_FIELDS:
                self._frames[f][k] = np.asarray(getattr(fr, f))[j]
        self._jax = None
        return len(take)

    def summary(self) -> dict:
        """Per type: templates held, bootstrapped so far, deepest generation held."""
        B = self.per_type
        return {n: {"templates": int(self.fill[t]), "bootstrapped": int(self.added[t]),
                    "max_generation": int(self.generation[t * B:t * B + self.fill[t]].max())}
                for t, n in enumerate(self.types.names)}


def _contacts(lib: TemplateLibrary, arrays, take: np.ndarray, mode: str) -> dict:
    """Link-frame contacts (body_index, points, normals, mask; leading axis len(take)) of the
    new templates from the grasps ``take`` of one object-size file."""
    body = np.asarray(arrays["contact_body"])[take].astype(np.int32)
    pts = np.asarray(arrays["contact_hand_points"], np.float64)[take]
    nrm = np.asarray(arrays["contact_hand_normals"], np.float64)[take]
    mask = np.asarray(arrays["contact_mask"])[take].astype(bool)
    m = mask.shape[1]
    if mode == "orig":
        return {"body_index": body, "points": pts, "normals": nrm, "mask": mask}
    real = _real_contacts(lib, arrays, take)
    if mode == "real":  # a grasp without contacts in the probe keeps its parent's
        out = {"body_index": body.copy(), "points": pts.copy(), "normals": nrm.copy(),
               "mask": mask.copy()}
        for j, (rb, rp, rn, depth) in enumerate(real):
            if not len(rb):
                continue
            for f in out:  # padded contacts are zero, as in a stacked TemplateSet
                out[f][j] = 0
            order = np.argsort(depth, kind="stable")[:m]
            k = len(order)
            out["body_index"][j, :k], out["points"][j, :k] = rb[order], rp[order]
            out["normals"][j, :k], out["mask"][j, :k] = rn[order], True
        return out
    cos_max = np.cos(HYBRID_MAX_ANGLE)
    for j, (rb, rp, rn, _) in enumerate(real):
        for c in np.flatnonzero(mask[j]):
            near = np.flatnonzero(
                (rb == body[j, c]) & (np.linalg.norm(rp - pts[j, c], axis=1) < HYBRID_MAX_DISTANCE)
                & (rn @ nrm[j, c] > cos_max))
            if len(near):
                pts[j, c], nrm[j, c] = rp[near[0]], rn[near[0]]
    return {"body_index": body, "points": pts, "normals": nrm, "mask": mask}


def _real_contacts(lib: TemplateLibrary, arrays, take: np.ndarray) -> list[tuple]:
    """Per grasp of ``take``: its hand-object contacts in CPU MuJoCo at the grasp pose, as
    (hand body index (c,), link-frame points (c, 3), outward normals (c, 3), signed distances
    (c,)), from the object pieces stored in the file."""
    from mjx_graspadmm.assets.hands import validation_hand
    from mjx_graspadmm.validate import Validator

    val = Validator(validation_hand(lib.hand, lib.cfg.validate.hand_mjcf), ds.unit_pieces(arrays),
                    np.asarray(arrays["object_center_of_mass"]), lib.cfg)
    index_of = {i: lib.hand.body_names.index(n) for n, i in val.eval.hand_body_ids.items()}
    out = []
    for i in take:
        q = np.asarray(arrays["grasp_qpos"][i], np.float64)
        pr = val.probe(q[:3], q[3:7], q[7:])
        d = val.thread_state().probe_data
        R = d.xmat[pr.bodies].reshape(-1, 3, 3)
        local = np.einsum("cji,cj->ci", R, pr.points - d.xpos[pr.bodies])
        normal = np.einsum("cji,cj->ci", R, pr.normals)
        out.append((np.array([index_of[int(b)] for b in pr.bodies], np.int32), local, normal,
                    pr.dists))
    return out

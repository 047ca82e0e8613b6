"""Least-squares design of grasp templates, shared by design_allegro.py and design_shadow.py.

A template is a joint pose whose contacts (named contact candidates of the hand spec, or
explicit ``{body, point, normal}`` points in a body frame, normals pointing out of the hand) lie
on an object's surface with their normals pointing at its centre c: p_i + r n_i = c, r the
radius of the sphere or cylinder. For a cylinder only the part across its (free) axis counts
and the normals lie across the axis. Optionally the last contact
(the thumb, or the palm) and the mean of the others straddle the centre (``oppose``: True, or
the weight of that term), and on a cylinder sit level along the axis (``level``).

Solved by least squares over the free joint angles (within their limits, 0.05 rad inside),
the centre and the axis, from several random starts, keeping the hand's links ``margin`` apart
and, with ``clearance``, every link out of the object. Joints coupled by the hand's actuation
(the Shadow hand's tendon-driven J1 + J2) are tied: the second of each pair equals the first.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import yaml
from scipy.optimize import least_squares

from mjx_graspadmm.assets.hands import load_hand

# Object penetration tolerated before the clearance term pushes a link out (m): the contact
# links themselves touch the surface, and least squares trades a little depth for the fit.
CLEARANCE_TOLERANCE = 0.001


@dataclasses.dataclass(frozen=True)
class Shape:
    """The object a template is designed around: ``sphere`` or ``cylinder`` (axis free; of
    ``length``: the contacts keep 1 cm inside its ends, and its centre at their mean along the
    axis; 0 = unbounded, for designs without ``clearance``)."""

    kind: str
    diameter: float
    length: float = 0.0

    def depths(self, k: int) -> np.ndarray:
        """The depth of the centre behind each of ``k`` contacts, (k, 1)."""
        return np.full((k, 1), 0.5 * self.diameter)


@dataclasses.dataclass(frozen=True)
class Fit:
    """A designed pose: joints ``q``, worst residual ``err`` (m), hand self-contact within the
    margin ``clash`` and object penetration ``depth`` (root-sum-square, m), the object's
    ``centre`` and unit ``axis`` (world frame of the hand model), and the ``contacts`` (the
    rolled ones as explicit points)."""

    q: np.ndarray
    err: float
    clash: float
    depth: float
    centre: np.ndarray
    axis: np.ndarray
    contacts: list = dataclasses.field(default_factory=list)


def _axis(angles):
    a, b = angles
    return np.array([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])


def contact_spec(c) -> dict:
    """A template file's contact entry: ``{candidate: NAME}`` or the explicit point as given."""
    return {"candidate": c} if isinstance(c, str) else dict(c)


class Designer:
    """Template design for one hand (fixed base, the MJCF's root pose).

    ``margin``: the hand's links are kept this far apart. MuJoCo reports a pair of geoms within
    the sum of their two margins; ``one_sided=False`` (as design_allegro.py has always run) sets
    each geom's margin to ``margin`` and penalises ``margin - dist`` over every reported pair,
    which pulls pairs closer than 2 x margin towards ``margin`` from either side;
    ``one_sided=True`` reports pairs within ``margin`` and penalises only their shortfall."""

    def __init__(self, hand_name: str, margin: float, one_sided: bool = False):
        self.hand = load_hand(hand_name)
        self.margin = margin
        self.one_sided = one_sided
        self.lo, self.hi = self.hand.joint_ranges[:, 0], self.hand.joint_ranges[:, 1]
        self.ties = [tuple(c) for c in self.hand.actuation.couplings if len(c) == 2]
        self._models = {}
        self._near = (np.zeros((0, 2), int), np.zeros(0))
        self._use(None)

    def keep_apart_as_at(self, q) -> list[tuple[str, str]]:
        """From now on a pair of hand geoms closer than the margin at pose ``q`` need only stay
        as far apart as it is there (the hand's own near-contacts, e.g. a Shadow hand's fingers
        side by side 2 mm apart: none that a design could undo); returns their body names."""
        self._use(None)
        near = {}
        for c in self._contacts(q):
            if c.dist < self.margin:
                key = tuple(sorted(c.geom))
                near[key] = min(near.get(key, np.inf), float(c.dist))
        self._near = (np.array(list(near), int).reshape(-1, 2), np.array(list(near.values())))
        body = self.model.geom_bodyid
        return sorted({(self.model.body(body[a]).name, self.model.body(body[b]).name)
                       for a, b in self._near[0]})

    # ------------------------------------------------------------------ models
    def _use(self, shape: Shape | None):
        """Switch to the hand model alone (None) or with a free object body of ``shape``."""
        key = None if shape is None else (shape.kind, shape.diameter, shape.length)
        if key not in self._models:
            if shape is None:
                model = self.hand.model()
            else:
                spec = mujoco.MjSpec.from_file(str(self.hand.mjcf_path))
                body = spec.worldbody.add_body(name="design_object")
                body.add_freejoint()
                r, half = shape.diameter / 2, max(shape.length, 1e-3) / 2
                if shape.kind == "sphere":
                    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0])
                else:
                    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, half, 0])
                model = spec.compile()
            model.geom_margin[:] = self.margin / 2 if self.one_sided else self.margin
            obj = model.ngeom - 1 if shape is not None else -1
            self._models[key] = (model, mujoco.MjData(model), obj)
        self.model, self.data, self.object_geom = self._models[key]

    def _set(self, q, centre=None, axis=None):
        nj = self.hand.num_joints
        self.data.qpos[:nj] = q
        if self.object_geom >= 0 and centre is not None:
            quat = np.zeros(4)
            mujoco.mju_quatZ2Vec(quat, np.asarray(axis, float))
            self.data.qpos[nj:nj + 3] = centre
            self.data.qpos[nj + 3:nj + 7] = quat

    def resolve(self, contacts) -> tuple:
        """(body ids (k,), body-frame points (k, 3), normals (k, 3)) of ``contacts`` (candidate
        names or explicit points); the hand's bodies keep their ids in every designer model."""
        ids, pts, nrm = [], [], []
        for c in contacts:
            if isinstance(c, str):
                body, p, nv = self.hand.candidate(c)
            else:
                body, p, nv = c["body"], c["point"], c["normal"]
            ids.append(self.model.body(body).id)
            pts.append(p)
            nrm.append(nv)
        return np.array(ids), np.array(pts, float), np.array(nrm, float)

    def contact_world(self, q, contacts):
        """World points and normals (k, 3) of ``contacts`` (as :meth:`resolve` takes them, or
        what it returns)."""
        if not isinstance(contacts, tuple):
            contacts = self.resolve(contacts)
        ids, p, nv = contacts
        self._set(q)
        mujoco.mj_kinematics(self.model, self.data)
        R = self.data.xmat[ids].reshape(-1, 3, 3)
        return self.data.xpos[ids] + np.einsum("kij,kj->ki", R, p), np.einsum("kij,kj->ki", R, nv)

    def collisions(self, q, centre=None, axis=None):
        """(hand self-contact within the margin, object penetration beyond the tolerance),
        each the root-sum-square of the depths (0 when clear; see the class docstring)."""
        contacts = self._contacts(q, centre, axis)
        dist, geom = contacts.dist, contacts.geom
        on_obj = (geom == self.object_geom).any(axis=1)
        # a pair near at the rest pose (keep_apart_as_at) need only keep its rest distance,
        # which is below the margin
        pairs, rest = self._near
        match = (np.sort(geom[~on_obj], axis=1)[:, None] == pairs[None]).all(-1)
        limit = np.where(match.any(-1), rest[match.argmax(-1)] if len(rest) else 0.0,
                         self.margin)
        own = limit - dist[~on_obj]
        if self.one_sided:
            own = np.maximum(0.0, own)
        obj = np.maximum(0.0, -dist[on_obj] - CLEARANCE_TOLERANCE)
        return tuple(float(np.sqrt(np.sum(np.square(d)))) if len(d) else 0.0 for d in (own, obj))

    def _contacts(self, q, centre=None, axis=None):
        """MuJoCo's contacts (within the geoms' margins) at pose ``q`` of the current model."""
        self._set(q, centre, axis)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        return self.data.contact[:self.data.ncon]

    def self_collision(self, q):
        """Depth of hand self-contact within the design margin (0 when links are apart)."""
        return self.collisions(q)[0]

    # ------------------------------------------------------------------ design
    def _parameters(self, free):
        """Indices of the free joints that are parameters, and the (follower, leader) ties."""
        follow = [(b, a) for a, b in self.ties if free[a] and free[b]]
        idx = np.nonzero(free)[0]
        return idx[~np.isin(idx, [b for b, _ in follow])], follow

    @staticmethod
    def _rolled(contacts, roll, angles):
        """``contacts`` (resolved) with those at indices ``roll`` turned by ``angles`` about
        their body's z axis (the capsule axis of a finger link)."""
        if not len(roll):
            return contacts
        ids, p, n = contacts[0], contacts[1].copy(), contacts[2].copy()
        cos, sin = np.cos(angles), np.sin(angles)
        for v in (p, n):
            x, y = v[roll, 0].copy(), v[roll, 1].copy()
            v[roll, 0], v[roll, 1] = cos * x - sin * y, sin * x + cos * y
        return ids, p, n

    def _off_centre(self, q, x, nf, contacts, shape, oppose, level, roll=()):
        """Residual rows (k + extra, 3): each contact's miss of the centre (axis), then the
        opposition, level and tilt terms; also the centre and the axis."""
        p, n = self.contact_world(q, self._rolled(contacts, roll, x[nf + 5:]))
        c = x[nf:nf + 3]
        d = shape.depths(len(p))
        r = p + d * n - c
        extra, u = [], _axis(x[nf + 3:nf + 5])
        if oppose:  # the last contact and the mean of the others straddle the centre
            extra.append(float(oppose) * (0.5 * (p[-1] + p[:-1].mean(axis=0)) - c))
        if shape.kind == "cylinder":  # only the part across the axis counts ...
            r = r - np.outer(r @ u, u)
            if level:  # ... the last contact sits level with the others along it
                extra.append([(p[-1] - p[:-1].mean(axis=0)) @ u])
            extra.append(d[:, 0] * (n @ u))  # ... and the normals lie across it
            if shape.length:  # a finite cylinder: centred on the contacts, all within it
                along = (p - c) @ u
                extra.append([along.mean()])
                extra.append(np.maximum(0.0, np.abs(along) - (0.5 * shape.length - 0.01)))
        extra = np.concatenate(extra) if extra else np.zeros(0)
        extra = np.concatenate([extra, np.zeros(-len(extra) % 3)])
        return np.vstack([r, extra.reshape(-1, 3)]), c, u

    def _explicit(self, specs, rolled, roll) -> list:
        """``specs`` with the rolled contacts written as explicit points."""
        ids, p, n = rolled
        return [{"body": self.model.body(ids[i]).name,
                 "point": [round(float(v), 6) for v in p[i]],
                 "normal": [round(float(v), 6) for v in n[i]]} if i in roll else specs[i]
                for i in range(len(specs))]

    def design(self, contacts, shape: Shape, q_init, free, seed=0, oppose=True, level=True,
               clearance=False, axis0=(np.pi / 2, 0.0), starts=12, prefer=None,
               spread=0.25, max_nfev=None, roll=(), roll_max=1.0) -> Fit:
        """The joint pose putting ``contacts`` on ``shape`` (see the module docstring); only
        the joints where ``free`` is True move from ``q_init``. ``axis0``: the cylinder axis
        to start from (azimuth, elevation in the hand's world frame); ``prefer``: the joint
        pose a weak regulariser pulls towards (default: mid-range); ``spread``: the standard
        deviation of the random starts around ``q_init`` (rad); ``max_nfev``: the iteration
        budget of each start (None: scipy's default, 100 x the number of parameters);
        ``roll``: indices of contacts free to roll round their link (about its z axis, by at
        most ``roll_max`` rad), written as explicit points (``Fit.contacts``)."""
        idx, follow = self._parameters(free)
        nf = len(idx)
        lo, hi = self.lo[idx], self.hi[idx]
        mid = 0.5 * (lo + hi) if prefer is None else np.asarray(prefer)[idx]
        self._use(shape if clearance else None)
        specs, contacts, roll = contacts, self.resolve(contacts), np.asarray(roll, int)

        def pose(xq):
            q = q_init.copy()
            q[idx] = xq
            for b, a in follow:
                q[b] = q[a]
            return q

        def residual(x):
            q = pose(x[:nf])
            rows, c, u = self._off_centre(q, x, nf, contacts, shape, oppose, level, roll)
            # prefer mid-range (or the preferred) joints, and contacts at their named spots
            reg = 0.02 * np.concatenate([q[idx] - mid, x[nf + 5:]])
            clash, depth = self.collisions(q, c, u)
            tail = [300.0 * clash] + ([300.0 * depth] if clearance else [])
            return np.concatenate([rows.ravel() * 100.0, reg, tail])

        rng = np.random.default_rng(seed)
        lb = np.concatenate([lo + 0.05, [-1, -1, -1, -2 * np.pi, -np.pi / 2],
                             np.full(len(roll), -roll_max)])
        ub = np.concatenate([hi - 0.05, [1, 1, 1, 2 * np.pi, np.pi / 2],
                             np.full(len(roll), roll_max)])
        best = None
        for trial in range(starts):
            q0 = pose(q_init[idx])
            if trial:
                q0[idx] = np.clip(q0[idx] + rng.normal(0, spread, nf), lo, hi)
            p, n = self.contact_world(pose(q0[idx]), contacts)
            c0 = np.mean(p + shape.depths(len(p)) * n, axis=0)
            x0 = np.concatenate([q0[idx], c0, axis0, np.zeros(len(roll))])
            sol = least_squares(residual, np.clip(x0, lb, ub), bounds=(lb, ub),
                                max_nfev=max_nfev)
            if best is None or sol.cost < best.cost:
                best = sol
        q = pose(best.x[:nf])
        rows, c, u = self._off_centre(q, best.x, nf, contacts, shape, oppose, level, roll)
        clash, depth = self.collisions(q, c, u)
        specs = self._explicit(specs, self._rolled(contacts, roll, best.x[nf + 5:]), roll)
        return Fit(q=q, err=float(np.linalg.norm(rows, axis=1).max()), clash=clash,
                   depth=depth, centre=c, axis=u, contacts=specs)


def write(out, name, category, q, contacts, groups, note):
    """``out/<name>.yaml`` in the project's template format, ``note`` as its header comment."""
    doc = {"name": name, "category": category,
           "joints": [round(float(v), 4) for v in q],
           "contacts": [contact_spec(c) for c in contacts],
           "required_groups": groups}
    text = f"# {note}\n" + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    (out / f"{name}.yaml").write_text(text)

"""A hand model's collision surfaces as triangle meshes, and its kinematic tree read as a hand.

Shared by the spec draft (:mod:`mjx_graspadmm.assets.hand_draft`) and the capsule fit
(:mod:`mjx_graspadmm.assets.capsule_fit`), which both work from the MJCF alone:

* :func:`body_surface`: the collision geometry of one body as a trimesh in the body frame
  (primitives tessellated, meshes as their convex hulls, which is what MuJoCo collides);
* :func:`hand_layout`: the palm (the first body with two or more jointed child chains), the
  bodies and joints above it (a forearm and wrist, which the peers drop), and one chain of bodies
  per finger, base to tip.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import trimesh

from mjx_graspadmm.assets.geom_primitives import geom_mesh, is_collision_geom
from mjx_graspadmm.assets.hands import HandError

def _pose(pos, quat) -> np.ndarray:
    T = np.eye(4)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, np.float64))
    T[:3, :3], T[:3, 3] = rot.reshape(3, 3), pos
    return T


def body_surface(model: mujoco.MjModel, body: int) -> trimesh.Trimesh | None:
    """The body's collision geoms as one triangle mesh in the body frame (None if it has none)."""
    parts = []
    for g in np.nonzero(model.geom_bodyid == body)[0]:
        if not is_collision_geom(model, g):
            continue
        m = geom_mesh(model, g)
        if m is not None:
            m.apply_transform(_pose(model.geom_pos[g], model.geom_quat[g]))
            parts.append(m)
    return trimesh.util.concatenate(parts) if parts else None


def body_pose(data: mujoco.MjData, body: int) -> np.ndarray:
    """(4, 4) world pose of a body in ``data`` (after mj_kinematics)."""
    return _pose(data.xpos[body], data.xquat[body])


@dataclasses.dataclass(frozen=True)
class HandLayout:
    """The hand read off a kinematic tree (body ids of ``model``).

    palm: the palm body; above: bodies between the worldbody and the palm (outermost first);
    dropped_joints: names of the joints on ``above`` and on the palm (a wrist);
    chains: one tuple of body ids per finger, base to tip (a joint-less tip body included);
    chain_joints: per chain, its joint ids in qpos order.
    """

    palm: int
    above: tuple[int, ...]
    dropped_joints: tuple[str, ...]
    chains: tuple[tuple[int, ...], ...]
    chain_joints: tuple[tuple[int, ...], ...]


def _children(model, b) -> list[int]:
    return [c for c in range(1, model.nbody) if model.body_parentid[c] == b and c != b]


def _subtree_has_joint(model, b) -> bool:
    return model.body_jntnum[b] > 0 or any(_subtree_has_joint(model, c)
                                           for c in _children(model, b))


def _chain(model, base: int, where: str) -> tuple[int, ...]:
    """Bodies from ``base`` down its jointed line; a joint-less child with collision geometry
    at the end (a separate tip body) is kept."""
    out, b = [base], base
    while True:
        kids = _children(model, b)
        jointed = [c for c in kids if _subtree_has_joint(model, c)]
        if len(jointed) > 1:
            raise HandError(f"{where}: finger chain from body {model.body(base).name!r} "
                            f"branches at {model.body(b).name!r}; write its groups by hand")
        if jointed:
            b = jointed[0]
        else:
            tips = [c for c in kids if body_has_collision(model, c)]
            if not tips:
                return tuple(out)
            b = tips[0]
        out.append(b)


def body_has_collision(model, b) -> bool:
    return any(is_collision_geom(model, g) for g in np.nonzero(model.geom_bodyid == b)[0])


def hand_layout(model: mujoco.MjModel, where: str) -> HandLayout:
    """The palm, the bodies above it and the finger chains of ``model`` (see
    :class:`HandLayout`). Raises HandError naming ``where`` when no body has two jointed child
    chains."""
    tops = [c for c in _children(model, 0) if _subtree_has_joint(model, c)]
    if len(tops) != 1:
        raise HandError(f"{where}: expected one jointed body under the worldbody, found "
                        f"{[model.body(t).name for t in tops]}")
    b, above = tops[0], []
    while True:
        jointed = [c for c in _children(model, b) if _subtree_has_joint(model, c)]
        if len(jointed) >= 2:
            break
        if not jointed:
            raise HandError(f"{where}: no body has two or more jointed child chains (fingers)")
        above.append(b)
        b = jointed[0]
    palm = b
    dropped = tuple(model.joint(j).name for j in range(model.njnt)
                    if model.jnt_bodyid[j] in set(above) | {palm})
    chains = tuple(_chain(model, c, where) for c in _children(model, palm)
                   if _subtree_has_joint(model, c))
    chain_joints = tuple(tuple(j for j in range(model.njnt) if model.jnt_bodyid[j] in set(ch))
                         for ch in chains)
    return HandLayout(palm=palm, above=tuple(above), dropped_joints=dropped, chains=chains,
                      chain_joints=chain_joints)

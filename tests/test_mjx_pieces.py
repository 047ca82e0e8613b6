"""Fixed-shape MJX collision meshes of convex pieces (``mjx_pieces.convex_piece``): coplanar
faces merged as MJX's colliders need, the hull reproduced exactly, and MJX capsule contacts
against them agreeing with CPU MuJoCo's on the same piece."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import trimesh
from mujoco.mjx._src import collision_convex
from mujoco.mjx._src.collision_types import ConvexInfo, GeomInfo

from mjx_graspadmm.assets.procedural import builtin_object
from mjx_graspadmm.mjx_pieces import MAX_FACE_VERTICES, convex_piece

CAP_R, CAP_HALF = 0.006, 0.01   # an Allegro fingertip-sized capsule


def _info(centre, mesh):
    return ConvexInfo(pos=jnp.asarray(centre, jnp.float32), mat=jnp.eye(3), size=jnp.zeros(3),
                      vert=mesh.vert, face=mesh.face, face_normal=mesh.face_normal,
                      edge=mesh.edge, edge_face_normal=mesh.edge_face_normal)


def _capsule_frame(axis):
    axis = axis / np.linalg.norm(axis)
    x = np.cross([0.3, 0.5, 0.8], axis)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(axis, x), axis], 1)


@jax.jit
def _capsule_depth(info, pos, mat):
    geom = GeomInfo(pos=pos, mat=mat, size=jnp.array([CAP_R, CAP_HALF, 0.0]))
    return -jnp.min(collision_convex._capsule_convex(geom, info)[0])


def _faces(mesh):
    """Real (unpadded, deduplicated) polygon faces as lists of vertex rows."""
    out = []
    for poly in np.asarray(mesh.face, np.float64):
        keep = [p for k, p in enumerate(poly) if k == 0 or not np.allclose(p, poly[k - 1])]
        out.append(np.array(keep))
    uniq = {tuple(np.round(f, 9).ravel()): f for f in out}
    return list(uniq.values())


def test_box_faces_are_six_quads_and_every_face_contact_is_seen():
    """A box gives 6 quadrilateral faces (not 12 triangles). A capsule lying 3 mm deep in its
    top face, anywhere over it and at any heading and tilt up to 0.6 rad, gets a contact of
    depth 3 mm in all 200 random poses (with the hull's triangles, MJX missed 73 of the 200:
    the collider clips against the best face's side planes only)."""
    box = np.array([[x, y, z] for x in (-.05, .05) for y in (-.04, .04) for z in (-.03, .03)])
    centre, _, mesh = convex_piece(box, 16)
    faces = _faces(mesh)
    assert len(faces) == 6 and all(len(f) == 4 for f in faces), [len(f) for f in faces]
    info = _info(centre, mesh)
    rng = np.random.default_rng(0)
    depths = []
    for _ in range(200):
        xy = rng.uniform([-.034, -.024], [.034, .024])   # the capsule stays over the face
        heading, tilt = rng.uniform(0, np.pi), rng.uniform(0, 0.6)
        axis = np.array([np.cos(heading) * np.cos(tilt), np.sin(heading) * np.cos(tilt),
                         np.sin(tilt)])
        z = .03 + CAP_R - .003 + axis[2] * CAP_HALF   # the lower end 3 mm below the face
        depths.append(float(_capsule_depth(info, jnp.array([*xy, z]),
                                           jnp.asarray(_capsule_frame(axis)))))
    depths = np.array(depths)
    assert np.all(depths > 0), int(np.sum(depths <= 0))
    assert np.abs(depths - 0.003).max() < 1e-5, np.abs(depths - 0.003).max()


def test_faces_reproduce_the_hull_and_large_facets_are_split():
    """On a 40-sided prism (two 40-vertex caps) and the built-in mug's pieces: every face has
    at most 20 vertices, is planar and convex, and the faces' areas sum to the hull's area
    (relative error < 1e-5); the face count fits the fixed budget 2V-4."""
    ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    prism = np.concatenate([np.stack([.03 * np.cos(ang), .03 * np.sin(ang),
                                      np.full(40, z)], 1) for z in (-.02, .02)])
    mug = builtin_object("mug").scaled(0.1)
    for pts in [prism, *mug.pieces]:
        centre, _, mesh = convex_piece(pts, 96)
        faces = _faces(mesh)
        hull = trimesh.Trimesh(np.asarray(pts) - centre).convex_hull
        area = 0.0
        for f, n in zip(faces, np.asarray(mesh.face_normal)[:len(faces)]):
            assert 3 <= len(f) <= MAX_FACE_VERTICES
            assert np.abs((f - f[0]) @ n).max() < 1e-6                      # planar
            cross = np.cross(np.roll(f, -1, 0) - f, np.roll(f, -2, 0) - np.roll(f, -1, 0))
            assert np.all(cross @ n > -1e-12)                               # convex, CCW
            area += 0.5 * np.linalg.norm(np.sum(np.cross(f, np.roll(f, -1, 0)), 0))
        assert abs(area - hull.area) < 1e-5 * hull.area, (area, hull.area)
        assert len(faces) <= 2 * 96 - 4


def _cpu_capsule_depth(piece_vertices):
    """CPU MuJoCo's capsule-mesh penetration depth (m, 0 when apart) for a pose."""
    spec = mujoco.MjSpec()
    mesh = spec.add_mesh()
    mesh.name = "piece"
    mesh.uservert = np.asarray(piece_vertices, np.float64).ravel()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="piece")
    body = spec.worldbody.add_body()   # free, not mocap: MuJoCo never collides two static bodies
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[CAP_R, CAP_HALF, 0])
    m = spec.compile()
    d = mujoco.MjData(m)

    def depth(pos, mat):
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.asarray(mat, np.float64).ravel())
        d.qpos[:3], d.qpos[3:] = pos, quat
        mujoco.mj_forward(m, d)
        return max([0.0] + [-float(c.dist) for c in d.contact[:d.ncon]])
    return depth


def test_mjx_capsule_depth_matches_cpu_mujoco_on_mug_pieces():
    """Capsules placed 2 mm deep at random surface points of the built-in mug's convex pieces
    (flat cut faces and curved walls), with random tangent axes: MJX's depth against our
    piece mesh agrees with CPU MuJoCo's capsule-mesh collision on the same piece within
    0.1 mm in >= 95 % of 120 poses, and MJX never misses a contact CPU MuJoCo finds deeper
    than 0.5 mm. Measured: 120 of 120 agree (max difference 0.07 mm); with the hull's
    triangles as faces, 80 of 120 agreed and 39 contacts were missed."""
    mug = builtin_object("mug").scaled(0.1)
    rng = np.random.default_rng(1)
    pieces = sorted(mug.pieces, key=len)[-3:]
    agree, missed, total = 0, 0, 0
    for pts in pieces:
        centre, _, mesh = convex_piece(pts, 64)
        info = _info(centre, mesh)
        hull = trimesh.Trimesh(np.asarray(pts)).convex_hull
        cpu = _cpu_capsule_depth(np.asarray(pts))
        surface, face = trimesh.sample.sample_surface(hull, 40, seed=int(rng.integers(1 << 30)))
        for p, f in zip(surface, face):
            n = hull.face_normals[f]
            axis = np.cross(n, rng.normal(size=3))
            pos = p + n * (CAP_R - 0.002)
            mat = _capsule_frame(axis)
            gpu_d = float(_capsule_depth(info, jnp.asarray(pos, jnp.float32),
                                         jnp.asarray(mat, jnp.float32)))
            cpu_d = cpu(pos, mat)
            total += 1
            agree += abs(max(gpu_d, 0.0) - cpu_d) < 1e-4
            missed += cpu_d > 5e-4 and gpu_d <= 0
    assert missed == 0, missed
    assert agree >= 0.95 * total, (agree, total)


@jax.jit
def _chain_depth(info, pos, mat):
    """Deepest penetration of the capsule's 5 mm sphere chain (``scene.mjx_capsule_spheres``)."""
    n = int(np.ceil(2 * CAP_HALF / 0.005)) + 1
    centres = pos + jnp.linspace(-CAP_HALF, CAP_HALF, n)[:, None] * mat[:, 2]

    def one(c):
        geom = GeomInfo(pos=c, mat=jnp.eye(3), size=jnp.array([CAP_R, 0.0, 0.0]))
        return -collision_convex._sphere_convex(geom, info)[0]
    return jnp.max(jax.vmap(one)(centres))


def test_sphere_chain_sees_capsules_over_piece_vertices():
    """Capsules 2 mm deep over random vertices of the built-in mug's pieces (the vertex
    regions MJX's capsule-mesh collider does not test), random axes tangent to the vertex
    normal: the MJX sphere chain finds every contact CPU MuJoCo's capsule-mesh collision finds
    deeper than 0.5 mm and never reports it shallower by more than 0.3 mm (the chain's
    0.26 mm bulge). Measured on 78 poses: 78 found, 0 shallower; the chain is up to 0.7 mm
    *deeper* than CPU MuJoCo at 23 of them (MuJoCo's MPR depth near a vertex is not exact),
    which errs on the side of no penetration. MJX's own capsule collider missed 0 of these
    poses: its misses need the capsule over a sliver face's neighbour (YCB cracker box) or
    beside a large triangle (YCB apple), see ``SceneConfig.mjx_capsule_spheres``."""
    mug = builtin_object("mug").scaled(0.1)
    rng = np.random.default_rng(2)
    found = close = total = capsule_missed = 0
    for pts in sorted(mug.pieces, key=len)[-3:]:
        centre, _, mesh = convex_piece(pts, 64)
        info = _info(centre, mesh)
        hull = trimesh.Trimesh(np.asarray(pts)).convex_hull
        cpu = _cpu_capsule_depth(np.asarray(pts))
        for v in rng.choice(len(hull.vertices), min(30, len(hull.vertices)), replace=False):
            n = hull.vertex_normals[v]
            axis = np.cross(n, rng.normal(size=3))
            pos = hull.vertices[v] + n * (CAP_R - 0.002)
            mat = _capsule_frame(axis)
            cpu_d = cpu(pos, mat)
            if cpu_d <= 5e-4:
                continue
            args = (info, jnp.asarray(pos, jnp.float32), jnp.asarray(mat, jnp.float32))
            chain_d = float(_chain_depth(*args))
            total += 1
            found += chain_d > 0
            close += chain_d > cpu_d - 3e-4
            capsule_missed += float(_capsule_depth(*args)) <= 0
    assert total >= 60 and found == total, (found, total, capsule_missed)
    assert close == total, (close, total)


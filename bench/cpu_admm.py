"""The same ADMM algorithm on CPU MuJoCo: the throughput baseline of bench/throughput.py.

Per iteration, exactly the steps of ``admm.admm_step`` (ADMM mode):

1. object step for all B candidates at once -- the same jitted, vmapped function
   (``admm.object_step``: batched QP + closest point) on JAX's CPU backend;
2. hand step on CPU MuJoCo (float64, the same optimisation scene with the same inflated hulls):
   the link re-projection batched in JAX (``hand_model.link_closest``), then per candidate ``S``
   substeps of ``mj_step`` with spring forces through ``mj_jac`` -- candidates split into chunks
   over a thread pool (MuJoCo's bindings release the GIL inside ``mj_step`` / ``mj_jac``; the
   Python bookkeeping between calls does not, which is what limits the scaling);
3. dual step and annealing in numpy.

Not a process per candidate: one MjData per candidate lives in its thread's chunk for the whole
refinement.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from functools import partial

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_graspadmm import admm, geometry, quality
from mjx_graspadmm.assets.pieces import inflate_hull
from mjx_graspadmm.hand_model import link_closest
from mjx_graspadmm.scene import build_optimisation_scene


class CpuAdmm:
    """ADMM on CPU MuJoCo for one hand and one (scaled) object; ``refine(cands)`` -> qpos."""

    def __init__(self, hand, cfg, obj, threads: int):
        self.cfg, self.threads = cfg, threads
        self.refiner = admm.Refiner(hand, cfg)        # its static tables (no compile here)
        st = self.refiner.static
        infl = cfg.scene.mjx_object_inflation
        pieces = [inflate_hull(p, infl) for p, real in zip(obj.gpu_pieces, obj.gpu_piece_mask)
                  if real]
        self.scene = build_optimisation_scene(hand, pieces, cfg.scene,
                                              cfg.objects.gpu_max_hull_vertices)
        self.m = self.scene.model
        cpu = jax.devices("cpu")[0]
        self.tensors = jax.device_put(obj.tensors.to_jax(), cpu)
        self.center = jax.device_put(jnp.asarray(obj.center_of_mass, jnp.float32), cpu)
        self.body_ids = np.asarray([self.m.body(b).id for b in hand.body_names])
        self.link_geom = np.asarray(st.link_geom)
        self.jq = np.asarray(st.joint_qpos_adr)
        params = admm.AdmmParams.from_config(cfg)
        tensors, center = self.tensors, self.center
        self._object_step = jax.jit(jax.vmap(
            lambda mask, p_h, p_o, n_o, lam, x: admm.object_step(
                cfg, tensors, center, params, mask, p_h, p_o, n_o, lam, x)))
        q = cfg.quality

        def start(points, mask):
            hit = geometry.closest_point(tensors, points)
            _, x0 = quality.metric_squared(hit.point, hit.normal, mask, center, q.loop_mu,
                                           q.loop_mu_t, q.loop_lb, q.filter_iterations,
                                           q.num_edges,
                                           warmup_iterations=q.filter_warmup_iterations)
            return hit.point, hit.normal, x0
        self._start = jax.jit(jax.vmap(start))
        size = jnp.asarray(self.m.geom_size, jnp.float32)

        self._link = jax.jit(jax.vmap(partial(link_closest, st, size)))

    def _hand_world(self, d, body_index, local):
        b = self.body_ids[body_index]
        return d.xpos[b] + np.einsum("mij,mj->mi", d.xmat[b].reshape(-1, 3, 3), local)

    def _hand_step(self, datas, idx, body_index, local, goal, mask):
        a, m = self.cfg.admm, self.m
        jacp = np.zeros((3, m.nv))
        for i in idx:
            d = datas[i]
            d.qvel[:] = 0.0
            d.ctrl[:] = d.qpos[self.jq]
            b = self.body_ids[body_index[i]]
            for _ in range(a.substeps):
                h = self._hand_world(d, body_index[i], local[i])
                force = a.spring_k * (goal[i] - h) * mask[i][:, None]
                qfrc = np.zeros(m.nv)
                for k in np.nonzero(mask[i])[0]:
                    mujoco.mj_jac(m, d, jacp, None, h[k], int(b[k]))
                    qfrc += jacp.T @ force[k]
                d.qfrc_applied[:] = qfrc
                mujoco.mj_step(m, d)
            mujoco.mj_kinematics(m, d)

    def refine(self, cands) -> np.ndarray:
        """(B, nq) final qpos of ``cands`` (an init.Candidates, numpy or JAX); the JAX parts
        run on JAX's CPU backend even where a GPU is present."""
        with jax.default_device(jax.devices("cpu")[0]):
            return self._refine(jax.tree_util.tree_map(np.asarray, cands))

    def _refine(self, cands) -> np.ndarray:
        a = self.cfg.admm
        st = self.refiner.static
        m = self.m
        B = len(cands.root_pos)
        bi = np.asarray(cands.body_index)
        mask = np.asarray(cands.mask)
        maskf = mask[..., None].astype(np.float64)
        local = np.asarray(cands.hand_points, np.float64)
        datas = []
        for i in range(B):
            d = mujoco.MjData(m)
            q = self.scene.qpos_for(np.asarray(cands.root_pos[i]), np.asarray(cands.root_quat[i]),
                                    np.asarray(cands.joints[i]))
            d.qpos[:] = q
            d.ctrl[:] = q[self.jq]
            d.mocap_pos[st.mocap_id] = q[st.root_qpos_adr:st.root_qpos_adr + 3]
            d.mocap_quat[st.mocap_id] = q[st.root_qpos_adr + 3:st.root_qpos_adr + 7]
            mujoco.mj_forward(m, d)
            datas.append(d)
        p_o, n_o, x = self._start(jnp.asarray(cands.object_points, jnp.float32),
                                  jnp.asarray(mask))
        lam = np.zeros_like(local)
        chunks = np.array_split(np.arange(B), self.threads)
        with ThreadPoolExecutor(self.threads) as pool:
            for _ in range(a.iterations):
                p_h = np.stack([self._hand_world(datas[i], bi[i], local[i]) for i in range(B)])
                p_o, n_o, x = self._object_step(jnp.asarray(mask), jnp.asarray(p_h, jnp.float32),
                                                p_o, n_o, jnp.asarray(lam, jnp.float32), x)
                po, no = np.asarray(p_o, np.float64), np.asarray(n_o, np.float64)
                target = po - a.contact_distance * no
                goal = target - lam
                xpos = np.stack([d.geom_xpos for d in datas])
                xmat = np.stack([d.geom_xmat.reshape(-1, 3, 3) for d in datas])
                h = np.asarray(self._link(jnp.asarray(xpos, jnp.float32),
                                          jnp.asarray(xmat, jnp.float32), jnp.asarray(bi),
                                          jnp.asarray(goal, jnp.float32)), np.float64)
                b = self.body_ids[bi]
                R = np.stack([d.xmat.reshape(-1, 3, 3) for d in datas])
                P = np.stack([d.xpos for d in datas])
                rows = np.arange(B)[:, None]
                new_local = np.einsum("bmji,bmj->bmi", R[rows, b], h - P[rows, b])
                local = np.where(mask[..., None], new_local, local)
                list(pool.map(partial(self._hand_step, datas, body_index=bi, local=local,
                                      goal=goal, mask=mask), chunks))
                p_h = np.stack([self._hand_world(datas[i], bi[i], local[i]) for i in range(B)])
                r = (p_h - target) * maskf
                big = np.linalg.norm(lam, axis=-1, keepdims=True) > a.lambda_reset
                lam = np.where(big & a.annealing, 0.0, lam + r)
        return np.stack([d.qpos.copy() for d in datas])

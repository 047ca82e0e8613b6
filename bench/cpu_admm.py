"""The same ADMM algorithm on CPU MuJoCo: the throughput baseline of bench/throughput.py.

Per iteration, exactly the steps of ``admm.admm_step`` (ADMM mode):

1. object step for the candidates at once -- the same jitted, vmapped function
   (``admm.object_step``: batched QP + closest point) on JAX's CPU backend;
2. hand step on CPU MuJoCo (float64, the same optimisation scene with the same inflated hulls):
   the link re-projection batched in JAX (``hand_model.link_closest``), then per candidate ``S``
   substeps of ``mj_step`` with spring forces through ``mj_jac``;
3. dual step and annealing in numpy.

:class:`CpuAdmm` refines a batch in one process. :class:`ParallelCpuAdmm` splits the batch over
``workers`` spawned processes, each a CpuAdmm on one core (XLA's CPU backend single-threaded,
no GPU): the candidates of one refinement are independent, so a chunk per core keeps every core
busy with nothing shared. An earlier version ran the hand step of the chunks in a thread pool:
MuJoCo's bindings release the GIL inside ``mj_step`` / ``mj_jac``, but the Python bookkeeping of
each substep does not, and the JAX object step stayed serial, so 16 threads gave 3.13
candidates/s against 1.14 for 2 (issue 16: not a fair baseline).
"""

from __future__ import annotations

import multiprocessing
import os
from functools import partial

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_graspadmm import admm, geometry, quality
from mjx_graspadmm.assets.pieces import inflate_hull
from mjx_graspadmm.hand_model import link_closest
from mjx_graspadmm.scene import build_optimisation_scene

# One core per worker: XLA's CPU backend in one thread, and never the GPU.
_WORKER_ENV = {"JAX_PLATFORMS": "cpu", "OMP_NUM_THREADS": "1",
               "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}


def _worker(conn, hand, cfg, obj) -> None:
    """A spawned process: a CpuAdmm on one core; refines each batch of candidates it is sent
    (numpy pytrees) and sends back its qpos (k, nq), until it receives None."""
    os.environ.update(_WORKER_ENV)
    cpu = CpuAdmm(hand, cfg, obj)
    conn.send("ready")
    while (cands := conn.recv()) is not None:
        conn.send(cpu.refine(cands))
    conn.close()


class ParallelCpuAdmm:
    """CpuAdmm in ``workers`` spawned processes, the batch split into one chunk per worker;
    ``refine(cands)`` -> (B, nq) qpos in the candidates' order. Use as a context manager (the
    workers stop on exit)."""

    def __init__(self, hand, cfg, obj, workers: int):
        ctx = multiprocessing.get_context("spawn")
        self.conns, self.procs = [], []
        saved = {k: os.environ.get(k) for k in _WORKER_ENV}
        os.environ.update(_WORKER_ENV)   # for the children's start-up; restored below
        try:
            for _ in range(workers):
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker, args=(child, hand, cfg, obj), daemon=True)
                p.start()
                child.close()
                self.conns.append(parent)
                self.procs.append(p)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k)
                else:
                    os.environ[k] = v
        for c in self.conns:
            c.recv()

    def refine(self, cands) -> np.ndarray:
        cands = jax.tree_util.tree_map(np.asarray, cands)
        chunks = [c for c in np.array_split(np.arange(len(cands.root_pos)), len(self.conns))
                  if len(c)]
        for conn, idx in zip(self.conns, chunks):
            conn.send(jax.tree_util.tree_map(lambda x: x[idx], cands))
        parts = [conn.recv() for conn in self.conns[:len(chunks)]]
        return np.concatenate(parts)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for c in self.conns:
            try:
                c.send(None)
            except (BrokenPipeError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=10)
            if p.is_alive():
                p.kill()


class CpuAdmm:
    """ADMM on CPU MuJoCo for one hand and one (scaled) object, in this process;
    ``refine(cands)`` -> qpos."""

    def __init__(self, hand, cfg, obj):
        self.cfg = cfg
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

    def make_data(self, qpos) -> mujoco.MjData:
        """MjData of the optimisation scene at ``qpos``: servos and root mocap held there."""
        m, st = self.m, self.refiner.static
        d = mujoco.MjData(m)
        d.qpos[:] = qpos
        d.ctrl[:] = qpos[self.jq]
        d.mocap_pos[st.mocap_id] = qpos[st.root_qpos_adr:st.root_qpos_adr + 3]
        d.mocap_quat[st.mocap_id] = qpos[st.root_qpos_adr + 3:st.root_qpos_adr + 7]
        mujoco.mj_forward(m, d)
        return d

    def hand_step(self, d, body_index, local, goal, mask) -> None:
        """S substeps of one candidate: springs from its hand points to ``goal`` (m, 3)."""
        a, m = self.cfg.admm, self.m
        jacp = np.zeros((3, m.nv))
        d.qvel[:] = 0.0
        d.ctrl[:] = d.qpos[self.jq]
        b = self.body_ids[body_index]
        active = np.nonzero(mask)[0]
        for _ in range(a.substeps):
            h = d.xpos[b] + np.einsum("mij,mj->mi", d.xmat[b].reshape(-1, 3, 3), local)
            force = a.spring_k * (goal - h)
            qfrc = np.zeros(m.nv)
            for k in active:
                mujoco.mj_jac(m, d, jacp, None, h[k], int(b[k]))
                qfrc += jacp.T @ force[k]
            d.qfrc_applied[:] = qfrc
            mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)

    def hand_world(self, pose, body_index, local) -> np.ndarray:
        """(B, m, 3) world positions of the hand points ``local`` in their bodies' frames."""
        rows = np.arange(len(local))[:, None]
        b = self.body_ids[body_index]
        return pose["xpos"][rows, b] + np.einsum("bmij,bmj->bmi", pose["xmat"][rows, b], local)

    def refine(self, cands) -> np.ndarray:
        """(B, nq) final qpos of ``cands`` (an init.Candidates, numpy or JAX); the JAX parts
        run on JAX's CPU backend even where a GPU is present."""
        with jax.default_device(jax.devices("cpu")[0]):
            return self._refine(jax.tree_util.tree_map(np.asarray, cands))

    def _refine(self, cands) -> np.ndarray:
        a = self.cfg.admm
        B = len(cands.root_pos)
        bi = np.asarray(cands.body_index)
        mask = np.asarray(cands.mask)
        maskf = mask[..., None].astype(np.float64)
        local = np.asarray(cands.hand_points, np.float64)
        qpos0 = np.stack([self.scene.qpos_for(np.asarray(cands.root_pos[i]),
                                              np.asarray(cands.root_quat[i]),
                                              np.asarray(cands.joints[i])) for i in range(B)])
        p_o, n_o, x = self._start(jnp.asarray(cands.object_points, jnp.float32),
                                  jnp.asarray(mask))
        lam = np.zeros_like(local)
        datas = [self.make_data(q) for q in qpos0]
        rows = np.arange(B)[:, None]
        b = self.body_ids[bi]
        for _ in range(a.iterations):
            pose = _pose(datas)
            p_h = self.hand_world(pose, bi, local)
            p_o, n_o, x = self._object_step(jnp.asarray(mask), jnp.asarray(p_h, jnp.float32),
                                            p_o, n_o, jnp.asarray(lam, jnp.float32), x)
            po, no = np.asarray(p_o, np.float64), np.asarray(n_o, np.float64)
            target = po - a.contact_distance * no
            goal = target - lam
            h = np.asarray(self._link(jnp.asarray(pose["geom_xpos"], jnp.float32),
                                      jnp.asarray(pose["geom_xmat"], jnp.float32),
                                      jnp.asarray(bi), jnp.asarray(goal, jnp.float32)),
                           np.float64)
            R, P = pose["xmat"][rows, b], pose["xpos"][rows, b]
            new_local = np.einsum("bmji,bmj->bmi", R, h - P)
            local = np.where(mask[..., None], new_local, local)
            for i, d in enumerate(datas):
                self.hand_step(d, bi[i], local[i], goal[i], mask[i])
            r = (self.hand_world(_pose(datas), bi, local) - target) * maskf
            big = np.linalg.norm(lam, axis=-1, keepdims=True) > a.lambda_reset
            lam = np.where(big & a.annealing, 0.0, lam + r)
        return np.stack([d.qpos.copy() for d in datas])


def _pose(datas) -> dict:
    """The stacked arrays of the candidates' MjData that the batched JAX parts read."""
    return {"xpos": np.stack([d.xpos for d in datas]),
            "xmat": np.stack([d.xmat.reshape(-1, 3, 3) for d in datas]),
            "geom_xpos": np.stack([d.geom_xpos for d in datas]),
            "geom_xmat": np.stack([d.geom_xmat.reshape(-1, 3, 3) for d in datas])}

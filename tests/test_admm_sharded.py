"""The ADMM refiner itself with the candidate axis sharded over 2 (fake CPU) devices: the model
and mesh tensors are replicated, the candidates split, and the result equals the unsharded run
(the pipeline's sharded test uses a stand-in refiner; this one compiles the real program)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np

from tests.conftest import REPO_ROOT

SCRIPT = textwrap.dedent("""
    import sys, json
    sys.path.insert(0, {repo!r})
    import jax, jax.numpy as jnp, numpy as np
    from jax.sharding import NamedSharding, PartitionSpec
    assert jax.device_count() == 2, jax.devices()
    from mjx_graspadmm import admm, init
    from mjx_graspadmm.assets.hands import load_hand
    from mjx_graspadmm.assets.procedural import builtin_object
    from mjx_graspadmm.assets.templates import load_templates, stack_templates
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.run_config import make_mesh
    cfg = load_config(None, ["admm.iterations=4", "admm.baseline_iterations=4",
                             "init.hypotheses=256", "init.attempts=8", "init.align_steps=30"])
    hand = load_hand("allegro_right")
    T = stack_templates(load_templates(hand, names=["fingertip"]), hand)
    obj = builtin_object("box", cfg.objects).scaled(0.1)
    sp, sn = init.sample_surface(obj.vertices, obj.faces, 64, 0)
    c = init.with_hand_points(init.initialise(
        obj.tensors.to_jax(), init.template_frames(hand, T), sp, sn,
        jnp.asarray(obj.center_of_mass, jnp.float32), jax.random.PRNGKey(0), cfg.init,
        cfg.quality), T)
    c = jax.tree_util.tree_map(np.asarray, c)
    req = T.required[c.template]
    ref = admm.Refiner(hand, cfg)
    one = ref.refine(obj, c, req)
    sh = NamedSharding(make_mesh(2), PartitionSpec("candidates"))
    two = ref.refine(obj, jax.device_put(c, sh), req)
    out = {{k: [np.asarray(getattr(r, k)).tolist() for r in (one, two)]
            for k in ("joints", "root_pos", "object_points", "metric", "gpu_pass")}}
    print("RESULT" + json.dumps(out))
""")


def test_real_refiner_sharded_over_2_devices_equals_unsharded():
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_COMPILATION_CACHE_DIR=str(REPO_ROOT / ".cache" / "jax"))
    r = subprocess.run([sys.executable, "-c", SCRIPT.format(repo=str(REPO_ROOT))], env=env,
                       capture_output=True, text=True, timeout=1500)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.split("RESULT", 1)[1])
    # 8 candidates, 4 iterations. Partitioning reorders float32 reductions, and contact
    # dynamics amplify that: observed, 126 of 128 joints within 1e-4 rad and the worst 0.53 mrad.
    # Asserted: >= 95 % of every array's entries within 1e-4 (m, rad or metric units), none
    # beyond 5e-3, and the same GPU-filter verdict for at least 7 of 8 candidates.
    for k in ("joints", "root_pos", "object_points", "metric"):
        a, b = (np.asarray(x, float) for x in out[k])
        d = np.abs(a - b)
        assert np.mean(d <= 1e-4) >= 0.95 and d.max() < 5e-3, (k, d.max(), np.mean(d <= 1e-4))
    agree = np.mean(np.asarray(out["gpu_pass"][0]) == np.asarray(out["gpu_pass"][1]))
    assert agree >= 7 / 8, agree

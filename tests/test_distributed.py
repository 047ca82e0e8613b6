"""Multi-host scale-out on CPU: two local JAX processes (jax.distributed, one coordinator) each
take a disjoint slice of the objects and write a shard; the merge gives one manifest and one
stats table, and the grasps equal a single-process run's."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mjx_graspadmm import dataset as ds
from mjx_graspadmm import distributed
from mjx_graspadmm.config import ConfigError, load_config
from mjx_graspadmm.merge import main as merge_main
from tests.conftest import REPO_ROOT
from tests.test_pipeline import reference_run

PROCESS = textwrap.dedent("""
    import sys
    sys.path.insert(0, {repo!r})
    from mjx_graspadmm import distributed
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline
    from tests.test_pipeline import TINY, builtin, identity_refine
    cfg = distributed.resolve(load_config(None, TINY + {extra!r}))
    distributed.initialize(cfg)
    import jax
    assert jax.process_count() == 2 and jax.process_index() == cfg.run.process_id
    s = Pipeline(cfg, objects=builtin(), refine_fn=identity_refine).run()
    print("DONE", s.units_done)
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_resolve_checks_and_slices_are_disjoint():
    with pytest.raises(ConfigError, match="run.process_id"):
        distributed.resolve(load_config(None, ["run.num_processes=2", "run.process_id=2",
                                               "run.coordinator=localhost:1"]))
    items = list(range(43))
    parts = [distributed.shard_slice(items, distributed.resolve(load_config(None, [
        "run.num_processes=4", f"run.process_id={i}", "run.coordinator=h:1"])))
        for i in range(4)]
    assert sorted(sum(parts, [])) == items                     # 43 of 43, each exactly once
    assert [len(p) for p in parts] == [11, 11, 11, 10]


def test_two_processes_write_shards_that_merge_into_the_single_process_run(
        tmp_path, tmp_path_factory, capsys):
    out = tmp_path / "run"
    port = _free_port()
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               JAX_COMPILATION_CACHE_DIR=str(REPO_ROOT / ".cache" / "jax"))
    procs = [subprocess.Popen(
        [sys.executable, "-c", PROCESS.format(repo=str(REPO_ROOT), extra=[
            f"run.output={out}", f"run.coordinator=127.0.0.1:{port}", "run.num_processes=2",
            f"run.process_id={i}"])], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True) for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (o, e) in zip(procs, outs):
        assert p.returncode == 0, e[-3000:]
        assert "DONE 2" in o                                   # 1 object x 2 sizes each
    shards = sorted(x.name for x in out.iterdir() if x.is_dir())
    assert shards == ["shard-000-of-002", "shard-001-of-002"]
    assert merge_main([str(out)]) == 0
    merged = ds.read_manifest(out)
    assert merged["units"] == {"total": 4, "done": 4, "failed": 0}
    assert sorted(o["name"] for o in merged["objects"]) == ["builtin_box", "builtin_sphere"]
    stats = json.loads((out / "stats.json").read_text())
    ref = reference_run(tmp_path_factory)
    ref_stats = json.loads((ref / "stats.json").read_text())
    assert stats["all"]["attempts"] == ref_stats["all"]["attempts"] == 32
    assert stats["all"]["successes"] == ref_stats["all"]["successes"]
    # every grasp array equals the single-process run's (the config hash names the shard)
    for o in merged["objects"]:
        for tag, e in o["sizes"].items():
            a = ds.load_unit(out / e["file"])
            b = ds.load_unit(ref / e["file"].split("/", 1)[1])
            for k in a:
                if k != "config_hash" and isinstance(a[k], np.ndarray):
                    np.testing.assert_array_equal(a[k], b[k], err_msg=f"{o['name']} {tag} {k}")
    # an incomplete set of shards is refused, naming the problem
    (out / "shard-001-of-002" / "manifest.json").unlink()
    assert merge_main([str(out)]) == 2
    assert "no readable manifest" in capsys.readouterr().err

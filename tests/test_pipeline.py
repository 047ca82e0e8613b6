"""The pipeline end to end on tiny configs: resume after SIGKILL, bad input, sharding, the CLI.

The refiner here is the identity (ADMM with rho = 0 and no hand motion: the candidates come back
unchanged, the initialisation filters act as the GPU filter), a real if trivial refiner; the ADMM
refiner has its own tests.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mjx_graspadmm import dataset as ds
from mjx_graspadmm.config import load_config
from tests.conftest import REPO_ROOT

# 2 objects x 2 sizes x 8 attempts, short alignment: one small compile shared by every test.
# Without template bootstrapping every object-size is independent of the others, which the
# order and multi-process tests check (tests/test_template_library.py runs it on).
TINY = ["init.hypotheses=64", "init.attempts=8", "init.surface_points=32", "init.align_steps=10",
        "objects.sizes=[0.08, 0.12]", "run.scale=full", "run.progress=false",
        "validate.workers=2", "admm.batch_size=8", "templates.bootstrap=false"]
OBJECTS = ("box", "sphere")


def identity_refine(obj, cands, required, sharding=None):
    """The refiner protocol (mjx_graspadmm.stages): a RefineResult-like dict of the candidates
    unchanged, two-step traces."""
    c = {k: np.asarray(getattr(cands, k)) for k in (
        "root_pos", "root_quat", "joints", "hand_points", "object_points", "object_normals",
        "mask", "body_index", "template", "metric", "penetration", "valid")}
    n = len(c["root_pos"])
    identity_refine.last_sharding = sharding
    identity_refine.last_input_sharding = getattr(cands.root_pos, "sharding", None)
    return dict(c, gpu_pass=c.pop("valid"), residual_trace=np.zeros((2, n)),
                metric_trace=np.stack([c["metric"]] * 2),
                penetration_trace=np.stack([c["penetration"]] * 2))


def builtin(names=OBJECTS):
    from mjx_graspadmm.assets.procedural import builtin_object
    return [builtin_object(n) for n in names]


def make_pipeline(out, extra=(), objects=None, refine_fn=identity_refine):
    from mjx_graspadmm.pipeline import Pipeline
    cfg = load_config(None, TINY + [f"run.output={out}"] + list(extra))
    return Pipeline(cfg, objects=builtin() if objects is None else objects, refine_fn=refine_fn)


_CACHE: dict = {}


def reference_run(tmp_path_factory) -> Path:
    """One uninterrupted run shared by this module, test_export and test_render."""
    if "ref" not in _CACHE:
        out = tmp_path_factory.mktemp("ref") / "run"
        summary = make_pipeline(out).run()
        _CACHE["ref"] = out
        _CACHE["summary"] = summary
    return _CACHE["ref"]


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    return reference_run(tmp_path_factory)


def _units(run: Path) -> dict:
    return {p.relative_to(run).as_posix(): ds.load_unit(p) for p in ds.find_units(run)}


def assert_same_dataset(a: Path, b: Path, units: int = 4):
    ua, ub = _units(a), _units(b)
    assert sorted(ua) == sorted(ub) and len(ua) == units
    for k in ua:
        assert sorted(ua[k]) == sorted(ub[k]), k
        for f in ua[k]:
            x, y = ua[k][f], ub[k][f]
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y, err_msg=f"{k}:{f}")
            else:
                assert x == y, (k, f)
    ma, mb = ds.read_manifest(a), ds.read_manifest(b)
    strip = lambda m: {o["name"]: {**o, "sizes": {  # noqa: E731
        s: {kk: vv for kk, vv in e.items() if not kk.startswith("seconds")}
        for s, e in o["sizes"].items()}} for o in m["objects"]}
    assert strip(ma) == strip(mb)
    assert ma["config_hash"] == mb["config_hash"]


# --------------------------------------------------------------------------- the dataset

def test_reference_run_writes_a_complete_dataset(ref):
    s = _CACHE["summary"]
    assert s.units_total == 4 and s.units_done == 4 and not s.units_failed
    m = json.loads((ref / "manifest.json").read_text())
    assert {"mjx_graspadmm", "mujoco", "jax"} <= set(m["versions"])
    assert m["seed"] == 0 and m["hand"]["name"] == "allegro_right"
    assert [o["status"] for o in m["objects"]] == ["done", "done"]
    assert all(len(o["content_hash"]) == 64 for o in m["objects"])
    for name in ("stats.json", "stats.md", "config.yaml"):
        assert (ref / name).is_file()
    stats = json.loads((ref / "stats.json").read_text())
    assert stats["all"]["attempts"] == 32 and "GSR" in stats["all"]
    assert "| GSR (%) |" in (ref / "stats.md").read_text()
    # Type-aware stats: the reference templates are all of one category, fingertip.
    assert set(stats["by_category"]) == set(m["template_categories"].values()) == {"fingertip"}
    assert stats["by_category"]["fingertip"]["attempts"] == 32
    u = ds.load_unit(next(iter(ds.find_units(ref))))
    assert list(u["template_category"]) == [m["template_categories"][str(t)]
                                            for t in u["template_name"]]
    nj = 16
    assert u["grasp_qpos"].shape == (8, 7 + nj) and u["squeeze_qpos"].shape == (8, 7 + nj)
    assert u["pregrasp_qpos"].shape == (8, 10, 7 + nj)
    assert u["trace_metric"].shape == (2, 8)
    assert set(u["stage"]) <= {"gpu_filter", "joint_limits", "penetration", "self_penetration",
                               "contact", "qp", "pregrasp", "disturbance", "ok"}
    # Every attempt is accounted for: a verdict per candidate, none left empty.
    assert all(len(s) for s in u["stage"])
    np.testing.assert_array_equal(u["stage"] == "gpu_filter", ~u["gpu_pass"])


def test_reference_run_matches_the_recorded_digest(ref):
    """Every dataset array of the reference run (built-in box and sphere, 2 sizes x 8
    attempts: initialisation, GPU-filter stand-in, CPU validation, dataset writer) is
    bit-identical to the digest recorded before the issue-17 redesign (tests/golden.py)."""
    from tests import golden

    golden.check("pipeline_reference_run", {
        f"{unit}:{field}": value for unit, arrays in _units(ref).items()
        for field, value in arrays.items()})


def test_same_seed_is_order_independent(ref, tmp_path):
    """Objects in the other order and a run of one object alone give identical files."""
    out = tmp_path / "rev"
    make_pipeline(out, objects=builtin(OBJECTS[::-1])).run()
    assert_same_dataset(ref, out)


# --------------------------------------------------------------------------- resume

SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, {repo!r})
    from tests.test_pipeline import make_pipeline
    make_pipeline({out!r}).run()
""")


def _run_child(out: Path, kill_at: str | None) -> subprocess.CompletedProcess:
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               JAX_COMPILATION_CACHE_DIR=str(REPO_ROOT / ".cache" / "jax"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="1")
    env.pop("MJX_GRASPADMM_KILL_AT", None)
    if kill_at:
        env["MJX_GRASPADMM_KILL_AT"] = kill_at
    return subprocess.run([sys.executable, "-c", SCRIPT.format(repo=str(REPO_ROOT),
                                                               out=str(out))],
                          env=env, capture_output=True, text=True, timeout=600)


def _snapshot(out: Path) -> dict:
    return {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in ds.find_units(out)}


def test_sigkill_at_three_points_then_resume_equals_uninterrupted(ref, tmp_path):
    out = tmp_path / "killed"
    # 1: killed after the 2nd unit's temp file is written, before its rename;
    # 2: killed after the 3rd file is in place, before the checkpoint records it;
    # 3: killed right after a checkpoint, before the manifest is rewritten.
    kills = ["unit_tmp_written:2", "unit_written:2", "checkpoint_saved:1"]
    done_before = []
    for kill in kills:
        before = _snapshot(out) if out.exists() else {}
        r = _run_child(out, kill)
        assert r.returncode == -signal.SIGKILL, (kill, r.returncode, r.stderr[-2000:])
        after = _snapshot(out)
        # Finished files are never rewritten by a later run.
        assert all(after[p] == v for p, v in before.items()), kill
        for p in ds.find_units(out):  # whatever is under a real name is complete
            assert ds.verify_unit(p, ds.load_unit(p)["unit_key"]), p
        done_before.append(len(after))
        if kill.startswith("unit_tmp_written"):  # a temp file is left behind ...
            assert list(out.rglob(".*.tmp-*"))
    assert done_before == [1, 3, 4]
    before = _snapshot(out)
    r = _run_child(out, None)
    assert r.returncode == 0, r.stderr[-3000:]
    assert not list(out.rglob(".*.tmp-*"))  # ... which the next start removed
    assert all(_snapshot(out)[p] == v for p, v in before.items())
    assert_same_dataset(ref, out)
    assert json.loads((out / "stats.json").read_text())["all"]["attempts"] == 32


def test_changed_config_in_same_output_is_refused(ref, tmp_path):
    from mjx_graspadmm.run_state import PipelineError
    out = tmp_path / "cfg"
    make_pipeline(out, objects=builtin(("box",)), extra=["objects.sizes=[0.08]"]).run()
    with pytest.raises(PipelineError, match=r"init\.attempts"):
        make_pipeline(out, objects=builtin(("box",)),
                      extra=["objects.sizes=[0.08]", "init.attempts=4"]).run()


# --------------------------------------------------------------------------- bad input

def _cli(args, capsys, refine_fn=identity_refine):
    from mjx_graspadmm.run import main
    rc = main(args, refine_fn=refine_fn)
    return rc, capsys.readouterr()


@pytest.mark.parametrize("override, names", [
    ("admm.rhoo=1", "admm.rhoo"),
    ("run.scale=huge", "run.scale"),
    ("run.log_level=LOUD", "run.log_level"),
    ("run.devices=64", "run.devices"),
    ("run.hand=/nonexistent/hand.xml:/nonexistent/spec.yaml", "/nonexistent/spec.yaml"),
    ("run.objects=/nonexistent/objects/*.obj", "run.objects"),
])
def test_bad_input_stops_before_any_work(override, names, tmp_path, capsys):
    out = tmp_path / "out"
    rc, cap = _cli(TINY + [f"run.output={out}", override], capsys)
    assert rc == 2 and names in cap.err, cap.err
    assert not out.exists()


def test_spec_not_matching_mjcf_stops_the_run(tmp_path, capsys):
    import yaml
    from mjx_graspadmm.assets.hands import HANDS_DIR
    spec = yaml.safe_load((HANDS_DIR / "allegro_right.yaml").read_text())
    spec["mjcf"] = str(HANDS_DIR / spec["mjcf"])
    spec["joints"] = ["ffj0_typo"] + spec["joints"][1:]
    p = tmp_path / "bad_spec.yaml"
    p.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    rc, cap = _cli(TINY + [f"run.output={out}", f"run.hand={spec['mjcf']}:{p}"], capsys)
    assert rc == 2 and "bad_spec.yaml" in cap.err and "ffj0_typo" in cap.err, cap.err
    assert not out.exists()


def test_missing_refiner_is_named(tmp_path, monkeypatch):
    from mjx_graspadmm.run_state import PipelineError
    pipe = make_pipeline(tmp_path / "o", objects=builtin(("box",)), refine_fn=None)
    monkeypatch.setitem(sys.modules, "mjx_graspadmm.admm", None)  # as if admm.py were absent
    # ... also when an earlier test imported it (the package then holds it as an attribute)
    import mjx_graspadmm
    monkeypatch.delattr(mjx_graspadmm, "admm", raising=False)
    with pytest.raises(PipelineError, match="refiner"):
        pipe.run()
    assert not (tmp_path / "o").exists()


def test_unreadable_object_is_recorded_and_the_run_goes_on(tmp_path, capsys):
    import trimesh
    objs = tmp_path / "objects"
    (objs / "good").mkdir(parents=True)
    (objs / "broken").mkdir()
    box = trimesh.creation.box((0.6, 0.4, 0.3))
    box.export(objs / "good" / "good.stl")
    box.export(objs / "good" / "contact0.stl")  # its own convex piece: no CoACD needed
    (objs / "broken" / "broken.obj").write_text("v 1 2\nf 1 2 x\nthis is not a mesh\n")
    out = tmp_path / "out"
    rc, cap = _cli(TINY + [f"run.output={out}", f"run.objects={objs}",
                           "objects.sizes=[0.08]", f"objects.cache_dir={tmp_path / 'cache'}"],
                   capsys)
    assert rc == 0, cap.err
    m = ds.read_manifest(out)
    st = {o["name"]: o for o in m["objects"]}
    assert st["good"]["status"] == "done" and st["broken"]["status"] == "failed"
    assert st["broken"]["reason"] and "broken" in cap.err
    assert len(ds.find_units(out)) == 1
    assert "| GSR (%) |" in cap.out


def test_nan_candidates_fail_alone_and_failing_batch_is_contained(tmp_path):
    def nan_refine(obj, cands, required, sharding=None):
        r = identity_refine(obj, cands, required)
        r["root_pos"] = r["root_pos"].copy()
        r["root_pos"][[0, 3]] = np.nan
        r["gpu_pass"] = np.ones(len(r["gpu_pass"]), bool)  # the refiner's filter missed them
        return r

    out = tmp_path / "nan"
    make_pipeline(out, objects=builtin(("box",)), extra=["objects.sizes=[0.08]"],
                  refine_fn=nan_refine).run()
    (u,) = [ds.load_unit(p) for p in ds.find_units(out)]
    assert list(np.nonzero(u["stage"] == "nan")[0]) == [0, 3]
    others = np.setdiff1d(np.arange(8), [0, 3])
    assert all(s not in ("nan", "gpu_filter", "") for s in u["stage"][others])  # validated
    assert np.isfinite(u["ho_penetration_m"][others]).all()

    calls = []

    def flaky(obj, cands, required, sharding=None):
        calls.append(len(cands.root_pos))
        if len(calls) == 2:
            raise FloatingPointError("boom")
        return identity_refine(obj, cands, required)

    out2 = tmp_path / "flaky"
    make_pipeline(out2, objects=builtin(("box",)),
                  extra=["objects.sizes=[0.08]", "admm.batch_size=4"], refine_fn=flaky).run()
    (u,) = [ds.load_unit(p) for p in ds.find_units(out2)]
    assert calls == [4, 4]
    assert list(u["stage"][4:]) == ["refine_error"] * 4
    assert "refine_error" not in set(u["stage"][:4])


def test_object_names_cannot_escape_the_output(tmp_path):
    from mjx_graspadmm.assets.objects import make_asset
    from mjx_graspadmm.assets.procedural import box_mesh
    v, f, *_ = box_mesh()
    evil = make_asset("../../../evil/..", v, f, [v], sources=("x",))
    out = tmp_path / "a" / "run"
    make_pipeline(out, objects=[evil], extra=["objects.sizes=[0.08]"]).run()
    files = [p for p in tmp_path.rglob("*.npz")]
    assert files and all(out.resolve() in p.resolve().parents for p in files)
    assert not (tmp_path / "evil").exists()


# --------------------------------------------------------------------------- sharding

SHARD_SCRIPT = textwrap.dedent("""
    import sys, json
    sys.path.insert(0, {repo!r})
    import jax, numpy as np
    assert jax.device_count() == 4, jax.devices()
    from tests.test_pipeline import make_pipeline, builtin, identity_refine
    out = {{}}
    for dev in (1, 4):
        p = make_pipeline({tmp!r} + f"/d{{dev}}", extra=[f"run.devices={{dev}}"],
                          objects=builtin(("box",)))
        so = builtin(("box",))[0].scaled(0.08)
        c = p.initialise(so, 1234)
        res, err = p.refine(so, c)
        out[dev] = {{"cands": {{k: np.asarray(v).tolist() for k, v in vars(c).items()}},
                     "res": {{k: np.asarray(v).tolist() for k, v in res.items()}},
                     "in_devices": len(identity_refine.last_input_sharding.device_set),
                     "sharding_passed": identity_refine.last_sharding is not None,
                     "mesh": 0 if p.mesh is None else p.mesh.size}}
    print("RESULT" + json.dumps(out))
""")


def test_sharded_candidates_on_4_cpu_devices_equal_unsharded(tmp_path):
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS="--xla_force_host_platform_device_count=4",
               JAX_COMPILATION_CACHE_DIR=str(REPO_ROOT / ".cache" / "jax"))
    r = subprocess.run([sys.executable, "-c", SHARD_SCRIPT.format(repo=str(REPO_ROOT),
                                                                  tmp=str(tmp_path))],
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.split("RESULT", 1)[1])
    one, four = out["1"], out["4"]
    assert one["mesh"] == 0 and four["mesh"] == 4
    assert one["in_devices"] == 1 and four["in_devices"] == 4 and four["sharding_passed"]
    for part in ("cands", "res"):
        for k in one[part]:
            np.testing.assert_allclose(np.asarray(four[part][k], float),
                                       np.asarray(one[part][k], float), rtol=0, atol=1e-6,
                                       err_msg=f"{part}.{k}")


def test_bench_validate_survivors_reproduces_the_runs_verdicts(ref):
    """``bench/validate.py --survivors`` rebuilds each object-size from its file (pieces, centre
    of mass, required fingers from the run's config) and re-validates the GPU survivors: as many
    grasps as the files' ``gpu_pass`` count, every stage equal to the file's (the validation is
    deterministic)."""
    from bench import validate as bench_validate

    units = bench_validate.load_survivors([ref])
    expected = sum(int(ds.load_unit(p)["gpu_pass"].sum()) for p in ds.find_units(ref))
    assert sum(len(g) for _, g, _, _ in units) == expected > 0
    for val, grasps, req, stages in units:
        got = [v.stage for v in val.validate(grasps, required_groups=req, workers=1)]
        assert got == [str(s) for s in stages]


def test_bench_revalidate_replays_the_runs_verdicts(ref, tmp_path):
    """``bench/revalidate.py`` validates a run's saved attempts again: with the run's own
    settings every one of the 32 attempts keeps its stage (stopped before the validation:
    kept; the rest validated again, deterministic), and the records keep their format;
    ``squeeze_forces=jax`` changes at most the squeeze-decided verdicts (the filters and QP
    stages stay)."""
    from bench import revalidate
    from mjx_graspadmm import schema

    recs = [r for p in ds.find_units(ref) for r in schema.unit_records(ds.load_unit(p))]
    assert len(recs) == 32
    pipe = make_pipeline(tmp_path / "unused")
    objects = {o.name: o for o in pipe.load_objects()}
    again = revalidate.revalidate(pipe, objects, {"admm": recs}, workers=1, log=lambda s: None)
    assert [r["stage"] for r in again["admm"]] == [r["stage"] for r in recs]
    assert all(sorted(a) == sorted(b) for a, b in zip(again["admm"], recs))
    jax = make_pipeline(tmp_path / "unused2", ["validate.squeeze_forces=jax"])
    other = revalidate.revalidate(jax, objects, {"admm": recs}, workers=1, log=lambda s: None)
    squeezed = {"ok", "disturbance"}
    assert all(a["stage"] == b["stage"] or {a["stage"], b["stage"]} <= squeezed
               for a, b in zip(other["admm"], recs))
    s = revalidate.summary(recs, again["admm"])
    assert s["changed"] == 0 and s["gsr_after"] == s["gsr_before"]

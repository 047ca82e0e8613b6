"""Dataset files: atomic writes, safe names, per-object-size seeds, verification."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from mjx_graspadmm import dataset as ds


def test_atomic_write_keeps_the_old_file_when_interrupted_before_rename(tmp_path):
    p = tmp_path / "a" / "f.npz"
    ds.save_npz_atomic(p, {"x": np.arange(3), "format": ds.FORMAT, "unit_key": "k"})

    class Interrupted(Exception):
        pass

    def hook(_):
        raise Interrupted  # an error between the temp write and os.replace (e.g. disk full)

    with pytest.raises(Interrupted):
        ds.save_npz_atomic(p, {"x": np.arange(5), "format": ds.FORMAT, "unit_key": "k"}, hook)
    np.testing.assert_array_equal(np.load(p)["x"], np.arange(3))  # old content, intact
    assert sorted(x.name for x in p.parent.iterdir()) == ["f.npz"]  # the temp file is removed
    # A SIGKILL at that point leaves the temp file (tests/test_pipeline.py kills for real); the
    # next run removes it.
    (p.parent / f".f.npz.tmp-{os.getpid()}").write_bytes(b"partial")
    assert ds.remove_stale_temp_files(tmp_path) == 1
    assert sorted(x.name for x in p.parent.iterdir()) == ["f.npz"]


def test_config_and_render_writes_use_the_swept_temp_files(tmp_path, monkeypatch):
    """save_config and the render PNGs write through fileio: their temp files sit next to the
    target and match the pattern remove_stale_temp_files sweeps after a kill."""
    import fnmatch

    from mjx_graspadmm import fileio, render
    from mjx_graspadmm.config import Config, save_config

    class Killed(Exception):
        pass

    temps = []

    def killed(src, dst):
        temps.append((Path(src), Path(dst)))
        raise Killed

    monkeypatch.setattr(fileio.os, "replace", killed)
    with pytest.raises(Killed):
        save_config(Config(), tmp_path / "config.yaml")
    traces = ("trace_residual", "trace_metric", "trace_penetration")
    unit = {"passed": np.array([True, False]), **{k: np.ones((3, 2)) for k in traces}}
    with pytest.raises(Killed):
        render.convergence_plot([unit], tmp_path / "render" / "convergence.png")
    monkeypatch.undo()
    assert [d.name for _, d in temps] == ["config.yaml", "convergence.png"]
    for src, dst in temps:
        assert src.parent == dst.parent and fnmatch.fnmatch(src.name, fileio.TEMP_GLOB), src
        assert not src.exists()  # removed on the error; a SIGKILL would leave it to the sweep


def test_verify_unit_rejects_truncated_and_foreign_files(tmp_path):
    p = tmp_path / "u.npz"
    ds.save_npz_atomic(p, {"x": np.random.default_rng(0).normal(size=4000),
                           "format": ds.FORMAT, "unit_key": "obj-1/size_0.1000"})
    assert ds.verify_unit(p, "obj-1/size_0.1000")
    assert not ds.verify_unit(p, "obj-2/size_0.1000")
    data = p.read_bytes()
    (tmp_path / "t.npz").write_bytes(data[: len(data) // 2])
    assert not ds.verify_unit(tmp_path / "t.npz", "obj-1/size_0.1000")
    assert not ds.verify_unit(tmp_path / "missing.npz", "obj-1/size_0.1000")


@pytest.mark.parametrize("name", ["../../etc/passwd", "..", "/abs/path", "a/../../b", "", "~x"])
def test_names_stay_inside_the_output(tmp_path, name):
    rel = ds.unit_relpath(name, "0123456789abcdef", 0.1)
    assert ".." not in rel and not rel.startswith("/")
    p = ds.inside(tmp_path, rel)
    assert tmp_path.resolve() in p.parents
    with pytest.raises(ValueError, match="escapes"):
        ds.inside(tmp_path, "../x.npz")


def test_unit_seed_depends_on_seed_object_and_size_only():
    a = ds.unit_seed(0, "h1", 0.1)
    assert a == ds.unit_seed(0, "h1", 0.1000000001)  # same size tag
    assert len({a, ds.unit_seed(1, "h1", 0.1), ds.unit_seed(0, "h2", 0.1),
                ds.unit_seed(0, "h1", 0.12)}) == 4
    assert 0 <= a < 2 ** 31

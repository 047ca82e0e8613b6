"""Faults while running: a validation worker killed mid-grasp, a full disk during a write, a
corrupt object-size file and a corrupt checkpoint in the output. Each must cost at most the work
it touched, name itself, and leave a folder that the same command resumes to the uninterrupted
result (``assert_same_dataset`` against the shared reference run)."""

from __future__ import annotations

import errno
import os
import shutil

import numpy as np
import pytest

from mjx_graspadmm import dataset as ds
from tests.test_pipeline import assert_same_dataset, make_pipeline, reference_run


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    return reference_run(tmp_path_factory)


# --------------------------------------------------------------------------- validation worker

def _box_grasps(n=4):
    """n copies of one hand pose well clear of a 6 cm box (they reach the simulations)."""
    from mjx_graspadmm.validate import Grasps
    return Grasps(root_pos=np.tile([0.0, 0.0, 0.3], (n, 1)),
                  root_quat=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), joints=np.zeros((n, 16)))


def test_killed_validation_worker_costs_only_its_grasp(tmp_path, monkeypatch):
    """Grasp 1's worker dies every time: retried once alone, then ``validate_error``. Grasp 2's
    worker dies once: the retry gives its real verdict. Grasps 0 and 3 are untouched. The
    verdicts of the survivors equal an undisturbed validation's."""
    from mjx_graspadmm.assets.hands import load_hand
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.validate import Validator

    box = np.array([[x, y, z] for x in (-.03, .03) for y in (-.03, .03) for z in (-.03, .03)])
    cfg = load_config(None, ["validate.workers=2"])
    val = Validator(load_hand("allegro_right"), [box], np.zeros(3), cfg)
    grasps = _box_grasps()
    # Undisturbed: the contact filter rejects a hand 30 cm away, so skip the filters' verdicts
    # and send every grasp to the simulations (filters=False: external grasps).
    clean = val.validate(grasps, filters=False, workers=2)
    assert [v.stage for v in clean] == ["disturbance"] * 4  # a free object with nothing holding it

    original = Validator.simulate_one
    once = tmp_path / "died_once"

    def dying(self, g, i, v, pr, qp):
        if i == 2 and not once.exists():
            once.touch()
            os._exit(1)  # as a SIGKILL or the OOM killer would leave it: no exception, no result
        if i == 1:
            os._exit(1)
        return original(self, g, i, v, pr, qp)

    monkeypatch.setattr(Validator, "simulate_one", dying)  # the forked workers inherit it
    got = val.validate(grasps, filters=False, workers=2)
    assert got[1].stage == "validate_error" and "died twice" in got[1].detail
    for i in (0, 2, 3):
        assert (got[i].stage, got[i].direction) == (clean[i].stage, clean[i].direction), i
        assert got[i].displacement_m == pytest.approx(clean[i].displacement_m, abs=1e-9)
    assert once.exists()


# --------------------------------------------------------------------------- output faults

def _copy(ref, dst):
    shutil.copytree(ref, dst)
    return dst


def test_full_disk_stops_the_run_keeps_nothing_partial_and_resume_continues(ref, tmp_path,
                                                                           monkeypatch):
    from mjx_graspadmm.run_state import OutputError
    out = _copy(ref, tmp_path / "full")
    units = sorted(ds.find_units(out))
    for p in units[1:3]:  # two object-sizes still to do
        p.unlink()
    kept = {p: p.read_bytes() for p in (units[0], units[3])}
    real_fsync = ds.os.fsync
    unit_writes = []

    def full_disk(fd):
        if "size_" in os.readlink(f"/proc/self/fd/{fd}"):  # an object-size file
            unit_writes.append(fd)
            if len(unit_writes) >= 2:  # the first one is written, then the disk is full
                raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(ds.os, "fsync", full_disk)
    with pytest.raises(OutputError, match="No space left on device.*resume"):
        make_pipeline(out).run()
    monkeypatch.setattr(ds.os, "fsync", real_fsync)
    assert not list(out.rglob(".*.tmp-*"))  # nothing partial under a temporary name ...
    for p in ds.find_units(out):  # ... or a real one
        assert ds.verify_unit(p, ds.load_unit(p)["unit_key"]), p
    assert all(p.read_bytes() == b for p, b in kept.items())
    assert len(ds.find_units(out)) == 3  # 2 kept + the one written before the disk filled
    make_pipeline(out).run()
    assert_same_dataset(ref, out)


def test_corrupt_unit_file_and_checkpoint_are_rebuilt_on_resume(ref, tmp_path, caplog):
    out = _copy(ref, tmp_path / "corrupt")
    units = sorted(ds.find_units(out))
    bad = units[2]
    data = bad.read_bytes()
    bad.write_bytes(data[: len(data) // 2])  # truncated, under its real name
    intact = {p: p.stat().st_mtime_ns for p in units if p != bad}
    for f in (out / "checkpoint").rglob("*"):
        if f.is_file():
            f.write_bytes(b"\x00garbage")
    with caplog.at_level("WARNING", logger="mjx_graspadmm"):
        summary = make_pipeline(out).run()
    text = caplog.text
    assert "checkpoint" in text and "unreadable" in text, text
    assert f"{bad}: incomplete or corrupt" in text, text
    assert summary.units_done == 4
    assert {p: p.stat().st_mtime_ns for p in units if p != bad} == intact  # never redone
    assert bad.read_bytes() != data[: len(data) // 2]
    assert_same_dataset(ref, out)

"""The method registry: each named method is the configured ADMM mode with its overrides."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjx_graspadmm import methods
from mjx_graspadmm.config import load_config


def test_every_method_is_the_config_with_its_overrides():
    cfg = load_config(None, ["admm.mode=fixed_contact"])  # the registry starts from ADMM mode
    got = {n: methods.load(n, cfg) for n in methods.REGISTRY}
    assert list(got) == ["admm", "fixed_contact", "rho_inf", "rho_0", "rho_1e2", "rho_1e4",
                         "no_annealing", "no_init"]  # the paper's Table I / IV order
    rho = {n: float(p.rho) for n, p in got.items()}
    assert rho == {"admm": 1e3, "fixed_contact": 1e3, "rho_inf": math.inf, "rho_0": 0.0,
                   "rho_1e2": 1e2, "rho_1e4": 1e4, "no_annealing": 1e3, "no_init": 1e3}
    assert [n for n, p in got.items() if bool(p.baseline)] == ["fixed_contact"]
    assert [n for n, p in got.items() if not bool(p.annealing)] == ["no_annealing"]
    iters = {n: int(p.iterations) for n, p in got.items()}
    assert iters.pop("fixed_contact") == cfg.admm.baseline_iterations
    assert set(iters.values()) == {cfg.admm.iterations}
    assert all(np.isclose(float(p.filter_mu), cfg.quality.filter_mu) for p in got.values())
    assert [n for n, m in methods.REGISTRY.items() if m.init == methods.RANDOM] == ["no_init"]


def test_unknown_method_names_the_choices():
    with pytest.raises(KeyError, match="rho_1e2"):
        methods.load("rho_1e3", load_config(None))


def test_variants_change_only_the_target_offset_and_the_spring_holding():
    cfg = load_config(None)
    base = methods.load("admm", cfg)
    assert np.isclose(float(base.contact_distance), cfg.admm.contact_distance)
    assert not bool(base.hold_springs)
    held = methods.load("admm", load_config(None, ["admm.spring_update=step"]))
    assert bool(held.hold_springs)
    got = {n: methods.load(n, cfg) for n in methods.VARIANTS}
    assert {n: (round(float(p.contact_distance), 6), bool(p.hold_springs))
            for n, p in got.items()} == {
        "admm_surface_target": (0.0, False), "admm_offset_target": (1e-3, False),
        "admm_held_springs": (0.0, True),
        "fixed_contact_surface_target": (0.0, False)}
    assert bool(got.pop("fixed_contact_surface_target").baseline)
    for p in got.values():  # everything else is the configured ADMM
        assert (float(p.rho), bool(p.annealing), bool(p.baseline), int(p.iterations)) == (
            float(base.rho), True, False, cfg.admm.iterations)
    assert not set(methods.VARIANTS) & set(methods.REGISTRY)

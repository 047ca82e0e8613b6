"""Config loading: defaults = configs/default.yaml, overrides, and named errors."""

from __future__ import annotations

import math

import pytest

from mjx_graspadmm.config import Config, ConfigError, load_config, save_config, to_dict
from tests.conftest import REPO_ROOT


def test_default_yaml_equals_builtin_defaults():
    cfg = load_config(REPO_ROOT / "configs" / "default.yaml")
    assert cfg == Config()
    # The paper's rho = 1e3 and the authors' grasp_admm.yaml (iterations, step, substeps,
    # spring stiffness, dual reset): spot-check 6 constants.
    assert (cfg.admm.iterations, cfg.admm.rho, cfg.admm.step_size) == (50, 1e3, 2e-4)
    assert (cfg.admm.substeps, cfg.admm.spring_k, cfg.admm.lambda_reset) == (10, 500.0, 2e-2)


def test_overrides_apply_in_order_and_parse_types():
    cfg = load_config(None, ["admm.rho=inf", "admm.iterations=100", "objects.sizes=[0.1, 0.2]",
                             "admm.annealing=false", "run.output=out/x", "admm.rho=1e2"])
    assert cfg.admm.rho == 100.0 and cfg.admm.iterations == 100
    assert cfg.objects.sizes == (0.1, 0.2) and cfg.admm.annealing is False
    assert cfg.run.output == "out/x"
    assert math.isinf(load_config(None, ["admm.rho=inf"]).admm.rho)


@pytest.mark.parametrize("override, names", [
    ("admm.rhoo=1", "admm.rhoo"),
    ("admmm.rho=1", "admmm"),
    ("admm.iterations=1.5", "admm.iterations"),
    ("admm.annealing=3", "admm.annealing"),
    ("objects.sizes=0.1", "objects.sizes"),
    ("scene.hand_solref=[1,2,3]", "scene.hand_solref"),
    ("admm.mode=magic", "admm.mode"),
    ("admm.iterations=0", "admm.iterations"),
    ("admm.rho", "admm.rho"),
    ("admm.step_size=nan", "admm.step_size"),
])
def test_bad_overrides_name_the_key(override, names):
    with pytest.raises(ConfigError, match=names.replace(".", r"\.")):
        load_config(None, [override])


def test_bad_file_names_the_file_and_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("admm:\n  rho: fast\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*admm\.rho"):
        load_config(p)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.yaml")


def test_saved_effective_config_round_trips(tmp_path):
    cfg = load_config(None, ["admm.rho=inf", "init.attempts=7"])
    save_config(cfg, tmp_path / "config.yaml")
    assert load_config(tmp_path / "config.yaml") == cfg
    assert to_dict(cfg)["admm"]["rho"] == "inf"


def test_every_config_key_is_documented_in_readme():
    import re
    readme = (REPO_ROOT / "README.md").read_text()
    missing = []
    for sec, values in to_dict(Config()).items():
        for key in values:
            grouped = re.search(rf"`{sec}\.[a-z_]+`?,[^|]*\b{key}\b", readme)
            if f"`{sec}.{key}`" not in readme and not grouped:
                missing.append(f"{sec}.{key}")
    assert missing == []

"""The refinement methods of the GraspADMM paper's Tables I and IV, by name.

A method is a mode of the one compiled ADMM program (:class:`~mjx_graspadmm.admm.AdmmParams`)
plus the initialisation it starts from, so every method refines in the same batch:

- ``admm``: ours (rho = 1e3 from the config, dual annealing);
- ``fixed_contact``: Dexonomy's refinement (fixed targets and hand points, springs along and
  across the normal, ``admm.baseline_iterations`` iterations, early stop);
- ``rho_inf``, ``rho_0``, ``rho_1e2``, ``rho_1e4``: the penalty ablation (Table IV);
- ``no_annealing``: the dual never reset;
- ``no_init``: ADMM from randomly turned hands instead of the sampled initialisation.

:data:`VARIANTS` are further modes for A/B runs (``bench/quality.py --methods``), not in the
paper's tables: ``admm_surface_target`` aims the hand points at the object surface itself, as
Dexonomy's code does (the 1 mm inflation then stops them, so they press and the dual grows;
the default since ``admm.contact_distance`` = 0), ``admm_offset_target`` 1 mm outside it (the
earlier default); ``admm_held_springs`` adds Dexonomy's spring torques held over each hand step;
``fixed_contact_surface_target`` is the fixed-contact baseline aiming at the surface.

``load(name, cfg)`` gives the method's parameters for a config.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from mjx_graspadmm.admm import AdmmParams
from mjx_graspadmm.config import Config

SAMPLED, RANDOM = "sampled", "random"   # initialisations: Dexonomy's sampling, random turns


@dataclasses.dataclass(frozen=True)
class Method:
    """Overrides of the config's refinement (None: as configured) and the initialisation."""

    rho: float | None = None
    annealing: bool | None = None
    baseline: bool = False
    init: str = SAMPLED
    contact_distance: float | None = None
    hold_springs: bool | None = None


# In the paper's Table I / IV order.
REGISTRY = {
    "admm": Method(),
    "fixed_contact": Method(baseline=True),
    "rho_inf": Method(rho=math.inf),
    "rho_0": Method(rho=0.0),
    "rho_1e2": Method(rho=1e2),
    "rho_1e4": Method(rho=1e4),
    "no_annealing": Method(annealing=False),
    "no_init": Method(init=RANDOM),
}
VARIANTS = {
    "admm_surface_target": Method(contact_distance=0.0),
    "admm_offset_target": Method(contact_distance=1e-3),
    "admm_held_springs": Method(contact_distance=0.0, hold_springs=True),
    "fixed_contact_surface_target": Method(baseline=True, contact_distance=0.0),
}
ALL = {**REGISTRY, **VARIANTS}   # every name load() takes


def load(name: str, cfg: Config) -> AdmmParams:
    """The ADMM parameters of method ``name`` under ``cfg`` (KeyError names the choices)."""
    if name not in ALL:
        raise KeyError(f"unknown method {name!r}; one of {', '.join(ALL)}")
    m = ALL[name]
    p = AdmmParams.from_config(dataclasses.replace(cfg, admm=dataclasses.replace(
        cfg.admm, mode="admm")))
    if m.baseline:
        p = dataclasses.replace(p, baseline=jnp.bool_(True),
                                iterations=jnp.int32(cfg.admm.baseline_iterations))
    if m.rho is not None:
        p = dataclasses.replace(p, rho=jnp.float32(m.rho))
    if m.annealing is not None:
        p = dataclasses.replace(p, annealing=jnp.bool_(m.annealing))
    if m.contact_distance is not None:
        p = dataclasses.replace(p, contact_distance=jnp.float32(m.contact_distance))
    if m.hold_springs is not None:
        p = dataclasses.replace(p, hold_springs=jnp.bool_(m.hold_springs))
    return p

"""mjx_graspadmm: GPU-batched GraspADMM dexterous grasp synthesis on MuJoCo MJX."""

import os as _os

__version__ = "0.1.0"

# XLA:CPU's concurrency-optimised thunk scheduler (jaxlib 0.10) can leave a computation waiting
# forever with every worker idle: the Shadow hand's 32-candidate refinement on 2 cores hung in
# 6 of 6 runs with it (other XLA flags or not) and finished with it off. XLA reads the flags when
# its CPU backend starts, i.e. at the first computation, so setting them here is in time unless
# a computation ran before this package was imported. A flag the user set wins.
_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"
if _FLAG not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = f"{_os.environ.get('XLA_FLAGS', '')} {_FLAG}=false".strip()

__all__ = ["Pipeline", "__version__"]


def __getattr__(name):
    # Lazy, so that light entry points (e.g. ``python -m mjx_graspadmm.render``, which must set
    # MUJOCO_GL before MuJoCo is imported) do not import JAX and MuJoCo with the package.
    if name == "Pipeline":
        from mjx_graspadmm.pipeline import Pipeline
        return Pipeline
    raise AttributeError(f"module 'mjx_graspadmm' has no attribute {name!r}")

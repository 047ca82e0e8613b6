"""mjx_graspadmm: GPU-batched GraspADMM dexterous grasp synthesis on MuJoCo MJX."""

__version__ = "0.1.0"

__all__ = ["Pipeline", "__version__"]


def __getattr__(name):
    # Lazy, so that light entry points (e.g. ``python -m mjx_graspadmm.render``, which must set
    # MUJOCO_GL before MuJoCo is imported) do not import JAX and MuJoCo with the package.
    if name == "Pipeline":
        from mjx_graspadmm.pipeline import Pipeline
        return Pipeline
    raise AttributeError(f"module 'mjx_graspadmm' has no attribute {name!r}")

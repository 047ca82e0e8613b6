"""mjx_graspadmm: GPU-batched GraspADMM dexterous grasp synthesis on MuJoCo MJX."""

__version__ = "0.1.0"

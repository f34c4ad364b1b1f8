"""MuJoCo Warp backend: the MuJoCo scene batched on one Warp device, CPU or CUDA (see backend.py, runtime.py)."""

from bgr.backends.mujoco_warp.runtime import start

start()     # before mujoco_warp loads: quiet Warp, kernels cached in bgr's cache folder

from bgr.backends.mujoco_warp.backend import MujocoWarpBackend  # noqa: E402

BACKEND = MujocoWarpBackend

__all__ = ["BACKEND", "MujocoWarpBackend"]

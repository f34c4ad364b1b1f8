"""MuJoCo backend: batched CPU worlds on mujoco.batch.Batch (see backend.py, scene.py)."""

from bgr.backends.mujoco.backend import MujocoBackend

BACKEND = MujocoBackend

__all__ = ["BACKEND", "MujocoBackend"]

"""MuJoCo backend: batched CPU worlds on mujoco.batch.Batch (see backend.py, scene.py, render.py)."""

from bgr.backends.mujoco.backend import MujocoBackend

BACKEND = MujocoBackend

__all__ = ["BACKEND", "MujocoBackend"]

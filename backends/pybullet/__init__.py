"""PyBullet backend: SI joint PD with gravity compensation as explicit torques, one DIRECT client per world."""

from bgr.backends.pybullet.backend import PybulletBackend

BACKEND = PybulletBackend

__all__ = ["BACKEND", "PybulletBackend"]

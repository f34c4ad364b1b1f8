"""SAPIEN 3 backend (PhysX CPU, no render system): `BACKEND` is the class the registry builds."""

from bgr.backends.sapien.backend import SapienBackend

BACKEND = SapienBackend

__all__ = ["BACKEND", "SapienBackend"]

"""Physics backends behind one contract; the only place in bgr that imports a simulator.

Backends register by name and are imported lazily, so a missing engine only matters when asked for.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from bgr.errors import BgrError

if TYPE_CHECKING:
    from bgr.backends.base import Backend
    from bgr.scene import SceneSpec

# name -> (module with a `BACKEND` class attribute, the Python package it needs)
_REGISTRY: dict[str, tuple[str, str]] = {
    "mujoco": ("bgr.backends.mujoco", "mujoco"),
    "sapien": ("bgr.backends.sapien", "sapien"),
    "pybullet": ("bgr.backends.pybullet", "pybullet"),
    "mujoco_warp": ("bgr.backends.mujoco_warp", "mujoco_warp"),
}


class BackendUnavailable(BgrError, RuntimeError):
    """The requested backend is unknown or its engine is not installed."""


def register_backend(name: str, module: str, requires: str) -> None:
    """Register a backend class found as `module.BACKEND`, importable when package `requires` is."""
    _REGISTRY[name] = (module, requires)


def _installed(package: str) -> bool:
    return importlib.util.find_spec(package) is not None


def registered_backends() -> list[str]:
    return sorted(_REGISTRY)


def available_backends() -> list[str]:
    """Registered backends whose engine is installed."""
    return [name for name in registered_backends() if _installed(_REGISTRY[name][1])]


def backend_class(name: str) -> type["Backend"]:
    """The backend class for `name`; refuses unknown or uninstalled engines, listing the available ones."""
    if name not in _REGISTRY:
        raise BackendUnavailable(
            f"unknown backend {name!r}; available: {', '.join(available_backends()) or 'none'}"
        )
    module, requires = _REGISTRY[name]
    if not _installed(requires):
        raise BackendUnavailable(
            f"backend {name!r} needs the Python package {requires!r}, which is not installed "
            f"(pip install 'bgr[{name}]'); available: {', '.join(available_backends()) or 'none'}"
        )
    return importlib.import_module(module).BACKEND


def make_backend(name: str, scene: "SceneSpec", num_envs: int, **kwargs) -> "Backend":
    """Build `num_envs` worlds of `scene` on backend `name`."""
    return backend_class(name)(scene, num_envs, **kwargs)

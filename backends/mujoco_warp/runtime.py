"""Warp start-up for bgr: quiet, kernel cache in bgr's cache folder, device choice, host views of device arrays."""

from __future__ import annotations

import os

import numpy as np
import warp as wp

from bgr.cache import cache_dir

_STARTED = False


def start() -> None:
    """Initialise Warp once: no banner, kernels cached under bgr's cache (unless $WARP_CACHE_PATH is set)."""
    global _STARTED
    if _STARTED:
        return
    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING      # no per-module load report (Warp >= 1.19 logs them at INFO)
    if not os.environ.get("WARP_CACHE_PATH"):
        wp.config.kernel_cache_dir = str(cache_dir("warp"))
    wp.init()
    _STARTED = True


def resolve_device(device: str | None) -> wp.context.Device:
    """The Warp device named `device` ("cpu", "cuda", "cuda:0"), or Warp's preferred one (a GPU if there is one)."""
    start()
    if device is None:
        return wp.get_preferred_device()
    if str(device).startswith("cuda") and not wp.is_cuda_available():
        raise ValueError(f"device {device!r}: Warp finds no CUDA device on this machine (devices: "
                         f"{', '.join(str(d) for d in wp.get_devices())})")
    try:
        return wp.get_device(str(device))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"device {device!r}: not a Warp device ({exc})") from None


class HostMirror:
    """numpy access to Warp arrays: a view that writes through on the CPU, a copy written back on a GPU."""

    def __init__(self, device: wp.context.Device):
        self.on_cpu = device.is_cpu

    def read(self, arr: wp.array) -> np.ndarray:
        """The array's values (on the CPU a view: copy before keeping it)."""
        return arr.numpy()

    def edit(self, arr: wp.array, fn) -> None:
        """Apply `fn(host_array)` (in place) and make the device array hold the result."""
        host = arr.numpy()
        fn(host)
        if not self.on_cpu:
            arr.assign(host)

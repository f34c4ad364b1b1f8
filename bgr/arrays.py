"""Array namespaces: each pure function of the step pipeline is written once, for numpy and for torch.

`namespace(*arrays)` is numpy itself for numpy arrays and scalars (the CPU path: the same numpy calls, the
same numbers, no wrapper overhead) and array_api_compat's torch namespace when any argument is a torch
tensor (a device path: the data stays where the backend keeps it). Code written against the returned
`xp` uses only names that both provide (the array API standard, which numpy 2 implements in its own
namespace, plus `einsum`/`moveaxis`); `device(x)` places the constants a function makes next to its input.
"""

from __future__ import annotations

import sys

import numpy as np
from array_api_compat import device as _device


def is_torch_array(x) -> bool:
    """Whether x is a torch tensor (without importing torch: a numpy-only caller never loads it)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def namespace(*arrays):
    """numpy, or array_api_compat.torch if any of `arrays` is a torch tensor (see `numpy_kernels`)."""
    for a in arrays:
        if type(a) is not np.ndarray and is_torch_array(a):
            if _numpy_kernels:
                return _numpy_kernels[-1]
            return _torch_namespace()
    return np


def _torch_namespace():
    """array_api_compat's torch namespace (imported on first use)."""
    global _TORCH_XP
    if _TORCH_XP is None:
        from array_api_compat import torch as xp
        _TORCH_XP = xp
    return _TORCH_XP


_TORCH_XP = None


def _via_numpy(fn):
    """fn on the numpy views of CPU tensor arguments, its result back as a tensor."""
    def call(*args, **kwargs):
        import torch
        out = fn(*(a.numpy() if is_torch_array(a) else a for a in args), **kwargs)
        return torch.from_numpy(np.ascontiguousarray(out))
    return call


class _NumpyKernels:
    """array_api_compat.torch, except the kernels whose CPU results differ between numpy's and torch's builds.

    Those are BLAS products (numpy: OpenBLAS with FMA; torch: MKL or its own loop), the LAPACK solve and the
    libm functions (numpy: glibc; torch: SLEEF vector code, within 1 ulp): here they run numpy's, on CPU tensors.
    """

    def __init__(self):
        self._xp = _torch_namespace()
        self.matmul = _via_numpy(np.matmul)
        self.einsum = _via_numpy(np.einsum)
        self.sin, self.cos, self.atan2, self.sqrt = (_via_numpy(f) for f in (np.sin, np.cos, np.arctan2, np.sqrt))
        self.linalg = type("linalg", (), {"solve": staticmethod(_via_numpy(np.linalg.solve)),
                                          "vector_norm": staticmethod(_via_numpy(np.linalg.vector_norm))})

    def __getattr__(self, name):
        return getattr(self._xp, name)


_numpy_kernels: list = []


class numpy_kernels:
    """Context: the tensor path (on CPU tensors) runs numpy's kernels for products, solves and libm functions.

    Every other operation stays torch's, so a rollout of the tensor path inside this context must equal the
    numpy path's bit for bit: it checks the tensor path's logic (indexing, state, dtypes, order of operations)
    apart from the few kernels whose last bits the two libraries round differently (tests/test_device_path.py
    measures those separately). For tests and comparisons only; a device run never uses it.
    """

    def __enter__(self):
        _numpy_kernels.append(_NumpyKernels())
        return self

    def __exit__(self, *exc):
        _numpy_kernels.pop()


def is_numpy(xp) -> bool:
    """Whether `xp` (from `namespace`) is numpy."""
    return xp is np


def device(x):
    """The device of array `x` ("cpu" for numpy arrays and scalars)."""
    return "cpu" if not is_torch_array(x) else _device(x)


def asarray(x, xp, like=None, dtype=None):
    """`x` as an array of namespace `xp` (float64 unless dtype), on the device of `like` (or of x)."""
    dtype = xp.float64 if dtype is None else dtype
    if xp is np:
        return np.asarray(x, dtype=dtype)
    if isinstance(x, np.ndarray) and not x.flags.writeable:    # (a broadcast view: torch wants its own copy)
        x = x.copy()
    return xp.asarray(x, dtype=dtype, device=device(like if like is not None else x))


def vector_norm(x, xp, keepdims: bool = False):
    """Euclidean norm over the last axis (np.linalg.norm in numpy: the same call as before this module)."""
    if xp is np:
        return np.linalg.norm(x, axis=-1, keepdims=keepdims)
    if isinstance(xp, _NumpyKernels):
        return _via_numpy(np.linalg.norm)(x, axis=-1, keepdims=keepdims)
    return xp.linalg.vector_norm(x, axis=-1, keepdims=keepdims)


def to_numpy(x) -> np.ndarray:
    """A numpy copy of an array of any namespace (a host copy of a device tensor)."""
    if is_torch_array(x):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def on_device(x, tensor_device: str | None, dtype=None):
    """x as a numpy array (tensor_device None: the CPU path) or as a torch tensor on `tensor_device`.

    dtype: a numpy dtype (float64 unless given); a tensor gets torch's dtype of the same name.
    """
    a = np.asarray(to_numpy(x), dtype=np.float64 if dtype is None else dtype)
    if tensor_device is None:
        return a
    import torch
    return torch.as_tensor(a.copy(), device=tensor_device)


def index(ids, like):
    """Indices `ids` (numpy ints or bools) usable on array `like` (a tensor on like's device for a tensor)."""
    if not is_torch_array(like) or is_torch_array(ids):
        return ids
    import torch
    return torch.as_tensor(np.asarray(ids), device=like.device)


def assign(dst, ids, value) -> None:
    """dst[ids] = value, with value (numpy or tensor) converted to dst's namespace, dtype and device."""
    if is_torch_array(dst):
        import torch
        value = torch.as_tensor(to_numpy(value) if not is_torch_array(value) else value, dtype=dst.dtype,
                                device=dst.device)
    dst[index(ids, dst)] = value

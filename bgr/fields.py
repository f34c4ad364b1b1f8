"""Range checks of numeric dataclass fields, with one message form: `Config.field: must be > 0, got x`."""

from __future__ import annotations


def require_positive(cfg, *names: str) -> None:
    """ValueError naming the first of `names` whose value on `cfg` is not > 0 (NaN included)."""
    for name in names:
        if not getattr(cfg, name) > 0:
            raise ValueError(f"{type(cfg).__name__}.{name}: must be > 0, got {getattr(cfg, name)}")


def require_non_negative(cfg, *names: str) -> None:
    """ValueError naming the first of `names` whose value on `cfg` is not >= 0 (NaN included)."""
    for name in names:
        if not getattr(cfg, name) >= 0:
            raise ValueError(f"{type(cfg).__name__}.{name}: must be >= 0, got {getattr(cfg, name)}")

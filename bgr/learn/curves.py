"""Learning curves from run folders: success against wall-clock and against env frames, as a PNG."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from bgr.errors import FileFormatError, MissingFileError
from bgr.io import atomic_write_bytes

SERIES = (("episode_success", "objects held at the lift goal (episode end)"),
          ("episode_lifted", "episodes that reached the lift phase"))


def read_metrics(run: str | Path) -> dict[str, np.ndarray]:
    """metrics.csv of a run folder as float columns (blank cells become NaN)."""
    path = Path(run) / "metrics.csv"
    if not path.is_file():
        raise MissingFileError(f"{run}: no metrics.csv (not a bgr run folder, or no checkpoint yet)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise FileFormatError(f"{path}: no rows (expected one row per training iteration)")
    columns = {}
    for k in rows[0]:
        try:
            columns[k] = np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows])
        except (TypeError, ValueError):
            raise FileFormatError(f"{path}: column {k!r} holds a value that is not a number (a damaged or foreign "
                                  "metrics.csv)") from None
    return columns


def smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Moving average over the last `window` finite values (NaN until one exists)."""
    out = np.full_like(y, np.nan, dtype=float)
    for i in range(len(y)):
        seg = y[max(0, i - window + 1): i + 1]
        seg = seg[np.isfinite(seg)]
        if seg.size:
            out[i] = seg.mean()
    return out


def plot_curves(runs: dict[str, str | Path], out: str | Path, window: int = 10, lifted: bool = True) -> Path:
    """One figure, two panels (vs wall-clock hours, vs env frames); a line per run and series.

    lifted: also draw the fraction of episodes that reached the lift phase (dotted).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for label, run in runs.items():
        m = read_metrics(run)
        for key, desc in SERIES if lifted else SERIES[:1]:
            if key not in m:
                continue
            y = smooth(m[key], window)
            style = "-" if key == "episode_success" else ":"
            axes[0].plot(m["wall_s"] / 3600, y, style, label=f"{label}: {desc}")
            axes[1].plot(m["frames"] / 1e6, y, style, label=f"{label}: {desc}")
    axes[0].set_xlabel("wall-clock (h)")
    axes[1].set_xlabel("env frames (millions, 84 ms policy steps)")
    axes[0].set_ylabel(f"fraction of episodes ({window}-iteration mean)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_ylim(0, 1)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06 * (1 + (len(labels) - 1) // 2), 1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue())

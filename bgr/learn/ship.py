"""Ship a trained run as package data: bgr/policies/<robot>/<name>.pt with its config and log summary."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from bgr.io import atomic_write_bytes, atomic_write_json
from bgr.learn.checkpoint import file_sha256, load_checkpoint
from bgr.learn.curves import read_metrics
from bgr.learn.policies import shipped_policy_path
from bgr.robot.spec import RobotSpec


def training_summary(run: str | Path, last: int = 20) -> dict:
    """Frames, iterations and wall-clock of a run, and the means of its last `last` iterations' metrics."""
    m = read_metrics(run)
    tail = {k: float(np.nanmean(v[-last:])) for k, v in m.items()
            if k.startswith(("episode_", "holdout_", "train_")) and np.isfinite(v[-last:]).any()}
    collect, learn = m.get("collect_s"), m.get("learn_s")
    out = {"iterations": int(m["iteration"][-1]), "frames": int(m["frames"][-1]), "wall_s": float(m["wall_s"][-1]),
           f"last_{last}_iterations": tail}
    if collect is not None and learn is not None:
        out["physics_share_of_iteration"] = float(np.nansum(collect) / (np.nansum(collect) + np.nansum(learn)))
    return out


def ship_policy(run: str | Path, name: str, robot: RobotSpec, dest: str | Path | None = None) -> Path:
    """Copy RUN/policy.pt (checked: kind `name`, made for `robot`) and its config and summary into the package.

    dest: the .pt file to write instead of the package's (tests, custom installs).
    """
    run = Path(run)
    src = run / "policy.pt"
    load_checkpoint(src, kind=name, robot=robot)
    dst = Path(dest) if dest is not None else shipped_policy_path(name, robot)
    summary = {"run": str(run), "sha256": file_sha256(src), **training_summary(run)}
    written = [atomic_write_bytes(dst, src.read_bytes()),
               atomic_write_bytes(dst.with_suffix(".config.json"), (run / "config.json").read_bytes()),
               atomic_write_json(dst.with_suffix(".summary.json"), summary)]
    for path in written:
        shutil.copymode(Path(__file__), path)     # world-readable like the package, not mkstemp's 0600
    return dst

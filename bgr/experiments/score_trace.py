"""Score traces: when does a learned policy's grasp score cross the lift threshold, relative to contact?

Runs episodes of a policy under the evaluation protocol with the score-driven arm, records the
score, the number of hand links touching the object and the object's height every policy step,
and reports how often the score rose above gamma_hi before the first contact (it should not).
"""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path

import numpy as np

from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.evaluate import evaluation_config
from bgr.io import atomic_write_bytes
from bgr.learn.policies import resolve_policy
from bgr.objects.library import default_objects
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift.evaluation import EvalProtocol


def record_traces(policy: str, robot="default", episodes: int = 8, seed: int = 0, backend: str = "mujoco",
                  window_s: float = 10.0, threads: int = 0) -> dict:
    """Per-step score, contact count, lift phase and object height of `episodes` episodes (arrays (E, T))."""
    spec = load_robot(robot) if isinstance(robot, str) else robot
    learned = resolve_policy(policy, spec)
    objects = default_objects()
    cfg = learned.task_config(evaluation_config(replace(EvalProtocol(), window_s=window_s)))
    env = GraspLiftEnv(backend, spec, objects, num_envs=episodes, config=cfg, arm="training", seed=seed,
                       synergy=learned.synergy, num_threads=threads, object_sequence=np.arange(episodes) % len(objects))
    env.set_seed(seed)
    pol = learned.attach(env)
    keys = ("score", "contacts", "lifting", "height", "engage")
    rec = {k: [] for k in keys}
    try:
        td = env.reset()
        names = [objects[i].name for i in env.object_index]
        for _ in range(env.max_steps):
            td = env.step(pol(td))["next"]
            rec["score"].append(td["grasp_score"].reshape(-1).numpy().copy())
            rec["contacts"].append(env.backend.contact_flags().sum(axis=1))
            rec["lifting"].append(td["lifting"].reshape(-1).numpy().copy())
            rec["engage"].append(td["engage"].reshape(-1).numpy().copy())
            rec["height"].append(td["object_position"][:, 2].numpy() - env.episode.z_rest)
        gamma_hi = env.arm.config.gamma_hi
    finally:
        env.close()
    out = {k: np.stack(v, axis=1) for k, v in rec.items()}
    out.update(time=np.arange(1, out["score"].shape[1] + 1) * env.policy_dt, objects=names, gamma_hi=gamma_hi)
    return out


def crossing_report(tr: dict) -> dict:
    """First contact and first score > gamma_hi per episode; count of crossings before any contact."""
    first = lambda m: np.where(m.any(axis=1), m.argmax(axis=1), -1)  # noqa: E731
    contact = first(tr["contacts"] > 0)
    cross = first(tr["score"] > tr["gamma_hi"])
    before = int(np.sum((cross >= 0) & ((contact < 0) | (cross < contact))))
    dt = tr["time"][0]
    return {"episodes": len(contact), "crossed": int(np.sum(cross >= 0)), "crossed_before_contact": before,
            "first_contact_s": [float((c + 1) * dt) if c >= 0 else None for c in contact],
            "first_crossing_s": [float((c + 1) * dt) if c >= 0 else None for c in cross]}


def plot_traces(tr: dict, out: str | Path, count: int = 4) -> Path:
    """Score (left axis) and touching links (right axis) of `count` episodes against time, one panel each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    count = min(count, tr["score"].shape[0])
    fig, axes = plt.subplots(count, 1, figsize=(8, 2.1 * count), sharex=True)
    axes = np.atleast_1d(axes)
    t = tr["time"]
    for i, ax in enumerate(axes):
        ax.plot(t, tr["score"][i], color="tab:blue", label="grasp score")
        ax.axhline(tr["gamma_hi"], color="tab:blue", ls=":", lw=1, label="lift threshold")
        ax.fill_between(t, 0, 1, where=tr["lifting"][i] > 0, color="tab:green", alpha=0.12, label="lift phase")
        ax.set_ylim(0, 1)
        ax.set_ylabel("score")
        ax2 = ax.twinx()
        ax2.step(t, tr["contacts"][i], color="tab:red", where="post", lw=1, label="links touching")
        ax2.set_ylabel("links", color="tab:red")
        ax2.set_ylim(0, max(1, tr["contacts"].max()) + 1)
        ax.set_title(tr["objects"][i], fontsize=9, loc="left")
        if i == 0:
            lines = ax.get_legend_handles_labels()
            lines2 = ax2.get_legend_handles_labels()
            ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="center right")
    axes[-1].set_xlabel("time since episode start (s)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return atomic_write_bytes(out, buf.getvalue())

"""The on-policy collector: step a policy and a batched TorchRL env for T steps, keep the carrier.

`Rollout` owns the carrier tensordict (the observation to act on, the recurrent states) between
calls, so consecutive batches continue the same episodes, and it can be saved and restored for
exact resume. It also gathers per-episode statistics as episodes end.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

TERMS = ("coverage", "height", "hold")
RECENT = 20     # episodes per (object, scale) behind the "recent" training success of objects.csv


@dataclass
class EpisodeStats:
    """Running per-world sums of the current episodes and the records of finished ones."""

    num_envs: int
    ret: np.ndarray = None
    length: np.ndarray = None
    lifted: np.ndarray = None
    terms: np.ndarray = None
    finished: list = field(default_factory=list)
    # (object index, scale) -> [episodes, successes, outcomes of the last RECENT episodes (1/0)]
    by_object: dict = field(default_factory=dict)

    def __post_init__(self):
        n = self.num_envs
        self.ret, self.length = np.zeros(n), np.zeros(n, dtype=np.int64)
        self.lifted, self.terms = np.zeros(n, dtype=bool), np.zeros((n, len(TERMS)))

    def update(self, step: TensorDictBase) -> None:
        """Add one env step ("next" sub-tensordict, batch [N]); close the episodes that ended."""
        r = step["reward"].reshape(-1).numpy().astype(np.float64)
        terms = np.stack([step["reward_terms", k].reshape(-1).numpy() for k in TERMS], axis=1)
        self.ret += r
        self.length += 1
        self.lifted |= step["lifting"].reshape(-1).numpy()
        self.terms += terms
        done = step["done"].reshape(-1).numpy()
        fault = step["physics_fault"].reshape(-1).numpy()
        has_object = "object_index" in step.keys()
        for i in np.flatnonzero(done):
            success = bool(terms[i, TERMS.index("hold")] > 0 and not fault[i])
            self.finished.append({"return": self.ret[i], "length": int(self.length[i]), "lifted": bool(self.lifted[i]),
                                  "success": success, "fault": bool(fault[i]),
                                  **{f"reward_{k}": self.terms[i, j] for j, k in enumerate(TERMS)}})
            self.ret[i], self.length[i], self.lifted[i], self.terms[i] = 0.0, 0, False, 0.0
            if has_object and not fault[i]:
                key = (int(step["object_index"][i, 0]), round(float(step["object_scale"][i, 0]), 6))
                tally = self.by_object.setdefault(key, [0, 0, []])
                tally[0] += 1
                tally[1] += success
                tally[2] = (tally[2] + [int(success)])[-RECENT:]

    def pop_episodes(self) -> list[dict]:
        """The records of the episodes finished since the last pop."""
        done, self.finished = self.finished, []
        return done

    def state_dict(self) -> dict:
        return {"ret": self.ret.copy(), "length": self.length.copy(), "lifted": self.lifted.copy(),
                "terms": self.terms.copy(),
                "by_object": [[i, s, n, k, list(recent)] for (i, s), (n, k, recent) in self.by_object.items()]}

    def load_state_dict(self, state: dict) -> None:
        for k in ("ret", "length", "lifted", "terms"):
            setattr(self, k, np.asarray(state[k], dtype=getattr(self, k).dtype).copy())
        self.by_object = {(int(i), float(s)): [int(n), int(k), [int(r) for r in recent]]
                          for i, s, n, k, recent in state.get("by_object", [])}


def episode_means(records: list[dict]) -> dict[str, float]:
    """Means of episode records (EpisodeStats.finished) and their count "episodes"; empty dict if none."""
    if not records:
        return {}
    out = {k: float(np.mean([d[k] for d in records])) for k in records[0]}
    out["episodes"] = len(records)
    return out


def env_dim(envs: Sequence[EnvBase], key: str) -> int:
    """Width of `key` (an observation or "action"), the same in the env of every engine or refused."""
    dims = [(e.action_spec if key == "action" else e.observation_spec[key]).shape[-1] for e in envs]
    if len(set(dims)) > 1:
        raise ValueError(f"the engines' envs differ in {key!r} width ({dims}); a mixed-engine run needs the same "
                         "robot and task on every engine")
    return dims[0]


def episode_metrics(stats: Sequence[EpisodeStats], envs: Sequence[EnvBase]) -> dict[str, float]:
    """"episode_*" means over the episodes every collector finished since its last pop; with several
    collectors (one per engine of a mixed-engine run) also each engine's success and lift rate
    ("pybullet_episode_success")."""
    done = [s.pop_episodes() for s in stats]
    out = {f"episode_{k}": v for k, v in episode_means(sum(done, [])).items()}
    if len(stats) > 1:
        for env, records in zip(envs, done):
            out.update({f"{env.backend.name}_episode_{k}": v for k, v in episode_means(records).items()
                        if k in ("success", "lifted", "episodes")})
    return out


def object_success_rows(stats: Sequence[EpisodeStats], envs: Sequence[EnvBase]) -> list[dict]:
    """Training success per object and scale over every collector, hardest first (RUN/objects.csv).

    Each row: object, scale, episodes, success (all episodes so far), recent_success (the last
    RECENT episodes of that object and scale). Faulted episodes are left out.
    """
    merged: dict[tuple[str, float], list] = {}
    for st, env in zip(stats, envs):
        names = [o.name for o in env.scene.objects]
        for (i, scale), (n, k, recent) in st.by_object.items():
            row = merged.setdefault((names[i], scale), [0, 0, []])
            row[0] += n
            row[1] += k
            row[2] = (row[2] + recent)[-RECENT:]
    rows = [{"object": name, "scale": scale, "episodes": n, "success": k / n,
             "recent_success": float(np.mean(recent))} for (name, scale), (n, k, recent) in merged.items()]
    return sorted(rows, key=lambda r: (r["recent_success"], r["object"], r["scale"]))


class Rollout:
    """Collect batches [N, T] from `env` with `policy` (a TensorDict module or a callable on tensordicts)."""

    def __init__(self, env: EnvBase, policy, steps: int, exploration: ExplorationType = ExplorationType.RANDOM):
        if steps < 1:
            raise ValueError(f"Rollout(steps): expected a positive integer, got {steps}")
        self.env, self.policy, self.steps, self.exploration = env, policy, int(steps), exploration
        self.carrier: TensorDictBase | None = None
        self.stats = EpisodeStats(int(env.batch_size[0]))

    def collect(self) -> TensorDictBase:
        """One batch of `steps` transitions per world, batch [N, T], with "next" filled in."""
        if self.carrier is None:
            self.carrier = self.env.reset()
        frames = []
        td = self.carrier
        with torch.no_grad(), set_exploration_type(self.exploration):
            for _ in range(self.steps):
                td = self.policy(td)
                out, td = self.env.step_and_maybe_reset(td)
                self.stats.update(out["next"])
                frames.append(out)
        self.carrier = td
        return torch.stack(frames, dim=1)

    @property
    def num_envs(self) -> int:
        """Worlds per batch."""
        return int(self.env.batch_size[0])

    def close(self) -> None:
        """Nothing to release: the env belongs to the caller (a remote collector's workers do not)."""

    def state_dict(self) -> dict:
        return {"carrier": None if self.carrier is None else self.carrier.to_dict(), "stats": self.stats.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        c = state["carrier"]
        self.carrier = None if c is None else TensorDict(c, batch_size=self.env.batch_size)
        self.stats.load_state_dict(state["stats"])

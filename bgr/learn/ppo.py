"""PPO for the recurrent teacher (clipped objective, GAE), readable top to bottom.

One iteration: collect T steps in every world with the current policy (both cores step physics);
compute values of every next observation from the critic's stored hidden states (exact one-step
bootstraps, also across truncations) and GAE; then `epochs` passes of clipped PPO over minibatches
of whole env sequences [B, T] with the GRUs in recurrent mode (both cores run the learner).
A mixed-engine run collects T steps in the worlds of each engine and updates on all of them.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.envs import Compose, EnvBase, ExplorationType, InitTracker, TransformedEnv
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value.functional import generalized_advantage_estimate

from bgr.control.synergy import synergy_from_state, synergy_state
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.learn.models import NetworkConfig, initial_action_mean, make_teacher
from bgr.learn.rollout import Rollout, env_dim, episode_metrics, object_success_rows


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters of the teacher."""

    steps_per_env: int = 32            # T: transitions per world per iteration
    epochs: int = 4
    minibatches: int = 2               # of whole env sequences
    lr: float = 3e-4
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 1e-3
    critic_coeff: float = 0.5
    max_grad_norm: float = 1.0
    network: NetworkConfig = field(default_factory=NetworkConfig)
    # Iterations at the start of the run that train the critic only (the actor is held): a warm start
    # from a policy file brings an actor without its critic, whose advantages are noise until it has learnt.
    critic_warmup_iterations: int = 0

    def __post_init__(self) -> None:
        for name in ("steps_per_env", "epochs", "minibatches"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"PPOConfig.{name}: expected a positive integer, got {getattr(self, name)}")
        if int(self.critic_warmup_iterations) < 0:
            raise ValueError("PPOConfig.critic_warmup_iterations: expected an integer >= 0, got "
                             f"{self.critic_warmup_iterations}")
        if not 0 < self.gamma <= 1 or not 0 <= self.lmbda <= 1:
            raise ValueError(f"PPOConfig: need 0 < gamma <= 1 and 0 <= lmbda <= 1, got {self.gamma}, {self.lmbda}")


def teacher_env(env: GraspLiftEnv, grus) -> TransformedEnv:
    """The env with episode-start flags and zero hidden states for the GRUs at every reset."""
    return TransformedEnv(env, Compose(InitTracker(), *(g.make_tensordict_primer() for g in grus)))


class PPOTrainer:
    """The teacher's actor, critic, optimiser and collector; `iteration()` runs one collect + update.

    collector: None for the in-process `Rollout`, else a factory (env, policy module, steps, exploration)
    -> a collector of the same interface (bgr.learn.remote.RayRollout); one engine only.
    """

    def __init__(self, env: GraspLiftEnv | Sequence[GraspLiftEnv], config: PPOConfig = PPOConfig(),
                 collector=None):
        envs = [env] if isinstance(env, EnvBase) else list(env)
        if not envs:
            raise ValueError("PPOTrainer: expected at least one env")
        env = envs[0]
        self.config = config
        self.base_env = env
        obs_dim, critic_dim = env_dim(envs, "observation"), env_dim(envs, "critic_observation")
        act_dim = env_dim(envs, "action")
        hand = env.robot.hand if config.network.init_targets == "closure" else None
        init_loc = initial_action_mean(config.network, act_dim - 1, *(() if hand is None else
                                       (hand.group.lower, hand.group.upper, hand.close)))
        self.actor, self.critic, grus = make_teacher(obs_dim, critic_dim, act_dim, env.observation_scale("observation"),
                                                     env.observation_scale("critic_observation"), config.network,
                                                     init_loc)
        if collector is None:
            self.rollouts = [Rollout(teacher_env(e, grus), self._act, config.steps_per_env) for e in envs]
        elif len(envs) > 1:
            raise ValueError("PPOTrainer: a mixed-engine run collects in this process only (no collector)")
        else:       # the same two modules as _act, in one module whose weights travel
            self.rollouts = [collector(teacher_env(env, grus), TensorDictSequential(self.actor, self.critic),
                                       config.steps_per_env, ExplorationType.RANDOM)]
        self.env, self.rollout = self.rollouts[0].env, self.rollouts[0]
        self._mixed_envs = envs[1:]
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=config.clip_epsilon,
                                entropy_coeff=config.entropy_coeff, critic_coeff=config.critic_coeff,
                                loss_critic_type="l2", normalize_advantage=True)
        self.params = list(self.actor.parameters()) + list(self.critic.parameters())
        self.optim = torch.optim.Adam(self.params, lr=config.lr)
        self.iterations = 0
        self.frames = 0

    def _act(self, td: TensorDictBase) -> TensorDictBase:
        return self.critic(self.actor(td))

    # ------------------------------------------------------------ advantages
    @torch.no_grad()
    def advantages(self, batch: TensorDictBase) -> None:
        """Write "advantage" and "value_target" into batch [N, T] (values from the collection pass)."""
        nxt = batch["next"].exclude("critic_h").clone(False)
        nxt["critic_h"] = batch["next", "critic_h"]          # the critic's state after step t
        nxt["is_init"] = torch.zeros_like(batch["is_init"])  # a step from that state, not a restart
        flat = nxt.reshape(-1)
        self.critic(flat)
        next_value = flat["state_value"].reshape(batch.shape + (1,))
        adv, target = generalized_advantage_estimate(
            self.config.gamma, self.config.lmbda, batch["state_value"], next_value, batch["next", "reward"],
            batch["next", "done"], batch["next", "terminated"], time_dim=batch.ndim - 1)
        batch["advantage"], batch["value_target"] = adv, target

    # ------------------------------------------------------------ update
    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """`epochs` passes of clipped PPO over minibatches of whole sequences; mean losses."""
        cfg = self.config
        n = batch.shape[0]
        per = max(1, n // cfg.minibatches)
        logs: dict[str, list[float]] = {}
        critic_only = self.iterations < cfg.critic_warmup_iterations
        with set_recurrent_mode(True):
            for _ in range(cfg.epochs):
                perm = torch.randperm(n)
                for k in range(0, n - per + 1, per):
                    mb = batch[perm[k:k + per]]
                    out = self.loss(mb)
                    total = out["loss_critic"] if critic_only else (
                        out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0))
                    self.optim.zero_grad(set_to_none=True)
                    total.backward()
                    grad = torch.nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
                    self.optim.step()
                    for key in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "clip_fraction", "kl_approx"):
                        if key in out.keys():
                            logs.setdefault(key, []).append(float(out[key].detach().mean()))
                    logs.setdefault("grad_norm", []).append(float(grad))
        return {k: float(np.mean(v)) for k, v in logs.items()}

    def iteration(self) -> dict[str, float]:
        """Collect one batch, update, and return the iteration's metrics (timings in seconds)."""
        t0 = time.perf_counter()
        batches = [rollout.collect() for rollout in self.rollouts]      # [N_i, T] each
        batch = torch.cat(batches) if len(batches) > 1 else batches[0]  # worlds of every engine: [N, T]
        t1 = time.perf_counter()
        self.advantages(batch)
        metrics = self.update(batch)
        t2 = time.perf_counter()
        self.iterations += 1
        self.frames += batch.numel()
        metrics.update(collect_s=t1 - t0, learn_s=t2 - t1, env_steps_per_s=batch.numel() / (t1 - t0),
                       std=float(self.actor.module[0][1].module.log_std.detach().exp().mean()),
                       score_mean=float(batch["next", "grasp_score"].mean()),
                       **episode_metrics([r.stats for r in self.rollouts], self.envs))
        return metrics

    def object_rows(self) -> list[dict]:
        """Training success per object and scale (RUN/objects.csv)."""
        return object_success_rows([r.stats for r in self.rollouts], self.envs)

    @property
    def envs(self) -> list[GraspLiftEnv]:
        """The env of every engine of the run (one unless mixed), the primary one first."""
        return [self.base_env, *self._mixed_envs]

    def close(self) -> None:
        for rollout in self.rollouts:
            rollout.close()
        for env in self.envs:
            env.close()

    # ------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything for an exact resume: networks, optimiser, counters, RNGs, env and collector state.

        On an engine without state capture (`env.supports_state` False) "env" is None: the episodes in
        flight are not saved, and a resumed run starts fresh ones (`load_state_dict`).
        """
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(), "optim": self.optim.state_dict(),
                "synergy": synergy_state(self.base_env.synergy),
                "iterations": self.iterations, "frames": self.frames, "torch_rng": torch.get_rng_state(),
                "env": self.base_env.get_state() if self.base_env.supports_state else None,
                "rollout": self.rollout.state_dict(), "config": asdict(self.config),
                "mixed": [{"env": e.get_state(), "rollout": r.state_dict()} if e.supports_state else None
                          for e, r in zip(self.envs[1:], self.rollouts[1:])]}

    def load_state_dict(self, state: dict) -> None:
        mixed = state.get("mixed", [])                  # (absent in checkpoints from before mixed runs)
        if len(mixed) != len(self._mixed_envs):
            raise ValueError(f"PPOTrainer.load_state_dict: the state is of {len(mixed) + 1} engine(s), "
                             f"this trainer has {len(self.envs)}")
        for env in self.envs:
            env.synergy = synergy_from_state(state["synergy"])
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.optim.load_state_dict(state["optim"])
        self.iterations, self.frames = int(state["iterations"]), int(state["frames"])
        torch.set_rng_state(state["torch_rng"])
        primary = None if state["env"] is None else state
        for env, rollout, part in zip(self.envs, self.rollouts, [primary, *mixed]):
            if part is not None:                # else: fresh episodes (the engine could not save its worlds)
                env.set_state(part["env"])
                rollout.load_state_dict(part["rollout"])

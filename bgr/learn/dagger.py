"""DAgger (Ross et al. 2011) for the blind student, readable top to bottom.

One iteration i: in every world, for T steps, the frozen teacher labels the visited state with its
deterministic action (its GRU state carried per world, reset at episode starts) and the env
executes the teacher's action with probability beta_i, else the student's (per world and step;
beta_i falls linearly from 1 at i = 0 to 0 at i = `beta_iterations`). The (student observation,
teacher action) pairs join the aggregated dataset, here a FIFO buffer of the most recent
`buffer_size` samples (DAgger keeps all; the bound keeps memory and checkpoints small); then
`updates` Adam steps on minibatches drawn from it minimise the MSE over the full action,
score included. The worlds of a fixed held-out subset feed a separate buffer that is never
trained on: its MSE measures how well the student imitates the teacher on unseen visited states.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import ExplorationType, InitTracker, TransformedEnv

from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.learn.models import StudentNet
from bgr.learn.policies import TeacherPolicy
from bgr.learn.rollout import Rollout


@dataclass(frozen=True)
class DAggerConfig:
    """DAgger hyper-parameters of the student."""

    steps_per_env: int = 32            # T: transitions per world per iteration
    beta_iterations: int = 10          # beta_i = max(0, 1 - i / beta_iterations); 0: the student always acts
    buffer_size: int = 100_000         # aggregated dataset: the most recent samples (FIFO)
    holdout_fraction: float = 0.125    # share of the worlds whose states are held out (never trained on)
    holdout_size: int = 10_000         # held-out samples kept (FIFO)
    updates: int = 32                  # Adam steps per iteration
    batch_size: int = 512
    lr: float = 1e-3
    max_grad_norm: float = 1.0
    cells: tuple[int, ...] = (256, 128, 64)

    def __post_init__(self) -> None:
        for name in ("steps_per_env", "buffer_size", "holdout_size", "updates", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"DAggerConfig.{name}: expected a positive integer, got {getattr(self, name)}")
        if int(self.beta_iterations) < 0:
            raise ValueError(f"DAggerConfig.beta_iterations: expected >= 0, got {self.beta_iterations}")
        if not 0.0 <= self.holdout_fraction < 1.0:
            raise ValueError(f"DAggerConfig.holdout_fraction: expected a value in [0, 1), got {self.holdout_fraction}")


def mixing_beta(iteration: int, beta_iterations: int) -> float:
    """beta_i: probability that the teacher's action is executed in iteration i (linear from 1 to 0)."""
    if beta_iterations <= 0:
        return 0.0
    return max(0.0, 1.0 - iteration / beta_iterations)


def holdout_worlds(num_envs: int, fraction: float) -> np.ndarray:
    """Boolean mask of the held-out worlds: the last round(fraction * N) (at least one if fraction > 0)."""
    k = 0 if fraction <= 0 else max(1, round(fraction * num_envs))
    if k >= num_envs:
        raise ValueError(f"holdout_fraction {fraction} leaves no training world among {num_envs}; "
                         "use more worlds or a smaller fraction")
    mask = np.zeros(num_envs, bool)
    mask[num_envs - k:] = True
    return mask


class SampleBuffer:
    """FIFO of the most recent `capacity` (observation, target) pairs, as preallocated tensors."""

    def __init__(self, capacity: int, obs_dim: int, target_dim: int):
        self.capacity = int(capacity)
        self.obs = torch.zeros(self.capacity, obs_dim)
        self.target = torch.zeros(self.capacity, target_dim)
        self.ptr, self.count = 0, 0

    def __len__(self) -> int:
        return self.count

    def add(self, obs: torch.Tensor, target: torch.Tensor) -> None:
        """Append rows (oldest overwritten once full)."""
        obs, target = obs.reshape(-1, self.obs.shape[1]), target.reshape(-1, self.target.shape[1])
        if len(obs) > self.capacity:                      # only the newest rows survive anyway
            obs, target = obs[-self.capacity:], target[-self.capacity:]
        idx = (self.ptr + torch.arange(len(obs))) % self.capacity
        self.obs[idx], self.target[idx] = obs, target
        self.ptr = int((self.ptr + len(obs)) % self.capacity)
        self.count = min(self.capacity, self.count + len(obs))

    def sample(self, n: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """n rows drawn uniformly with replacement."""
        idx = torch.randint(self.count, (n,), generator=generator)
        return self.obs[idx], self.target[idx]

    def data(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.obs[: self.count], self.target[: self.count]

    def state_dict(self) -> dict:
        return {"obs": self.obs[: self.count].clone(), "target": self.target[: self.count].clone(),
                "ptr": self.ptr, "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        count = int(state["count"])
        if count > self.capacity or state["obs"].shape[1:] != self.obs.shape[1:]:
            raise ValueError(f"SampleBuffer.load_state_dict: {count} rows of {tuple(state['obs'].shape[1:])} do not "
                             f"fit a buffer of {self.capacity} rows of {tuple(self.obs.shape[1:])}")
        self.obs.zero_(), self.target.zero_()
        self.obs[:count], self.target[:count] = state["obs"], state["target"]
        self.ptr, self.count = int(state["ptr"]), count


@torch.no_grad()
def action_mse(net: StudentNet, obs: torch.Tensor, target: torch.Tensor, chunk: int = 8192) -> torch.Tensor:
    """Per-dimension mean squared error (action_dim,) of `net` against teacher actions."""
    if len(obs) == 0:
        return torch.full((target.shape[1],), float("nan"))
    total = torch.zeros(target.shape[1], dtype=torch.float64)
    for k in range(0, len(obs), chunk):
        total += ((net(obs[k:k + chunk]) - target[k:k + chunk]) ** 2).sum(0).double()
    return (total / len(obs)).float()


class DAggerTrainer:
    """The student, its optimiser and data, the frozen teacher and the collector; `iteration()` runs one round."""

    def __init__(self, env: GraspLiftEnv, teacher: TeacherPolicy, config: DAggerConfig = DAggerConfig(),
                 seed: int = 0):
        self.config, self.base_env, self.teacher = config, env, teacher
        obs_dim = env.observation_spec["student_observation"].shape[-1]
        act_dim = env.action_spec.shape[-1]
        t_obs = env.observation_spec["observation"].shape[-1]
        if teacher.obs_dim != t_obs or teacher.action_dim != act_dim:
            raise ValueError(f"teacher {teacher.source or ''} takes {teacher.obs_dim}-D observations and gives "
                             f"{teacher.action_dim}-D actions; this env has {t_obs}-D and {act_dim}-D")
        self.student = StudentNet(obs_dim, act_dim, *env.observation_scale("student_observation"), config.cells)
        self.optim = torch.optim.Adam(self.student.parameters(), lr=config.lr)
        self.generator = torch.Generator().manual_seed(int(seed))     # mixing draws and minibatches
        self.holdout = holdout_worlds(env.num_envs, config.holdout_fraction)
        self.train_data = SampleBuffer(config.buffer_size, obs_dim, act_dim)
        self.holdout_data = SampleBuffer(config.holdout_size, obs_dim, act_dim)
        self.env = TransformedEnv(env, InitTracker())
        self.rollout = Rollout(self.env, self._act, config.steps_per_env, exploration=ExplorationType.DETERMINISTIC)
        self.iterations = 0
        self.frames = 0

    @property
    def beta(self) -> float:
        """Teacher-execution probability of the coming iteration."""
        return mixing_beta(self.iterations, self.config.beta_iterations)

    @torch.no_grad()
    def _act(self, td: TensorDictBase) -> TensorDictBase:
        """Label the state with the teacher's action; execute it with probability beta, else the student's."""
        label = self.teacher.act(td)
        student = self.student(td["student_observation"])
        use_teacher = torch.rand(label.shape[0], generator=self.generator) < self.beta
        td["teacher_action"] = label
        td["student_action"] = student
        td["teacher_acted"] = use_teacher[:, None]
        td["action"] = torch.where(use_teacher[:, None], label, student)
        return td

    def update(self) -> dict[str, float]:
        """`updates` Adam steps on minibatches of the aggregated dataset; mean loss and gradient norm."""
        cfg = self.config
        losses, grads = [], []
        self.student.train()
        for _ in range(cfg.updates):
            obs, target = self.train_data.sample(cfg.batch_size, self.generator)
            loss = torch.nn.functional.mse_loss(self.student(obs), target)
            self.optim.zero_grad(set_to_none=True)
            loss.backward()
            grads.append(float(torch.nn.utils.clip_grad_norm_(self.student.parameters(), cfg.max_grad_norm)))
            self.optim.step()
            losses.append(float(loss.detach()))
        self.student.eval()
        return {"train_mse": float(np.mean(losses)), "grad_norm": float(np.mean(grads))}

    def iteration(self) -> dict[str, float]:
        """Collect T steps per world with the mixed policy, aggregate, update; the iteration's metrics."""
        beta = self.beta
        t0 = time.perf_counter()
        batch = self.rollout.collect()                      # [N, T]
        t1 = time.perf_counter()
        obs, label = batch["student_observation"], batch["teacher_action"]
        hold = torch.as_tensor(self.holdout)
        self.train_data.add(obs[~hold], label[~hold])
        if hold.any():
            self.holdout_data.add(obs[hold], label[hold])
        visited = ((batch["student_action"] - label) ** 2).mean()   # the acting student on the states it met
        metrics = self.update()
        per_dim = action_mse(self.student, *self.holdout_data.data())
        t2 = time.perf_counter()
        self.iterations += 1
        self.frames += batch.numel()
        metrics.update(beta=beta, teacher_fraction=float(batch["teacher_acted"].float().mean()),
                       visited_mse=float(visited), holdout_mse=float(per_dim.mean()),
                       holdout_score_mse=float(per_dim[-1]), dataset=len(self.train_data),
                       collect_s=t1 - t0, learn_s=t2 - t1, env_steps_per_s=batch.numel() / (t1 - t0),
                       score_mean=float(batch["next", "grasp_score"].mean()),
                       **{f"episode_{k}": v for k, v in self.rollout.stats.pop().items()})
        return metrics

    def holdout_mse(self, net: StudentNet | None = None) -> float:
        """MSE of `net` (default: the student) on the held-out visited states."""
        return float(action_mse(self.student if net is None else net, *self.holdout_data.data()).mean())

    # ------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything for an exact resume: student, optimiser, data, RNGs, env, collector and teacher state.

        On an engine without state capture "env" is None and a resumed run starts fresh episodes (as PPO's).
        """
        return {"student": self.student.state_dict(), "optim": self.optim.state_dict(),
                "generator": self.generator.get_state(), "torch_rng": torch.get_rng_state(),
                "train_data": self.train_data.state_dict(), "holdout_data": self.holdout_data.state_dict(),
                "iterations": self.iterations, "frames": self.frames,
                "env": self.base_env.get_state() if self.base_env.supports_state else None,
                "rollout": self.rollout.state_dict(), "teacher": self.teacher.state_dict(),
                "config": asdict(self.config)}

    def load_state_dict(self, state: dict) -> None:
        self.student.load_state_dict(state["student"])
        self.optim.load_state_dict(state["optim"])
        self.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        self.train_data.load_state_dict(state["train_data"])
        self.holdout_data.load_state_dict(state["holdout_data"])
        self.iterations, self.frames = int(state["iterations"]), int(state["frames"])
        if state["env"] is not None:            # else: fresh episodes, the teacher's memory with them
            self.base_env.set_state(state["env"])
            self.rollout.load_state_dict(state["rollout"])
            self.teacher.load_state_dict(state["teacher"])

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

A mixed-engine stage gives the trainer one env per engine: every iteration collects T steps in
each (its own teacher memory, held-out worlds and collector) into the same dataset, so the student
learns the states of a second engine without forgetting the first's.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, InitTracker, TransformedEnv

from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.hand.student import StudentNet
from bgr.learn.policies import TeacherPolicy
from bgr.learn.rollout import Rollout, env_dim, episode_metrics, object_success_rows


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


@torch.no_grad()
def mixed_action(td: TensorDictBase, teacher: TeacherPolicy, student: StudentNet, beta: float,
                 generator: torch.Generator) -> TensorDictBase:
    """Label the state with the teacher's action; execute it with probability beta, else the student's."""
    label = teacher.act(td)
    action = student(td["student_observation"])
    use_teacher = torch.rand(label.shape[0], generator=generator) < beta
    td["teacher_action"] = label
    td["student_action"] = action
    td["teacher_acted"] = use_teacher[:, None]
    td["action"] = torch.where(use_teacher[:, None], label, action)
    return td


class MixingPolicy(torch.nn.Module):
    """DAgger's acting policy as one module for a remote collector: its state (student weights and the
    iteration's beta) travels with every batch; the frozen teacher and its per-world memory stay on the
    worker (`memory_state`), the mixing draws come from `generator`."""

    def __init__(self, student: StudentNet, teacher: TeacherPolicy, generator: torch.Generator):
        super().__init__()
        self.student, self.teacher, self.generator = student, teacher, generator
        self.register_buffer("beta", torch.ones((), dtype=torch.float64))   # float64: the python float exactly

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        return mixed_action(td, self.teacher, self.student, float(self.beta), self.generator)

    def memory_state(self) -> dict:
        return self.teacher.state_dict()

    def load_memory_state(self, state: dict) -> None:
        self.teacher.load_state_dict(state)


@dataclass
class EngineShare:
    """One engine's worlds in a DAgger run: its env, collector, teacher memory and held-out worlds."""

    env: GraspLiftEnv
    rollout: Rollout
    teacher: TeacherPolicy
    holdout: np.ndarray

    def state_dict(self) -> dict | None:
        """The worlds, carrier and teacher memory; None on an engine without state capture."""
        if not self.env.supports_state:
            return None
        return {"env": self.env.get_state(), "rollout": self.rollout.state_dict(), "teacher": self.teacher.state_dict()}

    def load_state_dict(self, state: dict | None) -> None:
        if state is not None:                    # else: fresh episodes, the teacher's memory with them
            self.env.set_state(state["env"])
            self.rollout.load_state_dict(state["rollout"])
            self.teacher.load_state_dict(state["teacher"])


class DAggerTrainer:
    """The student, its optimiser and data, the frozen teacher and the collectors; `iteration()` runs one round.

    env: one GraspLiftEnv, or one per engine of a mixed-engine stage (same robot, task and action space;
    the first is the run's primary engine).
    """

    def __init__(self, env: GraspLiftEnv | Sequence[GraspLiftEnv], teacher: TeacherPolicy,
                 config: DAggerConfig = DAggerConfig(), seed: int = 0, collector=None):
        envs = [env] if isinstance(env, EnvBase) else list(env)
        if not envs:
            raise ValueError("DAggerTrainer: expected at least one env")
        self.config, self.base_env, self.teacher = config, envs[0], teacher
        obs_dim = env_dim(envs, "student_observation")
        act_dim = env_dim(envs, "action")
        t_obs = env_dim(envs, "observation")
        if teacher.obs_dim != t_obs or teacher.action_dim != act_dim:
            raise ValueError(f"teacher {teacher.source or ''} takes {teacher.obs_dim}-D observations and gives "
                             f"{teacher.action_dim}-D actions; this env has {t_obs}-D and {act_dim}-D")
        self.student = StudentNet(obs_dim, act_dim, *self.base_env.observation_scale("student_observation"),
                                  config.cells)
        self.optim = torch.optim.Adam(self.student.parameters(), lr=config.lr)
        self.generator = torch.Generator().manual_seed(int(seed))     # mixing draws and minibatches
        self.train_data = SampleBuffer(config.buffer_size, obs_dim, act_dim)
        self.holdout_data = SampleBuffer(config.holdout_size, obs_dim, act_dim)
        if collector is not None and len(envs) > 1:
            raise ValueError("DAggerTrainer: a mixed-engine stage collects in this process only (no collector)")
        self.mixing = MixingPolicy(self.student, teacher, self.generator)
        self.collector = collector
        self.shares = [self._share(e, teacher if i == 0 else copy.deepcopy(teacher)) for i, e in enumerate(envs)]
        self.env, self.rollout = self.shares[0].rollout.env, self.shares[0].rollout
        self.iterations = 0
        self.frames = 0

    def _share(self, env: GraspLiftEnv, teacher: TeacherPolicy) -> EngineShare:
        if self.collector is None:
            rollout = Rollout(TransformedEnv(env, InitTracker()), lambda td: self._act(td, teacher),
                              self.config.steps_per_env, exploration=ExplorationType.DETERMINISTIC)
        else:
            rollout = self.collector(TransformedEnv(env, InitTracker()), self.mixing, self.config.steps_per_env,
                                     ExplorationType.DETERMINISTIC)
        return EngineShare(env, rollout, teacher, holdout_worlds(rollout.num_envs, self.config.holdout_fraction))

    @property
    def envs(self) -> list[GraspLiftEnv]:
        """The env of every engine of the run (one unless mixed)."""
        return [share.env for share in self.shares]

    @property
    def beta(self) -> float:
        """Teacher-execution probability of the coming iteration."""
        return mixing_beta(self.iterations, self.config.beta_iterations)

    def _act(self, td: TensorDictBase, teacher: TeacherPolicy) -> TensorDictBase:
        return mixed_action(td, teacher, self.student, self.beta, self.generator)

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
        self.mixing.beta.fill_(beta)            # (what a remote collector's workers act with)
        t0 = time.perf_counter()
        batches = []
        for share in self.shares:
            batch = share.rollout.collect()                 # [N, T]
            obs, label = batch["student_observation"], batch["teacher_action"]
            hold = torch.as_tensor(share.holdout)
            self.train_data.add(obs[~hold], label[~hold])
            if hold.any():
                self.holdout_data.add(obs[hold], label[hold])
            batches.append(batch.reshape(-1))
        batch = torch.cat(batches) if len(batches) > 1 else batches[0]
        t1 = time.perf_counter()
        visited = ((batch["student_action"] - batch["teacher_action"]) ** 2).mean()   # the acting student's states
        metrics = self.update()
        per_dim = action_mse(self.student, *self.holdout_data.data())
        t2 = time.perf_counter()
        self.iterations += 1
        self.frames += batch.numel()
        metrics.update(beta=beta, teacher_fraction=float(batch["teacher_acted"].float().mean()),
                       visited_mse=float(visited), holdout_mse=float(per_dim.mean()),
                       holdout_score_mse=float(per_dim[-1]), dataset=len(self.train_data),
                       collect_s=t1 - t0, learn_s=t2 - t1, env_steps_per_s=batch.numel() / (t1 - t0),
                       score_mean=float(batch["next", "grasp_score"].mean()))
        metrics.update(episode_metrics([share.rollout.stats for share in self.shares], self.envs))
        return metrics

    def object_rows(self) -> list[dict]:
        """Training success per object and scale (RUN/objects.csv)."""
        return object_success_rows([share.rollout.stats for share in self.shares], self.envs)

    def holdout_mse(self, net: StudentNet | None = None) -> float:
        """MSE of `net` (default: the student) on the held-out visited states."""
        return float(action_mse(self.student if net is None else net, *self.holdout_data.data()).mean())

    # ------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything for an exact resume: student, optimiser, data, RNGs, env, collector and teacher state.

        On an engine without state capture "env" is None and a resumed run starts fresh episodes (as PPO's);
        "mixed" holds the same for the other engines of a mixed-engine stage.
        """
        primary = self.shares[0].state_dict() or {"env": None, "rollout": None, "teacher": None}
        return {"student": self.student.state_dict(), "optim": self.optim.state_dict(),
                "generator": self.generator.get_state(), "torch_rng": torch.get_rng_state(),
                "train_data": self.train_data.state_dict(), "holdout_data": self.holdout_data.state_dict(),
                "iterations": self.iterations, "frames": self.frames,
                **primary, "mixed": [share.state_dict() for share in self.shares[1:]],
                "config": asdict(self.config)}

    def load_state_dict(self, state: dict) -> None:
        self.student.load_state_dict(state["student"])
        self.optim.load_state_dict(state["optim"])
        self.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        self.train_data.load_state_dict(state["train_data"])
        self.holdout_data.load_state_dict(state["holdout_data"])
        self.iterations, self.frames = int(state["iterations"]), int(state["frames"])
        mixed = state.get("mixed", [])                  # (absent in checkpoints from before mixed stages)
        if len(mixed) != len(self.shares) - 1:
            raise ValueError(f"DAggerTrainer.load_state_dict: the state is of {len(mixed) + 1} engine(s), "
                             f"this trainer has {len(self.shares)}")
        primary = None if state["env"] is None else {k: state[k] for k in ("env", "rollout", "teacher")}
        for share, part in zip(self.shares, [primary, *mixed]):
            share.load_state_dict(part)

    def close(self) -> None:
        for share in self.shares:
            share.rollout.close()
        for env in self.envs:
            env.close()

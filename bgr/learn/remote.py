"""Collection on a Ray cluster: W workers step their own worlds with the learner's broadcast weights.

TorchRL's `RayCollector` places the workers (one Ray actor each, `num_cpus` per worker, on any node
of the cluster) and fans calls out to them (`map_fn`); inside each worker, `RolloutWorker` runs the
plain collector (`bgr.learn.rollout.Rollout`) on its own env, so a worker's batch is made by the
same code as a single-process run's. Per iteration the learner sends the policy weights (one
`ray.put`, read by every worker) and each worker's RNG state, and gets back a batch [n, T] and the
advanced RNG state; the batches are concatenated into [W * n, T] in worker order.

Randomness: worker 0 draws on the learner's own streams (torch's global RNG and the policy's
generator, handed over and back with each batch), worker k > 0 on streams of its own seeded from
the run seed and k, kept on the learner. So a one-worker run is the plain collector moved into
another process, and every stream is in the learner's checkpoint. docs/scale.md says what travels,
why TorchRL's own batch and weight path is not used, and what a resume restores.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.collectors import BaseCollector
from torchrl.envs import EnvBase, ExplorationType, TransformedEnv

from bgr.control.synergy import synergy_from_state, synergy_state
from bgr.errors import BgrError, UsageError
from bgr.learn.rollout import EpisodeStats, Rollout

class RayStartError(BgrError):
    """Ray could not be started or reached at the given address."""


WORKER_SEED_STRIDE = 10_007     # world seed of worker k: the run seed + k * stride (worker 0: the run's own)


def worker_seed(seed: int, k: int) -> int:
    """Seed of worker k's worlds and streams (worker 0: the run seed, as a single-process run)."""
    return int(seed) + k * WORKER_SEED_STRIDE


def _rng_of(policy) -> dict:
    """The streams a collection draws on: torch's global RNG and the policy's generator (if it has one)."""
    gen = getattr(policy, "generator", None)
    return {"torch": torch.get_rng_state(), "generator": None if gen is None else gen.get_state()}


def _set_rng(policy, rng: dict) -> None:
    torch.set_rng_state(rng["torch"])
    gen = getattr(policy, "generator", None)
    if gen is not None:
        gen.set_state(rng["generator"])


def _fresh_rng(policy, seed: int) -> dict:
    """Streams of their own for a worker k > 0: torch's and the generator's, seeded from `seed`."""
    gen = torch.Generator().manual_seed(seed)
    return {"torch": gen.get_state(), "generator": None if getattr(policy, "generator", None) is None
            else torch.Generator().manual_seed(seed + 1).get_state()}


def _owned(x):
    """`x` with every tensor and array copied: what Ray hands back are views of one shared, read-only buffer
    (zero-copy), which torch.save refuses and an env must not write through."""
    if isinstance(x, dict):
        return {k: _owned(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_owned(v) for v in x)
    if isinstance(x, (torch.Tensor, TensorDictBase)):
        return x.clone()
    return x.copy() if isinstance(x, np.ndarray) else x


def build_worker_env(make_env: Callable[[int, int], EnvBase], transform, synergy, k: int, seed: int) -> EnvBase:
    """Worker k's env: make_env(k, seed) (its own worlds, seeded), the learner's synergy basis and transforms."""
    env = make_env(k, seed)
    env.set_seed(seed)
    if hasattr(env, "synergy"):
        env.synergy = synergy_from_state(synergy)
    return TransformedEnv(env, transform.clone())


class RolloutWorker(BaseCollector):
    """One Ray worker (a TorchRL collector class that `RayCollector` instantiates remotely): its env,
    the acting policy (a copy of the learner's) and a plain `Rollout` over them."""

    def __init__(self, create_env_fn, policy=None, *, frames_per_batch: int, exploration_type=ExplorationType.RANDOM,
                 worker_idx: int = 0, total_frames: int = -1, reset_at_each_iter: bool = False,
                 init_random_frames: int = 0, split_trajs: bool = False, max_frames_per_traj=-1,
                 policy_factory=None, device=None, storing_device=None, env_device=None, policy_device=None,
                 trust_policy=None, threads: int = 1, **unused):
        super().__init__()
        self.total_frames = total_frames
        # RayCollector passes every collector's keyword; those bgr's collector has no use for must be neutral.
        if (reset_at_each_iter or split_trajs or (init_random_frames or 0) > 0 or policy is None
                or max_frames_per_traj not in (None, -1)
                or policy_factory is not None or any(d is not None for d in (device, storing_device, env_device,
                                                                             policy_device)) or unused):
            raise ValueError("RolloutWorker: only a policy, frames_per_batch and the exploration type may be set "
                             f"(got reset_at_each_iter={reset_at_each_iter}, split_trajs={split_trajs}, "
                             f"init_random_frames={init_random_frames}, devices, or {sorted(unused)})")
        torch.set_num_threads(max(1, int(threads)))
        self.worker_idx = worker_idx
        if isinstance(create_env_fn, (list, tuple)):    # RayCollector hands a non-Collector class a list of makers
            if len(create_env_fn) != 1:
                raise ValueError(f"RolloutWorker: one env per worker, got {len(create_env_fn)} env makers")
            create_env_fn = create_env_fn[0]
        self.env = create_env_fn()
        self.policy = policy
        worlds = int(self.env.batch_size[0])
        if frames_per_batch % worlds:
            raise ValueError(f"RolloutWorker: frames_per_batch {frames_per_batch} is not a multiple of the "
                             f"{worlds} worlds of worker {worker_idx}")
        self.rollout = Rollout(self.env, policy, frames_per_batch // worlds, exploration_type)

    def __bool__(self) -> bool:
        """Ray tests an actor's truth when it stores a task's error: a collector is there (TorchRL's `__len__`,
        the count of batches, would raise for a collector without a frame budget)."""
        return True

    def collect_batch(self, weights, rng: dict) -> tuple[TensorDictBase, dict]:
        """Load the broadcast weights, draw on the streams `rng`, collect one batch [n, T]; the streams after."""
        self.policy.load_state_dict(weights)
        _set_rng(self.policy, rng)
        batch = self.rollout.collect()
        return batch, _rng_of(self.policy)

    def iterator(self):
        """Batches of the current weights, drawn on this worker's own process streams (TorchRL's iteration)."""
        while True:
            yield self.rollout.collect()

    def worker_state(self) -> dict:
        """The worlds (None on an engine without state capture), the carrier and the policy's memory."""
        base = self.env.base_env
        if not getattr(base, "supports_state", True):
            return {"env": None}
        memory = getattr(self.policy, "memory_state", None)
        return {"env": base.get_state(), "rollout": self.rollout.state_dict(),
                "memory": None if memory is None else memory()}

    def load_worker_state(self, state: dict) -> None:
        if state["env"] is None:
            return                       # fresh episodes (the engine could not save its worlds)
        self.env.base_env.set_state(state["env"])
        self.rollout.load_state_dict(state["rollout"])
        if state["memory"] is not None:
            self.policy.load_memory_state(state["memory"])

    def state_dict(self) -> dict:
        return self.worker_state()

    def load_state_dict(self, state_dict: dict, **kwargs) -> None:
        self.load_worker_state(state_dict)

    def set_seed(self, seed: int, static_seed: bool = False) -> int:
        return self.env.set_seed(seed, static_seed)

    def shutdown(self, timeout: float | None = None, close_env: bool = True, raise_on_error: bool = True) -> None:
        if close_env and not self.env.is_closed:
            self.env.close()


class RayRollout:
    """The learner's side of collection on Ray: the `Rollout` interface (collect, stats, state) over W workers.

    env: the learner's own env (its specs and synergy basis; never stepped), wrapped in the transforms
    every worker's env gets. make_env(k, seed): worker k's base env of `worlds` worlds (picklable: it
    runs on the workers). policy: the acting module, copied to each worker; its state_dict is sent
    every batch. address: "local" (a Ray on this machine for the run), "auto" (the cluster `ray start`
    made) or HOST:PORT. threads: physics threads of each worker, and the CPUs it reserves. The workers
    start at the first collect or load, so a synergy basis set on the learner before then (warm start,
    resume) reaches them.
    """

    def __init__(self, env: TransformedEnv, policy: torch.nn.Module, steps: int, exploration: ExplorationType, *,
                 make_env: Callable[[int, int], EnvBase], workers: int, worlds: int, seed: int,
                 address: str = "local", threads: int = 1):
        if workers < 1 or worlds < 1 or steps < 1:
            raise ValueError(f"RayRollout: workers, worlds and steps must be positive, got {workers}, {worlds}, "
                             f"{steps}")
        self.env, self.policy, self.steps, self.exploration = env, policy, int(steps), exploration
        self.make_env, self.workers, self.worlds, self.seed = make_env, int(workers), int(worlds), int(seed)
        self.address, self.threads = address or "local", max(1, int(threads))
        self.cpus = float(self.threads)          # each worker reserves one CPU per physics thread
        self.stats = EpisodeStats(self.num_envs)
        self.rng = [None] + [_fresh_rng(policy, worker_seed(seed, k)) for k in range(1, self.workers)]
        self.collector, self._owns_ray = None, False

    @property
    def num_envs(self) -> int:
        return self.workers * self.worlds

    def _start(self):
        if self.collector is not None:
            return self.collector
        import ray
        from torchrl.collectors.distributed import RayCollector

        init = {"address": self.address}
        if self.address == "local":              # a Ray of this machine for the run, just big enough
            init["num_cpus"] = max(1, round(self.workers * self.cpus))
        if not ray.is_initialized():
            try:
                ray.init(**init, include_dashboard=False, log_to_driver=False)
            except Exception as err:      # (Ray raises a bare Exception when its node starts late)
                raise RayStartError(f"--ray-address {self.address}: Ray did not start or connect ({err}); on a loaded "
                                    "machine start it once with `ray start --head` and pass --ray-address auto "
                                    "(docs/scale.md)") from None
            self._owns_ray = True
        have, need = ray.cluster_resources().get("CPU", 0.0), self.workers * self.cpus
        if have < need:
            raise UsageError(f"--workers {self.workers}: the Ray cluster at --ray-address {self.address} has {have:g} "
                             f"CPUs, the workers need {need:g} ({self.cpus:g} each, one per --threads)")
        synergy = synergy_state(self.env.base_env.synergy) if hasattr(self.env.base_env, "synergy") else None
        transform = self.env.transform.clone()          # detached from the learner's env (which stays here)
        makers = [partial(build_worker_env, self.make_env, transform, synergy, k, worker_seed(self.seed, k))
                  for k in range(self.workers)]
        self.collector = RayCollector(
            makers, self.policy, collector_class=RolloutWorker, frames_per_batch=self.num_envs * self.steps,
            total_frames=-1, sync=True, exploration_type=self.exploration, trust_policy=True,
            collector_kwargs={"threads": self.threads}, remote_configs={"num_cpus": self.cpus},
            weight_sync_schemes={}, ray_init_config=init)
        return self.collector

    def collect(self) -> TensorDictBase:
        """One batch [W * n, T]: worker k's worlds are rows k * n ... (k + 1) * n - 1."""
        import ray

        collector = self._start()
        weights = ray.put({k: v.detach().clone() for k, v in self.policy.state_dict().items()})
        self.rng[0] = _rng_of(self.policy)
        out = _owned(collector.map_fn("collect_batch", [(weights, rng) for rng in self.rng]))
        batches = [b for b, _ in out]
        self.rng = [r for _, r in out]
        _set_rng(self.policy, self.rng[0])          # the learner goes on from where worker 0 left its streams
        self.rng[0] = None
        batch = torch.cat(batches) if len(batches) > 1 else batches[0]
        for t in range(batch.shape[1]):
            self.stats.update(batch[:, t]["next"])
        return batch

    def state_dict(self) -> dict:
        """Every worker's worlds, carrier and policy memory, their streams (k > 0) and the episode statistics."""
        workers = _owned(self._start().map_fn("worker_state"))
        return {"workers": workers, "rng": self.rng[1:], "stats": self.stats.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        if len(state["workers"]) != self.workers:
            raise ValueError(f"RayRollout.load_state_dict: the state is of {len(state['workers'])} workers, this "
                             f"run has {self.workers} (resume with the same --workers)")
        self._start().map_fn("load_worker_state", [(s,) for s in state["workers"]])
        self.rng = [None, *state["rng"]]
        self.stats.load_state_dict(state["stats"])

    def close(self) -> None:
        if self.collector is not None:
            self.collector.shutdown()
            self.collector = None
        if self._owns_ray:
            import ray

            ray.shutdown()
            self._owns_ray = False



def ray_available() -> bool:
    """Whether the `ray` extra is installed."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True

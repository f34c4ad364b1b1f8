"""Teacher learning: PPO with a recurrent policy learns a memory task, recurrent state flows through the
collector, recurrent-mode replay matches step-wise collection, exact resume, safe checkpoints."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.modules import set_recurrent_mode

from bgr.backends import available_backends
from bgr.learn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from bgr.learn.models import NetworkConfig
from bgr.learn.ppo import PPOConfig, PPOTrainer
from bgr.learn.run import parse_budget
from bgr.learn.train import TeacherRunConfig, build_trainer
from bgr.robot.loader import load_robot


class RecallEnv(EnvBase):
    """A memory task with GraspLiftEnv's keys: a 2-D target is shown on the first step only, and every
    step pays -|a[:2] - target|^2. Without memory the best constant action pays -E|target|^2 per step."""

    batch_locked = True
    LENGTH = 6

    def __init__(self, num_envs: int = 64, seed: int = 0):
        super().__init__(batch_size=torch.Size([num_envs]))
        b = (num_envs,)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(*b, 3)), critic_observation=Unbounded(shape=(*b, 3)),
            grasp_score=Bounded(low=0.0, high=1.0, shape=(*b, 1)), lifting=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            physics_fault=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            reward_terms=Composite(coverage=Unbounded(shape=(*b, 1)), height=Unbounded(shape=(*b, 1)),
                                   hold=Unbounded(shape=(*b, 1)), shape=b), shape=b)
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(*b, 3))
        self.reward_spec = Unbounded(shape=(*b, 1))
        self.n = num_envs
        self.rng = np.random.default_rng(seed)
        self.target = np.zeros((num_envs, 2))
        self.t = np.zeros(num_envs, dtype=np.int64)

    def observation_scale(self, key):
        return torch.zeros(3), torch.ones(3)

    def get_state(self):
        return {"target": self.target.copy(), "t": self.t.copy(), "rng": self.rng.bit_generator.state}

    def set_state(self, s):
        self.target, self.t = s["target"].copy(), s["t"].copy()
        self.rng.bit_generator.state = s["rng"]

    def _set_seed(self, seed):
        self.rng = np.random.default_rng(seed)

    def _obs(self, reward, done):
        shown = (self.t == 0)[:, None]
        obs = np.concatenate([np.where(shown, self.target, 0.0), shown.astype(float)], axis=1)
        f = lambda x: torch.as_tensor(np.asarray(x, np.float32)).reshape(self.n, -1)  # noqa: E731
        z = torch.zeros(self.n, 1)
        hold = f(reward > -0.01)
        return TensorDict({"observation": f(obs), "critic_observation": f(obs), "grasp_score": z.clone(),
                           "lifting": torch.zeros(self.n, 1, dtype=torch.bool),
                           "physics_fault": torch.zeros(self.n, 1, dtype=torch.bool),
                           "reward_terms": TensorDict({"coverage": z.clone(), "height": z.clone(), "hold": hold}, [self.n]),
                           "reward": f(reward), "done": torch.as_tensor(done).reshape(-1, 1),
                           "terminated": torch.zeros(self.n, 1, dtype=torch.bool),
                           "truncated": torch.as_tensor(done).reshape(-1, 1)}, [self.n])

    def _reset(self, td=None, **kw):
        ids = np.arange(self.n) if td is None or "_reset" not in td.keys() else np.flatnonzero(td["_reset"].reshape(-1).numpy())
        self.target[ids] = self.rng.uniform(-0.6, 0.6, size=(len(ids), 2))
        self.t[ids] = 0
        out = self._obs(np.zeros(self.n), np.zeros(self.n, bool))
        del out["reward"]
        return out

    def _step(self, td):
        a = td["action"].numpy().astype(np.float64)
        reward = -np.sum((a[:, :2] - self.target) ** 2, axis=1)
        self.t += 1
        return self._obs(reward, self.t >= self.LENGTH)


SMALL = PPOConfig(steps_per_env=12, epochs=4, minibatches=2, lr=3e-3, entropy_coeff=0.0,
                  network=NetworkConfig(gru_hidden=32, mlp=(32,), init_std=0.3, init_score=0.0, init_targets="middle"))


def mean_step_reward(trainer: PPOTrainer, iterations: int = 2) -> float:
    trainer.rollout.stats.pop_episodes()                  # start from a clean count
    rewards = []
    for _ in range(iterations):
        rewards.append(float(trainer.rollout.collect()["next", "reward"].mean()))
    return float(np.mean(rewards))


@pytest.mark.slow
def test_ppo_learns_to_remember_a_target_beyond_the_memoryless_optimum():
    torch.manual_seed(0)
    trainer = PPOTrainer(RecallEnv(64, seed=0), SMALL)
    before = mean_step_reward(trainer)
    for _ in range(60):
        trainer.iteration()
    after = mean_step_reward(trainer)
    memoryless = -2 * 1.2 ** 2 / 12      # -E|target|^2 for target ~ U[-0.6, 0.6]^2: the best without memory
    assert before < memoryless
    # Steps 2..6 see no target: beating the memoryless bound by this much needs the GRU to carry it.
    assert after > 0.5 * memoryless, (before, after, memoryless)


def test_recurrent_replay_matches_stepwise_collection_across_resets():
    """Log-probs recomputed in recurrent mode over [N, T] sequences (with resets inside) equal those of collection."""
    torch.manual_seed(1)
    trainer = PPOTrainer(RecallEnv(8, seed=1), SMALL)
    batch = trainer.rollout.collect()                    # T = 12 > episode length 6: a reset inside every row
    assert bool(batch["is_init"][:, 6].all()) and not bool(batch["is_init"][:, 1:6].any())
    with torch.no_grad(), set_recurrent_mode(True):
        dist = trainer.actor.get_dist(batch.clone())
        logp = dist.log_prob(batch["action"])
    torch.testing.assert_close(logp, batch["action_log_prob"], atol=1e-4, rtol=1e-4)


@pytest.mark.slow
def test_recurrent_state_flows_through_the_collector():
    trainer = build_trainer(TeacherRunConfig(num_envs=3, threads=1, ppo=dataclasses.replace(PPOConfig(), steps_per_env=5)))
    try:
        batch = trainer.rollout.collect()
    finally:
        trainer.base_env.close()
    h, h_next = batch["actor_h"], batch["next", "actor_h"]
    assert torch.count_nonzero(h[:, 0]) == 0                      # primer: zero state at the episode start
    torch.testing.assert_close(h[:, 1:], h_next[:, :-1], rtol=0, atol=0)   # carried from step to step
    assert float((h_next[:, 1:] - h_next[:, :-1]).abs().amax()) > 1e-3       # and it changes
    assert torch.count_nonzero(batch["critic_h"][:, 1:]) > 0


@pytest.mark.slow
def test_resume_gives_the_same_next_update(tmp_path):
    cfg = TeacherRunConfig(num_envs=4, seed=1, threads=1, ppo=PPOConfig(steps_per_env=6, epochs=2, minibatches=2))
    uninterrupted = build_trainer(cfg)
    uninterrupted.iteration()
    uninterrupted.iteration()
    killed = build_trainer(cfg)
    killed.iteration()
    save_checkpoint(tmp_path / "c.pt", {"trainer": killed.state_dict()}, kind="teacher-run", robot=killed.base_env.robot)
    resumed = build_trainer(dataclasses.replace(cfg, seed=7))   # a different seed: everything must come from the file
    resumed.load_state_dict(load_checkpoint(tmp_path / "c.pt", kind="teacher-run", robot=resumed.base_env.robot)["trainer"])
    resumed.iteration()
    for a, b in zip(uninterrupted.params, resumed.params):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert max(float((a - b).detach().abs().max()) for a, b in zip(uninterrupted.params, killed.params)) > 0
    for t in (uninterrupted, killed, resumed):
        t.base_env.close()


def test_checkpoint_refuses_another_robot_and_another_kind(tmp_path):
    robot = load_robot("default")
    save_checkpoint(tmp_path / "p.pt", {"w": torch.ones(2), "a": np.arange(3)}, kind="teacher", robot=robot)
    out = load_checkpoint(tmp_path / "p.pt", kind="teacher", robot=robot)
    assert out["a"].tolist() == [0, 1, 2] and isinstance(out["a"], np.ndarray)
    other = dataclasses.replace(robot, name="other-robot")
    save_checkpoint(tmp_path / "run.pt", {"w": torch.ones(2)}, kind="teacher-run", robot=robot)
    with pytest.raises(CheckpointError, match="made for robot 'bgr-default'"):     # a run: the whole robot
        load_checkpoint(tmp_path / "run.pt", kind="teacher-run", robot=other)
    assert load_checkpoint(tmp_path / "p.pt", kind="teacher", robot=other)["a"].tolist() == [0, 1, 2]  # same hand
    with pytest.raises(CheckpointError, match="a 'teacher' checkpoint, expected 'student'"):
        load_checkpoint(tmp_path / "p.pt", kind="student", robot=robot)
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a bgr checkpoint"):
        load_checkpoint(tmp_path / "bad.pt", kind="teacher")


def test_checkpoint_load_rejects_arbitrary_pickles(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("executed",))

    torch.save({"format": 1, "kind": "teacher", "payload": Evil()}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match="not a bgr checkpoint"):
        load_checkpoint(tmp_path / "evil.pt", kind="teacher")


@pytest.mark.parametrize("text, expected", [("2h", (None, 7200.0)), ("45m", (None, 2700.0)), ("90s", (None, 90.0)),
                                            ("5M", (5_000_000, None)), ("200k", (200_000, None)),
                                            ("2.5e6", (2_500_000, None))])
def test_parse_budget(text, expected):
    assert parse_budget(text) == expected


@pytest.mark.parametrize("text", ["", "fast", "-3h", "0m", "3x"])
def test_parse_budget_rejects(text):
    with pytest.raises(ValueError, match="--budget"):
        parse_budget(text)


@pytest.mark.slow
def test_bgr_train_smoke_run_and_resume(tmp_path):
    """`bgr train` end to end with a tiny budget, then `--resume` extends the same curve."""
    import csv
    import subprocess
    import sys

    run = tmp_path / "run"
    base = [sys.executable, "-m", "bgr.cli", "train"]
    common = ["--num-envs", "4", "--steps-per-env", "8", "--threads", "1", "--torch-threads", "1"]
    subprocess.run(base + ["--budget", "200", "--out", str(run), *common], check=True, capture_output=True, timeout=300)
    for name in ("config.json", "metrics.csv", "checkpoint.pt", "policy.pt"):
        assert (run / name).is_file(), name
    first = list(csv.DictReader(open(run / "metrics.csv")))
    assert int(first[-1]["frames"]) >= 200
    done = subprocess.run(base + ["--resume", str(run), "--budget", "400"], check=True, capture_output=True,
                          timeout=300, text=True)
    assert "resumed at iteration" in done.stderr
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == list(range(1, len(rows) + 1))
    assert len(rows) > len(first) and int(rows[-1]["frames"]) >= 400
    assert float(rows[len(first)]["wall_s"]) > float(first[-1]["wall_s"])   # the clock continues
    # The trained file evaluates through `bgr eval --policy FILE`, and the report names its hash.
    import hashlib
    import json

    subprocess.run([sys.executable, "-m", "bgr.cli", "eval", "--policy", str(run / "policy.pt"), "--episodes", "2",
                    "--threads", "1", "--out", str(tmp_path / "eval")], check=True, capture_output=True, timeout=300)
    res = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert res["episodes"] == 2 and res["checkpoint_sha256"] == hashlib.sha256((run / "policy.pt").read_bytes()).hexdigest()


@pytest.mark.slow
@pytest.mark.parametrize("engine", [b for b in available_backends() if b != "mujoco"])
def test_training_on_an_engine_without_state_capture_resumes_with_fresh_episodes(engine, tmp_path, capfd):
    """PyBullet and SAPIEN cannot save their worlds: checkpoints keep everything else (networks, optimiser,
    counters, data), and `--resume` continues the run with fresh episodes and says so."""
    import csv

    from bgr.cli import main
    from bgr.learn.distill import StudentRunConfig, build_distiller
    from bgr.learn.run import read_config
    from bgr.learn.train import TeacherRunConfig, build_trainer

    tiny = ["--num-envs", "2", "--steps-per-env", "4", "--threads", "1", "--torch-threads", "1",
            "--checkpoint-minutes", "0"]
    teacher, student = tmp_path / "teacher", tmp_path / "student"
    assert main(["train", "--backend", engine, "--budget", "16", "--out", str(teacher), *tiny]) == 0
    assert main(["distill", "--backend", engine, "--teacher", str(teacher / "policy.pt"), "--budget", "16",
                 "--out", str(student), *tiny]) == 0
    for run, kind, config, build in ((teacher, "teacher-run", TeacherRunConfig, build_trainer),
                                     (student, "student-run", StudentRunConfig, build_distiller)):
        state = load_checkpoint(run / "checkpoint.pt", kind=kind)["trainer"]
        assert state["env"] is None and state["iterations"] == 2
        trainer = build(config.from_dict(read_config(run)))
        try:
            trainer.load_state_dict(state)
            assert trainer.iterations == 2 and trainer.rollout.carrier is None       # fresh episodes next
        finally:
            trainer.base_env.close()
    capfd.readouterr()
    assert main(["distill", "--resume", str(student)]) == 0             # budget spent: resumes, checkpoints, ends
    assert main(["train", "--resume", str(teacher), "--budget", "32"]) == 0
    assert [int(r["iteration"]) for r in csv.DictReader(open(teacher / "metrics.csv"))] == [1, 2, 3, 4]
    assert capfd.readouterr().err.count(f"with fresh episodes (the {engine} backend cannot save its worlds") == 2


@pytest.mark.slow
def test_teacher_warm_start_and_mixed_engine_run(tmp_path, capfd):
    """`bgr train --init RUN --mix-backends pybullet`: actor and critic start from RUN's checkpoint (lr 0: the
    run ends with exactly them), the worlds of both engines feed each PPO batch, the run resumes (PyBullet's
    worlds afresh, as it says); a teacher of another beta and a missing run are refused before any folder."""
    from bgr.cli import main
    from bgr.learn.checkpoint import file_sha256
    from bgr.learn.run import read_config

    tiny = ["--steps-per-env", "4", "--threads", "1", "--torch-threads", "1", "--checkpoint-minutes", "0"]
    first, mixed = tmp_path / "first", tmp_path / "mixed"
    assert main(["train", "--budget", "8", "--num-envs", "2", "--out", str(first), *tiny]) == 0
    assert main(["train", "--init", str(first), "--mix-backends", "pybullet", "--num-envs", "4", "--lr", "0",
                 "--seed", "1", "--budget", "32", "--out", str(mixed), *tiny]) == 0   # seed 1: another init
    start = load_checkpoint(first / "checkpoint.pt", kind="teacher-run")["trainer"]
    end = load_checkpoint(mixed / "checkpoint.pt", kind="teacher-run")["trainer"]
    for net in ("actor", "critic"):
        assert all(torch.equal(start[net][k], end[net][k]) for k in start[net]), net
    assert end["frames"] == 2 * 4 * 4 and end["env"] is not None and end["mixed"] == [None]
    stored = read_config(mixed)
    assert stored["mix_backends"] == ["pybullet"] and stored["init"] == str(first.resolve())
    assert stored["init_sha256"] == file_sha256(first / "checkpoint.pt")
    assert main(["train", "--resume", str(mixed), "--budget", "48"]) == 0
    err = capfd.readouterr().err
    assert "mixed mujoco (2 worlds) + pybullet (2 worlds)" in err
    assert "resumed at iteration 2 with fresh episodes (the pybullet backend cannot save its worlds" in err

    assert main(["train", "--init", str(first), "--beta", "0", "--budget", "8", "--num-envs", "2",
                 "--out", str(tmp_path / "bad"), *tiny]) == 2
    assert re.search("a teacher of beta 0.5 .* this run trains beta 0", capfd.readouterr().err)
    assert main(["train", "--init", str(tmp_path / "nowhere"), "--budget", "8", "--out", str(tmp_path / "bad"),
                 *tiny]) == 2
    assert re.search("nowhere: no (checkpoint.pt or )?config.json there", capfd.readouterr().err)
    assert not (tmp_path / "bad").exists()
    assert main(["train", "--resume", str(mixed), "--init", str(first)]) == 2
    assert re.search("--init cannot change", capfd.readouterr().err)


def test_teacher_warm_start_from_the_shipped_policy_trains_the_critic_first(tmp_path):
    """`bgr train --init teacher`: the actor starts as the shipped teacher's (same weights) and, during the
    default 20-iteration critic warm-up, stays exactly it while the fresh critic learns (lr > 0); the policy
    file's hash is stored; a negative warm-up is refused naming the flag."""
    from bgr.cli import main
    from bgr.learn.checkpoint import file_sha256
    from bgr.learn.policies import shipped_policy_path
    from bgr.learn.run import read_config
    from bgr.robot.loader import load_robot

    shipped = shipped_policy_path("teacher", load_robot("default"))
    actor = load_checkpoint(shipped, kind="teacher")["actor"]
    tiny = ["--steps-per-env", "4", "--threads", "1", "--torch-threads", "1", "--checkpoint-minutes", "0"]
    run = tmp_path / "fine"
    assert main(["train", "--init", "teacher", "--num-envs", "2", "--budget", "16", "--out", str(run), *tiny]) == 0
    end = load_checkpoint(run / "checkpoint.pt", kind="teacher-run")["trainer"]
    assert end["iterations"] == 2
    assert all(torch.equal(actor[k], end["actor"][k]) for k in actor)
    fresh = load_checkpoint(run / "checkpoint.pt", kind="teacher-run")["trainer"]["config"]
    assert fresh["critic_warmup_iterations"] == 20
    stored = read_config(run)
    assert stored["init"] == str(shipped.resolve()) and stored["init_sha256"] == file_sha256(shipped)

    # warm-up 0: the actor moves in the first iteration
    moved = tmp_path / "moved"
    assert main(["train", "--init", str(shipped), "--critic-warmup", "0", "--num-envs", "2", "--budget", "8",
                 "--out", str(moved), *tiny]) == 0
    after = load_checkpoint(moved / "checkpoint.pt", kind="teacher-run")["trainer"]["actor"]
    assert not all(torch.equal(actor[k], after[k]) for k in actor)
    assert main(["train", "--init", "teacher", "--critic-warmup", "-1", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()

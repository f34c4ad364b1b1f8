"""Collection on Ray (bgr.learn.remote), on a local Ray of two worker processes: one worker collects and
learns exactly as the in-process collector (same batches, same updated weights, PPO and DAgger); two
workers each step their own worlds (worker 0's exactly those of a local run of its worlds) and a run
resumes from a checkpoint to the same next batch and update; wrong collector flags are refused."""

from __future__ import annotations

import dataclasses
import os

import pytest
import torch

from bgr.errors import UsageError
from bgr.learn.checkpoint import load_checkpoint, save_checkpoint
from bgr.learn.distill import StudentRunConfig, build_distiller
from bgr.learn.policies import shipped_policy_path
from bgr.learn.ppo import PPOConfig
from bgr.learn.train import TeacherRunConfig, build_trainer
from bgr.robot.loader import load_robot

ray = pytest.importorskip("ray")

TIMINGS = ("collect_s", "learn_s", "env_steps_per_s")
PPO = TeacherRunConfig(num_envs=4, seed=3, threads=1, torch_threads=1,
                       ppo=PPOConfig(steps_per_env=5, epochs=2, minibatches=2))


@pytest.fixture(scope="module")
def local_ray():
    """A Ray of this machine with two worker CPUs for the whole module, or the cluster of $RAY_ADDRESS (e.g.
    one `ray start --head --num-cpus 2` made). A loaded machine can miss Ray's fixed 30 s start-up
    deadline; a failed start is retried twice."""
    for attempt in range(3):
        try:
            ray.init(**({} if os.environ.get("RAY_ADDRESS") else {"address": "local", "num_cpus": 2}),
                     include_dashboard=False, log_to_driver=False)
            break
        except Exception:                               # Ray raises a bare Exception on that timeout
            if attempt == 2:
                raise
    assert ray.cluster_resources().get("CPU", 0) >= 2
    yield
    ray.shutdown()


def iterations(trainer, n: int) -> tuple[list, list]:
    """n iterations; the batch each collected and the metrics each returned (timings left out)."""
    batches, metrics, collect = [], [], trainer.rollout.collect
    trainer.rollout.collect = lambda: batches.append(collect()) or batches[-1]
    for _ in range(n):
        metrics.append({k: v for k, v in trainer.iteration().items() if k not in TIMINGS})
    return batches, metrics


def assert_same_tensordicts(a, b):
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        assert torch.equal(a[key], b[key]), key


def assert_same_weights(a: torch.nn.Module, b: torch.nn.Module):
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k


def teacher_run(**changes):
    return dataclasses.replace(PPO, **changes)


@pytest.mark.slow
def test_one_ray_worker_learns_exactly_as_the_local_collector(local_ray):
    runs = []
    for cfg in (teacher_run(), teacher_run(collector="ray")):
        trainer = build_trainer(cfg)
        try:
            runs.append((*iterations(trainer, 2), trainer.actor, trainer.critic))
        finally:
            trainer.close()
    (local_batches, local_metrics, *local_nets), (ray_batches, ray_metrics, *ray_nets) = runs
    for a, b in zip(local_batches, ray_batches):
        assert_same_tensordicts(a, b)                   # same data ...
    for a, b in zip(local_nets, ray_nets):
        assert_same_weights(a, b)                       # ... same update, twice over
    assert local_metrics == ray_metrics
    assert local_metrics[-1]["loss_critic"] != local_metrics[0]["loss_critic"]    # the weights did move


@pytest.mark.slow
def test_two_workers_step_their_own_worlds_and_resume_exactly(local_ray, tmp_path):
    two = teacher_run(collector="ray", workers=2)
    alone = teacher_run(num_envs=2)                     # worker 0's worlds, collected in this process
    trainer = build_trainer(alone)
    try:
        (first_alone,), _ = iterations(trainer, 1)
    finally:
        trainer.close()

    uninterrupted = build_trainer(two)
    try:
        batches, _ = iterations(uninterrupted, 3)
        expected = (uninterrupted.actor.state_dict(), batches[2])
    finally:
        uninterrupted.close()
    assert batches[0].shape == (4, 5)
    learnt = ("advantage", "value_target")               # the learner's, from a critic pass over all worlds
    assert_same_tensordicts(batches[0][:2].exclude(*learnt), first_alone.exclude(*learnt))   # worker 0: the run's
    # seed and the learner's RNG
    assert not torch.equal(batches[0]["observation"][2:], batches[0]["observation"][:2])   # worker 1: its own

    killed = build_trainer(two)
    try:
        iterations(killed, 2)
        save_checkpoint(tmp_path / "c.pt", {"trainer": killed.state_dict()}, kind="teacher-run",
                        robot=killed.base_env.robot)
    finally:
        killed.close()
    resumed = build_trainer(dataclasses.replace(two, seed=11))   # everything must come from the file
    try:
        resumed.load_state_dict(load_checkpoint(tmp_path / "c.pt", kind="teacher-run",
                                                robot=resumed.base_env.robot)["trainer"])
        (batch,), _ = iterations(resumed, 1)
        assert_same_tensordicts(batch, expected[1])
        for k, v in expected[0].items():
            assert torch.equal(resumed.actor.state_dict()[k], v), k
    finally:
        resumed.close()


@pytest.mark.slow
def test_one_ray_worker_distills_exactly_as_the_local_collector(local_ray):
    teacher = shipped_policy_path("teacher", load_robot("default"))
    base = StudentRunConfig(teacher=str(teacher), num_envs=4, seed=2, threads=1, torch_threads=1,
                            dagger=dataclasses.replace(StudentRunConfig().dagger, steps_per_env=4, beta_iterations=2,
                                                       updates=2, batch_size=8, holdout_fraction=0.25))
    runs = []
    for cfg in (base, dataclasses.replace(base, collector="ray")):
        trainer = build_distiller(cfg)
        try:
            runs.append((*iterations(trainer, 2), trainer.student, trainer.generator.get_state()))
        finally:
            trainer.close()
    (local_batches, local_metrics, local_net, local_gen), (ray_batches, ray_metrics, ray_net, ray_gen) = runs
    for a, b in zip(local_batches, ray_batches):
        assert_same_tensordicts(a, b)
    assert 0 < float(local_batches[1]["teacher_acted"].float().mean()) < 1      # beta 0.5: both acted
    assert_same_weights(local_net, ray_net)
    assert torch.equal(local_gen, ray_gen)
    assert local_metrics == ray_metrics


def test_collector_flags_are_checked():
    with pytest.raises(UsageError, match="--workers 2: .*--collector ray"):
        teacher_run(workers=2)
    with pytest.raises(UsageError, match="--collector: expected one of local, ray"):
        teacher_run(collector="dask")
    with pytest.raises(UsageError, match="--num-envs 4: must split evenly over --workers 3"):
        teacher_run(collector="ray", workers=3)
    with pytest.raises(UsageError, match="mixed-engine"):
        teacher_run(collector="ray", mix_backends=("pybullet",))

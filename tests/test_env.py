"""GraspLiftEnv: TorchRL spec conformance (every installed engine), reproducibility, partial resets, rewards."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from bgr.backends import available_backends
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.tasks.grasp_lift import GraspLiftConfig

N = 3


@pytest.fixture(scope="module")
def env():
    e = GraspLiftEnv("mujoco", num_envs=N, seed=0, num_threads=1)
    yield e
    e.close()


def rollout(env, seed, steps=12):
    env.set_seed(seed)
    torch.manual_seed(seed)
    return env.rollout(steps, break_when_any_done=False)


def test_specs_pass_torchrl_check(env):
    check_env_specs(env, seed=1)


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "mujoco"])
def test_specs_pass_torchrl_check_on_every_engine(backend):
    e = GraspLiftEnv(backend, num_envs=2, seed=0, num_threads=1)
    try:
        check_env_specs(e, seed=1)
    finally:
        e.close()


def test_observation_dimensions_follow_the_paper(env):
    L, n, H = len(env.robot.hand.contact_links), env.n_hand, env.cfg.history
    td = env.reset()
    assert td["observation"].shape == (N, L + 3 + n)           # 21 + 3 + 20 = 44 on the default robot
    assert td["critic_observation"].shape == (N, L + 3 + n + 9)
    assert td["student_observation"].shape == (N, 2 * H * n)   # 200
    assert env.action_spec.shape == (N, n + 1)


def test_same_seed_gives_the_same_rollout(env):
    a, b = rollout(env, 7), rollout(env, 7)
    for key in ("observation", "student_observation", "critic_observation"):
        assert torch.equal(a["next", key], b["next", key])
    assert torch.equal(a["next", "reward"], b["next", "reward"])
    c = rollout(env, 8)
    assert not torch.equal(a["next", "critic_observation"], c["next", "critic_observation"])


def test_reward_is_the_weighted_sum_times_the_control_period(env):
    td = rollout(env, 3, steps=30)["next"]
    cfg, terms = env.cfg, td["reward_terms"]
    expected = env.policy_dt * (cfg.coverage_weight * terms["coverage"] + cfg.height_weight * terms["height"]
                                + cfg.hold_weight * terms["hold"])
    assert torch.allclose(td["reward"], expected, atol=1e-6)


def test_partial_reset_only_resets_the_masked_worlds(env):
    env.set_seed(0)
    td = env.reset()
    for _ in range(15):
        td["action"] = env.action_spec.rand()
        td = env.step(td)["next"]
    before = td["critic_observation"].clone()
    mask = torch.tensor([[False], [True], [False]])
    after = env.reset(td.set("_reset", mask))
    assert torch.equal(after["critic_observation"][[0, 2]], before[[0, 2]])
    assert not torch.equal(after["critic_observation"][1], before[1])
    assert int(env.episode.steps[1]) == 0 and int(env.episode.steps[0]) == 15
    # The student history of the reset world is refilled with its reset frame.
    hist = after["student_observation"][1].reshape(2, env.cfg.history, env.n_hand)
    assert torch.allclose(hist[0], hist[0][-1].expand_as(hist[0]))
    assert torch.all(hist[1] == 0)


@pytest.mark.slow
def test_episode_truncates_at_ten_seconds():
    cfg = GraspLiftConfig()
    e = GraspLiftEnv("mujoco", num_envs=1, seed=0, num_threads=1, config=cfg)
    try:
        assert e.max_steps == round(10.0 / (21 * 0.004))
        td = e.rollout(e.max_steps + 5, break_when_any_done=True)
        assert td.shape[-1] <= e.max_steps
        last = td[..., -1]["next"]
        assert bool(last["done"].all())
    finally:
        e.close()


def test_planned_episodes_start_exactly_as_planned_and_unplanned_resets_are_refused():
    import numpy as np

    from bgr.tasks.grasp_lift import draw_episodes

    e = GraspLiftEnv("mujoco", num_envs=2, seed=0, num_threads=1)
    try:
        k = len(e.scene.objects)
        draws = [draw_episodes(np.random.default_rng([7, i]), 1, k, e.cfg, np.array([i + 1])) for i in range(2)]
        e.plan_episodes([1, 0], draws)              # world 1 gets draws[0], world 0 draws[1]
        e.reset()
        pose, _ = e.backend.object_state()
        np.testing.assert_allclose(pose[1, :2], draws[0].object_xy[0], atol=1e-9)
        np.testing.assert_allclose(pose[0, :2], draws[1].object_xy[0], atol=1e-9)
        with pytest.raises(RuntimeError, match=r"worlds \[0, 1\] were reset without a planned episode"):
            e.reset()
    finally:
        e.close()


def test_observed_palm_frame_follows_an_arm_moved_without_a_step(env):
    """The reused palm FK is recomputed when q changes between steps (here: a backend reset of the arm)."""
    import numpy as np

    from bgr.geometry import mat_to_pose, quat_apply, quat_conj

    env.reset()
    be, arm = env.backend, env.robot.arm_slice
    q = be.joint_state()[0]
    q[:, arm] += np.array([0.2, -0.1, 0.1, 0.2, -0.2, 0.1, 0.3])
    pose = be.object_state()[0]
    be.reset(np.arange(N), q, pose)
    obs = env._observe(env._frame(env._read()))["observation"].numpy()
    palm = mat_to_pose(env.chain.fk(be.joint_state()[0][:, arm]))        # independent FK at the new q
    rel = quat_apply(quat_conj(palm[:, 3:]), pose[:, :3] - palm[:, :3])
    L = len(env.robot.hand.contact_links)
    np.testing.assert_array_equal(obs[:, L:L + 3], rel.astype(np.float32))

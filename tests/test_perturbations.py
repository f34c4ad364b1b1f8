"""Evaluation perturbations and student observation modes of GraspLiftEnv, each against an independent
expectation: latency shifts the applied action sequence by exactly k steps; encoder noise has the requested
std (chi-square bounds) and the offset shifts the observations exactly; gain, speed, friction and mass
factors read back from what the backend and controller hold; 10 Hz gives 25 physics steps per policy step
and the same episode seconds; the nominal Perturbation() changes no bit; the three student observations
equal the ones built by hand from recorded q, q_tgt and q_cmd; exact resume keeps the perturbation state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy import stats
from tensordict import TensorDict

from bgr.arm.interface import ArmCommand
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.hand.targets import hand_targets, score_from_action
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift import GraspLiftConfig, Randomization
from bgr.tasks.perturbations import Perturbation, parse_perturbation

N = 3
SHORT = dataclasses.replace(GraspLiftConfig(), episode_s=2.0)
PLAIN = dataclasses.replace(SHORT, randomization=Randomization.none())   # nominal gains, speed, mass, friction


@pytest.fixture(scope="module")
def robot():
    return load_robot("default")


def make_env(robot, perturbation=None, config=SHORT, seed=0, n=N):
    extra = {} if perturbation is None else {"perturbation": perturbation}
    return GraspLiftEnv("mujoco", robot, num_envs=n, config=config, seed=seed, num_threads=1, **extra)


def actions(env, steps: int, seed: int = 1) -> np.ndarray:
    """A fixed open-loop action sequence (steps, N, n + 1) in [-1, 1], float32 values as the env receives them."""
    a = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, env.num_envs, env.n_hand + 1))
    return a.astype(np.float32).astype(np.float64)


def roll(env, acts: np.ndarray, probe=None) -> list:
    """Reset, then apply `acts`; the observation tensordicts (reset first). probe(env) runs after each step."""
    tds = [env.reset()]
    for a in acts:
        td = tds[-1].clone()
        td["action"] = torch.as_tensor(a, dtype=torch.float32)
        tds.append(env.step(td)["next"])
        if probe is not None:
            probe(env)
    return tds


def spy(obj, name: str, log: list, transform=None):
    """Record the arguments of obj.name (and optionally rewrite its result) without changing what it does."""
    real = getattr(obj, name)

    def wrapper(*args, **kwargs):
        log.append([np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in args])
        out = real(*args, **kwargs)
        return out if transform is None else transform(out)

    setattr(obj, name, wrapper)


# ----------------------------------------------------------------------------- the dataclass


@pytest.mark.parametrize("field, value", [("kp_factor", 0.0), ("kd_factor", -1.0), ("v_max_factor", float("nan")),
                                          ("friction_factor", float("inf")), ("mass_factor", "2"),
                                          ("latency_steps", -1), ("latency_steps", 1.5), ("latency_steps", True),
                                          ("encoder_noise_std", -0.01), ("encoder_offset", float("nan")),
                                          ("policy_rate_hz", 0.0), ("name", "")])
def test_invalid_perturbations_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"Perturbation.{field}"):
        Perturbation(**{field: value})


def test_rate_faster_than_the_physics_is_refused(robot):
    with pytest.raises(ValueError, match="policy_rate_hz"):
        make_env(robot, Perturbation(policy_rate_hz=1000.0))


def test_bad_student_obs_mode_is_refused():
    with pytest.raises(ValueError, match="GraspLiftConfig.student_obs"):
        GraspLiftConfig(student_obs="q_des")


# ----------------------------------------------------------------------------- nominal identity


def test_nominal_perturbation_changes_no_bit(robot):
    plain, nominal = make_env(robot), make_env(robot, Perturbation())
    try:
        acts = actions(plain, 14)
        a, b = roll(plain, acts), roll(nominal, acts)
        for ta, tb in zip(a, b):
            for key in ("observation", "critic_observation", "student_observation", "grasp_score", "reward",
                        "object_position"):
                if key not in ta:                      # the reset output has no reward
                    continue
                assert ta[key].numpy().tobytes() == tb[key].numpy().tobytes(), key
        assert plain.backend.get_state()["data.qpos"].tobytes() == nominal.backend.get_state()["data.qpos"].tobytes()
    finally:
        plain.close(), nominal.close()


# ----------------------------------------------------------------------------- latency


@pytest.mark.parametrize("k", [1, 2])
def test_latency_applies_the_action_sequence_k_steps_late(robot, k):
    """The score the arm receives and the q_tgt the controller receives are those of the action k steps back."""
    env = make_env(robot, Perturbation(latency_steps=k))
    arm_in, ctrl_in, engaged = [], [], []
    spy(env.arm, "act", arm_in, transform=lambda cmd: engaged.append(cmd.engage.copy()) or cmd)
    spy(env.controller, "step", ctrl_in)
    try:
        acts = actions(env, 16)
        roll(env, acts)
    finally:
        env.close()
    scores = np.array([args[0].score for args in arm_in])
    expected = np.array([np.zeros(N)] * k + [score_from_action(a[:, -1]) for a in acts[:-k]])
    np.testing.assert_array_equal(scores, expected)
    hand, lo, hi = robot.hand, robot.hand.group.lower, robot.hand.group.upper
    for t in range(k, len(acts)):
        want = hand_targets(acts[t - k][:, :-1], engaged[t], lo, hi, hand.pregrasp, env.synergy, env.cfg.beta)
        np.testing.assert_array_equal(ctrl_in[t][1], want)
    assert any(e.any() for e in engaged), "the episode never engaged: the test saw only pre-grasp targets"


def test_latency_holds_the_hand_until_the_first_action_arrives(robot):
    """Engaged from the first step, a hand with latency 2 keeps its command for 2 steps, then follows a_0."""
    k = 2
    env = make_env(robot, Perturbation(latency_steps=k), config=PLAIN)
    sent = []
    spy(env.arm, "act", [], transform=lambda cmd: ArmCommand(cmd.palm_target, np.ones(N, bool)))
    spy(env.backend, "step", sent)
    try:
        acts = np.ones((4, N, env.n_hand + 1))          # open every joint fully: far from home
        roll(env, acts)
    finally:
        env.close()
    home = robot.home[robot.hand_slice]
    for t in range(k):
        np.testing.assert_array_equal(sent[t][0][:, :, robot.hand_slice], np.broadcast_to(home, (N, 21, len(home))))
        np.testing.assert_array_equal(sent[t][1][:, :, robot.hand_slice], 0.0)
    assert np.abs(sent[k][1][:, :, robot.hand_slice]).max() > 1.0    # the delayed first action moves it


# ----------------------------------------------------------------------------- encoder errors


def paired_hand_readings(robot, perturbation, steps=24):
    """Teacher hand q and student frames of a perturbed and a nominal env under the same actions."""
    nominal, noisy = make_env(robot), make_env(robot, perturbation)
    try:
        acts = actions(nominal, steps)
        a, b = roll(nominal, acts), roll(noisy, acts)
        same_draws = np.array_equal(nominal.object_index, noisy.object_index) and np.array_equal(
            nominal.episode.object_estimate, noisy.episode.object_estimate)
        n = nominal.n_hand
    finally:
        nominal.close(), noisy.close()
    return a, b, n, same_draws


def test_encoder_noise_has_the_requested_std_and_is_fresh_every_step(robot):
    std = 0.01
    a, b, n, same_draws = paired_hand_readings(robot, Perturbation(encoder_noise_std=std))
    assert same_draws                                      # its own random stream: the episodes are the same
    e = np.stack([(tb["observation"][:, -n:].double() - ta["observation"][:, -n:].double()).numpy()
                  for ta, tb in zip(a, b)])                 # (T + 1, N, n): the noise (physics is untouched)
    x = e.reshape(-1)
    dof = x.size - 1
    lo, hi = stats.chi2.ppf([stats.norm.cdf(-3), stats.norm.cdf(3)], dof)
    assert lo < dof * x.var(ddof=1) / std ** 2 < hi
    assert abs(x.mean()) < 3 * std / np.sqrt(x.size)
    r = np.corrcoef(e[1:].reshape(-1), e[:-1].reshape(-1))[0, 1]   # fresh draws: no step-to-step correlation
    assert abs(r) < 3 / np.sqrt(e[1:].size)
    # The student sees the same reading as the teacher at that step (its newest q frame) ...
    H = GraspLiftConfig().history
    for tb in b:
        newest = tb["student_observation"][:, (H - 1) * n:H * n]
        torch.testing.assert_close(newest, tb["observation"][:, -n:], rtol=0, atol=0)
    # ... and everything that is not a hand reading is untouched.
    for ta, tb in zip(a, b):
        assert torch.equal(ta["observation"][:, :-n], tb["observation"][:, :-n])
        assert torch.equal(ta["object_position"], tb["object_position"])


def test_encoder_offset_shifts_every_hand_reading_exactly(robot):
    off = 0.05
    a, b, n, _ = paired_hand_readings(robot, Perturbation(encoder_offset=off), steps=10)
    for ta, tb in zip(a, b):
        torch.testing.assert_close(tb["observation"][:, -n:], ta["observation"][:, -n:] + off, rtol=0, atol=1e-6)
        torch.testing.assert_close(tb["student_observation"], ta["student_observation"] + off, rtol=0, atol=1e-6)
        assert torch.equal(ta["observation"][:, :-n], tb["observation"][:, :-n])
        assert torch.equal(ta["object_position"], tb["object_position"])


# ----------------------------------------------------------------------------- servo and object factors


def test_gain_speed_friction_and_mass_factors_reach_the_backend(robot):
    p = Perturbation(kp_factor=2.0, kd_factor=0.5, v_max_factor=1.5, friction_factor=0.5, mass_factor=2.0)
    nominal, perturbed = make_env(robot), make_env(robot, p)       # same seed: the same randomised draws
    try:
        nominal.reset(), perturbed.reset()
        s0, s1 = nominal.backend.get_state(), perturbed.backend.get_state()
        hand, arm = robot.hand_slice, robot.arm_slice
        np.testing.assert_allclose(s1["kp"][:, hand], 2.0 * s0["kp"][:, hand], rtol=1e-12)
        np.testing.assert_allclose(s1["kd"][:, hand], 0.5 * s0["kd"][:, hand], rtol=1e-12)
        np.testing.assert_array_equal(s1["kp"][:, arm], s0["kp"][:, arm])
        np.testing.assert_array_equal(s1["kd"][:, arm], s0["kd"][:, arm])
        assert not np.allclose(s0["kp"][:, hand], robot.stacked("kp")[hand])   # the draw is there too
        np.testing.assert_allclose(perturbed.backend.object_mass(), 2.0 * nominal.backend.object_mass(), rtol=1e-12)
        np.testing.assert_allclose(perturbed.object_friction, 0.5 * nominal.object_friction, rtol=1e-12)
        np.testing.assert_allclose(s1["object_friction"], perturbed.object_friction, rtol=1e-12)   # what is set
        np.testing.assert_allclose(perturbed.controller.hand_v_max, 1.5 * nominal.controller.hand_v_max, rtol=1e-12)
    finally:
        nominal.close(), perturbed.close()


@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_v_max_factor_bounds_the_hand_command_rate(robot, factor):
    """Far from its target the Eq. 4 command moves at exactly v_max x factor (nominal randomisation)."""
    env = make_env(robot, Perturbation(v_max_factor=factor), config=PLAIN)
    sent = []
    spy(env.arm, "act", [], transform=lambda cmd: ArmCommand(cmd.palm_target, np.ones(N, bool)))
    spy(env.backend, "step", sent)
    try:
        roll(env, np.ones((1, N, env.n_hand + 1)))
    finally:
        env.close()
    qd = np.abs(sent[0][1][:, :, robot.hand_slice])
    assert qd.max() == pytest.approx(robot.hand.v_max * factor, rel=1e-12)


def test_kp_factor_speeds_up_the_servo_step_response_as_sqrt_kp(robot):
    """Backend physics: a hand joint's PD step response (free finger, fixed command) scales in time as 1/sqrt(kp).

    With kd scaled by sqrt(kp factor) the damping ratio is kept, so the error at time t with kp x 4
    equals the nominal error at time 2 t. The command is stepped by holding a fixed q_cmd in the backend.
    """
    nominal = make_env(robot, config=PLAIN, n=1)
    fast = make_env(robot, Perturbation(kp_factor=4.0, kd_factor=2.0), config=PLAIN, n=1)
    j = robot.hand_slice.start + 5                      # index flexion joint, free in the air at home
    traces = []
    try:
        for env, steps in ((nominal, 40), (fast, 20)):
            env.reset()
            q0 = env.backend.joint_state()[0].copy()
            cmd = q0.copy()
            cmd[0, j] += 0.1                            # kp x 4 x 0.1 rad = 1.2 N m: below the 2 N m effort
            e = []
            for _ in range(steps):
                env.backend.step(np.repeat(cmd[:, None], 1, axis=1), np.zeros((1, 1, cmd.shape[1])))
                e.append(env.backend.joint_state()[0][0, j] - q0[0, j])
            traces.append(np.array(e))
    finally:
        nominal.close(), fast.close()
    slow, quick = traces
    # quick[t] after t + 1 steps of the fast servo ~ slow after 2 (t + 1) steps of the nominal one
    np.testing.assert_allclose(quick[:19], slow[1:39:2], atol=0.02 * 0.1)
    assert abs(slow[9] - quick[9]) > 0.1 * 0.1            # and the two differ at the same time


# ----------------------------------------------------------------------------- policy rate


def test_ten_hertz_policy_keeps_the_episode_seconds(robot):
    env = make_env(robot, Perturbation(policy_rate_hz=10.0), n=1)
    sent = []
    spy(env.backend, "step", sent)
    try:
        assert env.cfg.physics_steps_per_policy == 25 and env.controller.config.nstep == 25
        assert env.policy_dt == pytest.approx(0.1)
        td = env.reset()
        steps = 0
        while True:
            td["action"] = torch.zeros(1, env.n_hand + 1)
            td = env.step(td)["next"]
            steps += 1
            if bool(td["done"].any()):
                break
    finally:
        env.close()
    assert all(s[0].shape[1] == 25 for s in sent)
    physics_seconds = sum(s[0].shape[1] for s in sent) * env.scene.physics.dt
    assert steps == 20 and physics_seconds == pytest.approx(SHORT.episode_s, abs=1e-9)
    nominal = SHORT.max_policy_steps(env.scene) * SHORT.policy_dt(env.scene)
    assert abs(nominal - SHORT.episode_s) <= SHORT.policy_dt(env.scene) / 2   # the nominal rate: the same seconds


# ----------------------------------------------------------------------------- student observation modes


def test_student_observation_modes_follow_q_q_tgt_and_q_cmd(robot):
    """Each mode's observation equals the frames built by hand from the recorded q, q_tgt and q_cmd."""
    H, steps = SHORT.history, 8
    hand = robot.hand_slice
    envs = {m: make_env(robot, config=dataclasses.replace(SHORT, student_obs=m)) for m in ("q_cmd", "q_tgt", "q")}
    try:
        n = envs["q"].n_hand
        acts = actions(envs["q"], steps)
        rec = {}
        for mode, env in envs.items():
            tgt, q, cmd = [], [], []
            spy(env.controller, "step", tgt)
            spy(env.arm, "act", [], transform=lambda c: ArmCommand(c.palm_target, np.ones(N, bool)))   # engaged
            def probe(e, q=q, cmd=cmd):
                q.append(e.backend.joint_state()[0][:, hand].copy())
                cmd.append(e.controller.q_cmd[:, hand].copy())

            tds = roll(env, acts, probe)
            rec[mode] = (tds, np.array(q), np.array([t[1] for t in tgt]), np.array(cmd))
            assert env.observation_spec["student_observation"].shape[-1] == (1 if mode == "q" else 2) * H * n
            offset, scale = env.observation_scale("student_observation")
            assert offset.shape[-1] == scale.shape[-1] == env.observation_spec["student_observation"].shape[-1]
    finally:
        for env in envs.values():
            env.close()
    q = rec["q_cmd"][1]
    for mode in ("q_tgt", "q"):                      # the observation mode does not change the physics
        np.testing.assert_array_equal(rec[mode][1], q)
    q_tgt, q_cmd = rec["q_tgt"][2], rec["q_cmd"][3]
    home = robot.home[hand]
    pre = np.broadcast_to(robot.hand.pregrasp, (N, n))
    # Frames before the first step are the reset reading: q = home, q_cmd = home, q_tgt = pre-grasp.
    qs = np.concatenate([np.broadcast_to(home, (H - 1, N, n)), np.broadcast_to(home, (1, N, n)), q])
    errors = {"q_cmd": np.concatenate([np.zeros((H, N, n)), q - q_cmd]),
              "q_tgt": np.concatenate([np.broadcast_to(home - pre, (H, N, n)), q - q_tgt])}
    for t in range(steps + 1):                      # observation after t steps: frames t .. t + H - 1
        frames = qs[t:t + H].transpose(1, 0, 2).reshape(N, H * n)
        for mode in ("q_cmd", "q_tgt", "q"):
            want = frames if mode == "q" else np.concatenate(
                [frames, errors[mode][t:t + H].transpose(1, 0, 2).reshape(N, H * n)], axis=1)
            got = rec[mode][0][t]["student_observation"].numpy()
            np.testing.assert_array_equal(got, want.astype(np.float32), err_msg=f"{mode}, t = {t}")
    assert np.abs(q_tgt - q_cmd).max() > 0.1         # the modes really differ


# ----------------------------------------------------------------------------- exact resume


def test_resume_keeps_the_latency_fifo_and_the_noise_stream(robot):
    p = Perturbation(latency_steps=2, encoder_noise_std=0.01, encoder_offset=0.02)
    env = make_env(robot, p)
    try:
        acts = actions(env, 12)
        roll(env, acts[:5])
        snap = env.get_state()

        def cont():
            out = []
            for a in acts[5:]:
                td = TensorDict({"action": torch.as_tensor(a, dtype=torch.float32)}, batch_size=[N])
                td = env.step(td)["next"]
                out.append((td["observation"].clone(), td["student_observation"].clone(), td["grasp_score"].clone()))
            return out

        env.set_state(snap)
        first = cont()
        env.set_state(snap)
        second = cont()
    finally:
        env.close()
    for x, y in zip(first, second):
        for u, v in zip(x, y):
            assert torch.equal(u, v)


# ----------------------------------------------------------------------------- --perturb FIELD=VALUE


def test_parse_perturbation_builds_the_named_fields():
    p = parse_perturbation(["friction_factor=1.5", "latency_steps=2", "policy_rate_hz=10"])
    assert p == Perturbation("friction_factor=1.5 latency_steps=2 policy_rate_hz=10.0", friction_factor=1.5,
                             latency_steps=2, policy_rate_hz=10.0)
    assert parse_perturbation([]) == Perturbation()


@pytest.mark.parametrize("item, words", [
    ("friction=1.5", "unknown field 'friction'"),
    ("friction_factor", "expected FIELD=VALUE"),
    ("friction_factor=", "expected FIELD=VALUE"),
    ("latency_steps=1.5", "latency_steps expects an integer"),
    ("kp_factor=fast", "kp_factor expects a number"),
    ("mass_factor=-1", "Perturbation.mass_factor"),
])
def test_parse_perturbation_names_the_bad_item(item, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(")):
        parse_perturbation([item])


def test_parse_perturbation_refuses_a_field_given_twice():
    with pytest.raises(ValueError, match="given twice"):
        parse_perturbation(["kp_factor=2", "kp_factor=0.5"])

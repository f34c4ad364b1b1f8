"""Deployment scenes and smoothing: MuJoCo obstacles (contacts with the robot), the socket's friction torque
against the closed form of a Coulomb-braked spin, and Ruckig-smoothed arm commands within the YAML limits."""

from __future__ import annotations

import numpy as np
import pytest

from bgr.arm.interface import ArmCommand
from bgr.control.lowlevel import LowLevelConfig, LowLevelController, smooth_sequence
from bgr.control.trajectory import ArmMotionLimits, JointSmoother
from bgr.geometry import mat_to_pose
from bgr.kinematics import palm_chain
from bgr.robot.loader import load_robot
from bgr.scene import BoxObstacleSpec, SceneSpec, SocketSpec
from bgr.tasks.scenes import BULB

mujoco = pytest.importorskip("mujoco")
from bgr.backends import make_backend  # noqa: E402


def test_obstacle_contact_flags_follow_the_obstacle_onto_a_link():
    spec = load_robot("default")
    scene = SceneSpec(robot=spec, objects=(BULB,), obstacles=(BoxObstacleSpec((0.03, 0.03, 0.03)),) * 2)
    be = make_backend("mujoco", scene, 2)
    try:
        away = np.tile([0.0, 0.8, 0.5, 1.0, 0.0, 0.0, 0.0], (2, 2, 1))
        be.set_obstacle_poses([0, 1], away)
        assert not be.obstacle_contact_flags().any()
        on_link = away.copy()
        on_link[1, 1, :3] = be.link_pose("link4")[1, :3]               # world 1, obstacle 1 inside link 4
        be.set_obstacle_poses([0, 1], on_link)
        assert be.obstacle_contact_flags().tolist() == [[False, False], [False, True]]
        with pytest.raises(ValueError, match=r"\(2, 2, 7\)"):
            be.set_obstacle_poses([0, 1], away[:, :1])
    finally:
        be.close()


def test_socket_brakes_a_spinning_bulb_at_torque_over_inertia_and_holds_it_seated():
    izz = BULB.mass * BULB.size[0] ** 2 / 2          # solid cylinder about its axis
    torque = 10.0 * izz                               # brakes 10 rad/s^2
    scene = SceneSpec(robot=None, objects=(BULB,), socket=SocketSpec(torque=torque))
    be = make_backend("mujoco", scene, 1)
    try:
        pose, _ = be.object_state()
        z0 = pose[0, 2]
        assert be.object_inertia()[0, 2] == pytest.approx(izz, rel=1e-6)
        w0 = 2.0
        be.apply_object_velocity([0], [[0.0, 0.0, 0.0, 0.0, 0.0, w0]])
        T = 25                                   # 0.1 s: w0 - torque / izz * t stays > 0
        be.step(np.zeros((1, T, 0)), np.zeros((1, T, 0)))
        pose, vel = be.object_state()
        expected = w0 - torque / izz * T * be.dt
        assert expected > 0.5
        assert vel[0, 5] == pytest.approx(expected, rel=0.05)
        assert abs(pose[0, 2] - z0) < 1e-3 and np.abs(vel[0, :2]).max() < 1e-2   # seated: no drift
    finally:
        be.close()


def test_socket_carries_the_bulb_without_sinking():
    """The socket holds the bulb against its weight (hold_force 200 N >> 0.8 N): seated, it stays where it is."""
    be = make_backend("mujoco", SceneSpec(robot=None, objects=(BULB,), socket=SocketSpec()), 1)
    try:
        p0, _ = be.object_state()
        be.step(np.zeros((1, 500, 0)), np.zeros((1, 500, 0)))           # 2 s
        p1, _ = be.object_state()
        assert np.abs(p1[0, :3] - p0[0, :3]).max() < 5e-4
    finally:
        be.close()


def test_smoothed_commands_respect_the_yaml_limits_and_reach_the_unsmoothed_command():
    spec = load_robot("default")
    chain = palm_chain(spec)
    N, cfg = 2, LowLevelConfig()
    lim = ArmMotionLimits.from_spec(spec)
    make = lambda sm: LowLevelController(chain, N, 0, spec.arm.lower, spec.arm.upper, 1.5, 2.5, 0.2, cfg,
                                         smoother=sm)
    raw, smooth = make(None), make(JointSmoother(lim, N, cfg.dt, synchronized=False))
    home = np.tile(spec.arm_home, (N, 1))
    for c in (raw, smooth):
        c.reset(None, home)
    target = mat_to_pose(chain.fk(home))
    target[:, 2] -= [0.15, 0.05]
    seq, q_arm = [home[:, None]], home
    for _ in range(60):
        q_s, _ = smooth.step(ArmCommand(target, np.zeros(N, bool)), np.zeros((N, 0)), q_arm)
        q_r, _ = raw.step(ArmCommand(target, np.zeros(N, bool)), np.zeros((N, 0)), q_arm)
        seq.append(q_s)
    q = np.concatenate(seq, axis=1)                                     # (N, K, 7) every 4 ms
    for k, bound in ((1, lim.max_velocity), (2, lim.max_acceleration), (3, lim.max_jerk)):
        d = np.abs(np.diff(q, n=k, axis=1)) / cfg.dt ** k
        assert (d <= bound * (1 + 1e-6) + 1e-9).all(), f"derivative {k} above its limit"
    np.testing.assert_allclose(q[:, -1], q_r[:, -1], atol=1e-6)        # converged to the DLS command
    np.testing.assert_array_equal(smooth.q_cmd, raw.q_cmd)             # IK state is the unsmoothed command


def test_smoothed_command_trails_a_ramp_by_the_stopping_distance_and_never_passes_a_halt():
    """The low-level controller's smoothing plans to stop at the latest command: behind a command ramping at v it
    settles the closed-form jerk-limited stopping distance v^2 / 2a + v a / 2j behind, and when the command
    halts it comes to rest on it without passing it (a smoother told to pass it at its speed overshoots)."""
    spec = load_robot("default")
    lim = ArmMotionLimits.from_spec(spec)
    a, j, dt, v = float(lim.max_acceleration[0]), float(lim.max_jerk[0]), 0.004, 0.5
    home = np.asarray(spec.arm_home, dtype=float)
    t = dt * np.arange(1, 301)                                    # 1.2 s ramp of joint 1, then 0.8 s halted
    ramp = np.minimum(t, 0.6) * v
    q = np.tile(home, (1, len(t), 1))
    q[0, :, 0] += ramp
    qd = np.zeros_like(q)
    qd[0, :, 0] = np.where(t <= 0.6, v, 0.0)
    sm = JointSmoother(lim, 1, dt, synchronized=False)
    sm.reset(None, home[None])
    out, _ = smooth_sequence(sm, q, qd)
    gap = q[0, :, 0] - out[0, :, 0]
    stop = v ** 2 / (2 * a) + v * a / (2 * j)
    steady = (t > 0.4) & (t <= 0.6)
    np.testing.assert_allclose(gap[steady], stop, atol=v * dt)     # within one physics step of command travel
    assert out[0, :, 0].max() <= home[0] + 0.6 * v + 1e-9          # never past the halt
    assert out[0, -1, 0] == pytest.approx(home[0] + 0.6 * v, abs=1e-9)
    np.testing.assert_allclose(out[0, :, 1:], np.tile(home[1:], (len(t), 1)), atol=1e-12)


def test_relax_hand_restarts_the_hand_command_at_the_measured_posture():
    """relax_hand: the relaxed world's next hand command sequence is Eq. 4 integrated from the measured posture
    (no servo error left: no grip force), the other world's from its own (gripping) command; shapes are checked."""
    from bgr.control.velocity_field import integrate_command

    spec = load_robot("default")
    chain = palm_chain(spec)
    N, nh, cfg = 2, len(spec.hand.pregrasp), LowLevelConfig()
    ctrl = LowLevelController(chain, N, nh, spec.arm.lower, spec.arm.upper, 1.5, 2.5, 0.2, cfg)
    home = np.tile(spec.arm_home, (N, 1))
    gripping = np.tile(np.asarray(spec.hand.close), (N, 1))          # command 0.5 rad past the measured posture
    measured = gripping - 0.5
    ctrl.reset(None, np.concatenate([home, gripping], axis=1))
    ctrl.relax_hand(np.array([True, False]), measured[:1])
    open_ = np.tile(spec.hand.pregrasp, (N, 1))
    q_seq, _ = ctrl.step(ArmCommand(mat_to_pose(chain.fk(home)), np.zeros(N, bool)), open_, home)
    want0, _ = integrate_command(measured[:1], open_[:1], 2.5, 0.2, cfg.dt, cfg.nstep)
    want1, _ = integrate_command(gripping[1:], open_[1:], 2.5, 0.2, cfg.dt, cfg.nstep)
    np.testing.assert_allclose(q_seq[:1, :, chain.dof:], want0)
    np.testing.assert_allclose(q_seq[1:, :, chain.dof:], want1)
    with pytest.raises(ValueError, match=r"relax_hand\(q_hand\)"):
        ctrl.relax_hand([0, 1], measured[:1])


@pytest.mark.parametrize("engine", ["pybullet", "sapien"])
def test_engines_without_scene_extras_refuse_obstacles_and_the_socket_as_a_usage_error(engine):
    """PyBullet and SAPIEN do not build obstacles or the socket yet: a user error naming the engine and the
    way out (`bgr: error: ...` from the command line), before any world is built."""
    pytest.importorskip(engine)
    from bgr.errors import UsageError

    spec = load_robot("default")
    for scene in (SceneSpec(robot=spec, objects=(BULB,), obstacles=(BoxObstacleSpec((0.03, 0.03, 0.03)),)),
                  SceneSpec(robot=spec, objects=(BULB,), socket=SocketSpec())):
        with pytest.raises(UsageError, match=f"the {engine} backend does not build scene obstacles.*--backend mujoco"):
            make_backend(engine, scene, 1)

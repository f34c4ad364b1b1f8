"""Low-level controller (paper Sec. "Low-Level Velocity Controller"): palm target + hand targets -> joint commands.

Once per policy step it turns the arm's palm target into arm joint commands (pose error ->
bounded twist -> damped least-squares IK -> integration from the previous arm command, with
velocity and joint-limit clipping) and the hand's q_tgt into hand commands (Eq. 4 velocity field,
integrated from the previous hand command), for the T physics steps until the next policy step.
The PD servo of Eq. 5 (bgr.control.pd) tracks these commands inside the backend.

With a `JointSmoother` (bgr.control.trajectory, Ruckig) the arm's command sequence is smoothed in
joint space: the DLS/QP command, integrated as without smoothing, is the position the smoother
re-targets at every physics step (to arrive at rest: see smooth_sequence), and the jerk-limited
output goes to the servos. The IK and the QP keep linearising at their own (unsmoothed) command, so smoothing adds
a bounded lag and never changes what they solve; without a smoother nothing changes.

With `tensor_device` the controller's state (previous command, limits, Eq. 4 parameters) lives in torch
tensors on that device and `step` runs the same pure functions on them (bgr.arrays): the DLS arm and
Eq. 4 only; the QP arm (OSQP) and the smoother (Ruckig) are host libraries and refuse a tensor device.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bgr.arm.interface import ArmCommand
from bgr.arrays import asarray, assign, namespace, on_device
from bgr.control._shapes import per_world
from bgr.control.ik import arm_command_sequence, dls_ik
from bgr.control.twist import bounded_twist, pose_error
from bgr.control.velocity_field import integrate_command
from bgr.geometry import mat_to_pose
from bgr.kinematics import SerialChain

if TYPE_CHECKING:    # osqp is imported only when the QP arm is chosen: the training path does not need it
    from bgr.control.qp_arm import QPArmController
    from bgr.control.trajectory import JointSmoother

ARM_QD_MAX = 1.5   # rad/s, arm joint-velocity bound of the low-level controller (below the Rizon's limits)
_ERROR_SOURCES = ("command", "measured")
_ARM_CONTROLLERS = ("dls", "qp")


@dataclass(frozen=True)
class LowLevelConfig:
    """Rates and bounds of the low-level controller (SI units).

    dt: physics step (s); nstep: physics steps per policy step (the paper: 4 ms, 21 steps).
    max_linear (m/s), max_angular (rad/s): palm twist bounds; linear_slowdown (m), angular_slowdown
    (rad): distances within which the twist shrinks linearly to zero. damping: DLS lambda.
    error_source: "command" (default) computes the palm error and Jacobian at the previous arm
    command: the command walks to the target's IK solution and stops there, so while the arm is
    blocked (hand on the object or the table) its lead over the measured q stays the target's
    depth, whatever the time blocked. "measured" computes them at the measured arm q (closes the
    loop on the real palm) but, integrated from the previous command, winds up while the arm is
    blocked: the lead grows by the bounded IK rate every step until the servo saturates
    (docs/engines.md, "Scripted baseline").
    arm_controller: "dls" (default, training) turns the twist into joint velocities by damped least
    squares; "qp" by the QP arm (bgr.control.qp_arm: joint, velocity and collision constraints).
    """

    dt: float = 0.004
    nstep: int = 21
    max_linear: float = 0.3
    max_angular: float = 1.0
    linear_slowdown: float = 0.05
    angular_slowdown: float = 0.3
    damping: float = 0.05
    error_source: str = "command"
    arm_controller: str = "dls"

    def __post_init__(self) -> None:
        for name in ("dt", "max_linear", "max_angular", "linear_slowdown", "angular_slowdown"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LowLevelConfig.{name}: must be > 0, got {getattr(self, name)}")
        if int(self.nstep) != self.nstep or self.nstep < 1:
            raise ValueError(f"LowLevelConfig.nstep: must be a positive integer, got {self.nstep}")
        if not self.damping >= 0:
            raise ValueError(f"LowLevelConfig.damping: must be >= 0, got {self.damping}")
        if self.error_source not in _ERROR_SOURCES:
            raise ValueError(f"LowLevelConfig.error_source: expected one of {_ERROR_SOURCES}, "
                             f"got {self.error_source!r}")
        if self.arm_controller not in _ARM_CONTROLLERS:
            raise ValueError(f"LowLevelConfig.arm_controller: expected one of {_ARM_CONTROLLERS}, "
                             f"got {self.arm_controller!r}")


def palm_jacobian_and_twist(chain: SerialChain, q_arm: np.ndarray, palm_target: np.ndarray,
                            config: LowLevelConfig) -> tuple[np.ndarray, np.ndarray]:
    """Palm Jacobian (N, 6, n_arm) at q_arm and the bounded twist (N, 6) toward palm_target."""
    T, J = chain.fk_and_jacobian(q_arm)
    twist = bounded_twist(pose_error(mat_to_pose(T), palm_target), config.max_linear, config.max_angular,
                          config.linear_slowdown, config.angular_slowdown)
    return J, twist


def arm_joint_velocity(chain: SerialChain, q_arm: np.ndarray, palm_target: np.ndarray,
                       config: LowLevelConfig) -> np.ndarray:
    """Joint velocity (N, n_arm) that moves the palm along the bounded twist toward palm_target (DLS)."""
    return dls_ik(*palm_jacobian_and_twist(chain, q_arm, palm_target, config), config.damping)


class LowLevelController:
    """Holds the previous arm and hand commands of N worlds; all computation is in pure functions.

    Joint order of every q array: arm joints (chain.joint_names) then hand joints.
    hand_v_max, hand_d: Eq. 4 parameters, scalar, (N,) per world or (N, n_hand); change them per
    world with set_hand_speed (randomisation).
    qp_arm: the QP arm of config.arm_controller "qp" (its obstacles and capsules); default: one with
    joint and velocity limits only, damping config.damping^2. `arm_status` (N,) holds its QPStatus
    codes of the last step (0 = OK; any other code commanded zero arm velocity).
    smoother: Ruckig smoothing of the arm commands (module docstring), stepped every config.dt; None:
    the arm commands go to the servos as integrated.
    tensor_device: None keeps the state in numpy arrays; a torch device ("cpu", "cuda:0") keeps it in
    tensors there, and `step` then takes and returns tensors (module docstring).
    """

    def __init__(self, chain: SerialChain, num_envs: int, n_hand: int, arm_lower, arm_upper, arm_qd_max,
                 hand_v_max, hand_d, config: LowLevelConfig = LowLevelConfig(),
                 qp_arm: "QPArmController | None" = None, smoother: "JointSmoother | None" = None,
                 tensor_device: str | None = None):
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"LowLevelController(num_envs): expected a positive integer, got {num_envs}")
        if int(n_hand) != n_hand or n_hand < 0:
            raise ValueError(f"LowLevelController(n_hand): expected a non-negative integer, got {n_hand}")
        self.chain, self.config = chain, config
        self.num_envs, self.n_arm, self.n_hand = int(num_envs), chain.dof, int(n_hand)
        na = self.n_arm
        self.arm_lower = self._per_joint(arm_lower, na, "arm_lower")
        self.arm_upper = self._per_joint(arm_upper, na, "arm_upper")
        self.arm_qd_max = self._per_joint(arm_qd_max, na, "arm_qd_max")
        if np.any(self.arm_lower > self.arm_upper):
            raise ValueError("LowLevelController: arm_lower > arm_upper for some joint")
        self.hand_v_max = np.array(per_world(hand_v_max, self.num_envs, self.n_hand, "hand_v_max"))
        self.hand_d = np.array(per_world(hand_d, self.num_envs, self.n_hand, "hand_d"))
        self.q_cmd = np.full((self.num_envs, self.nq), np.nan)
        self.qp_arm = self._qp_arm(qp_arm)
        self.arm_status = np.zeros(self.num_envs, dtype=int)
        if smoother is not None and (smoother.num_envs != self.num_envs or smoother.limits.dof != self.n_arm
                                     or not np.isclose(smoother.dt, config.dt)):
            raise ValueError(f"LowLevelController(smoother): built for {smoother.num_envs} worlds, "
                             f"{smoother.limits.dof} joints, dt {smoother.dt} s; the controller has "
                             f"{self.num_envs}, {self.n_arm}, {config.dt} s")
        self.smoother = smoother
        if tensor_device is not None:
            if self.qp_arm is not None or smoother is not None:
                raise ValueError("LowLevelController(tensor_device): the QP arm and the smoother run on the host "
                                 "(numpy); use arm_controller 'dls' without smoothing on a tensor device")
            for name in ("arm_lower", "arm_upper", "arm_qd_max", "hand_v_max", "hand_d", "q_cmd"):
                setattr(self, name, on_device(getattr(self, name), tensor_device))
        self.tensor_device = tensor_device

    def _qp_arm(self, qp_arm: "QPArmController | None") -> "QPArmController | None":
        cfg, horizon = self.config, self.config.dt * self.config.nstep
        if cfg.arm_controller == "dls":
            if qp_arm is not None:
                raise ValueError("LowLevelController(qp_arm): given, but config.arm_controller is 'dls'")
            return None
        if qp_arm is None:
            from bgr.control.qp_arm import QPArmConfig, QPArmController   # optional: osqp, only for the QP arm
            return QPArmController(self.chain, self.num_envs, self.arm_lower, self.arm_upper, self.arm_qd_max,
                                   horizon, config=QPArmConfig(damping=cfg.damping ** 2))
        if qp_arm.num_envs != self.num_envs or not np.isclose(qp_arm.h, horizon):
            raise ValueError(f"LowLevelController(qp_arm): built for {qp_arm.num_envs} worlds and horizon "
                             f"{qp_arm.h} s; the controller has {self.num_envs} worlds, dt * nstep = {horizon} s")
        return qp_arm

    @property
    def nq(self) -> int:
        return self.n_arm + self.n_hand

    @staticmethod
    def _per_joint(x, n: int, name: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.ndim == 0:
            a = np.full(n, float(a))
        if a.shape != (n,):
            raise ValueError(f"LowLevelController({name}): expected a scalar or shape ({n},), got {a.shape}")
        return a

    def _ids(self, env_ids) -> np.ndarray:
        if env_ids is None:
            return np.arange(self.num_envs)
        ids = np.asarray(env_ids)
        ids = np.flatnonzero(ids) if ids.dtype == bool else ids.reshape(-1).astype(int)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            raise ValueError(f"LowLevelController: env_ids must be in [0, {self.num_envs})")
        return ids

    def reset(self, env_ids, q) -> None:
        """Set the previous commands of worlds env_ids (None = all) to q (len(env_ids), nq), e.g. the reset state."""
        ids = self._ids(env_ids)
        q = asarray(q, namespace(q))
        if tuple(q.shape) != (len(ids), self.nq):
            raise ValueError(f"LowLevelController.reset(q): expected shape {(len(ids), self.nq)}, got {tuple(q.shape)}")
        assign(self.q_cmd, ids, q)
        if self.smoother is not None:
            self.smoother.reset(ids, q[:, :self.n_arm])

    def relax_hand(self, env_ids, q_hand) -> None:
        """Restart the hand's command of worlds env_ids (None = all) at the measured positions q_hand (len, n_hand).

        The command of a hand that grips lies past its measured posture by the servo error that makes the grip
        force (up to effort / kp); restarted at the measured posture, the hand lets go of the force at once and
        opens from there, instead of every finger squeezing on until its own lag has unwound.
        """
        ids = self._ids(env_ids)
        q_hand = np.asarray(q_hand, dtype=float)
        if q_hand.shape != (len(ids), self.n_hand):
            raise ValueError(f"LowLevelController.relax_hand(q_hand): expected shape {(len(ids), self.n_hand)}, "
                             f"got {q_hand.shape}")
        self.q_cmd[ids, self.n_arm:] = q_hand

    def set_hand_speed(self, env_ids, v_max, d) -> None:
        """Per-world Eq. 4 parameters for worlds env_ids: scalars, (len,) or (len, n_hand)."""
        ids = self._ids(env_ids)
        assign(self.hand_v_max, ids, per_world(v_max, len(ids), self.n_hand, "set_hand_speed(v_max)"))
        assign(self.hand_d, ids, per_world(d, len(ids), self.n_hand, "set_hand_speed(d)"))

    def step(self, arm_command: ArmCommand, hand_q_tgt, q_arm) -> tuple[np.ndarray, np.ndarray]:
        """Commands for the next nstep physics steps: (q_cmd_seq, qd_cmd_seq), each (N, nstep, nq).

        arm_command: its palm_target (N, 7) is tracked (its engage signal acts on the hand through
        hand_targets); hand_q_tgt (N, n_hand); q_arm (N, n_arm) measured arm joint positions. On a
        tensor device every array is taken there (the palm target too) and the commands are tensors.
        """
        if not isinstance(arm_command, ArmCommand):
            raise TypeError(f"LowLevelController.step(arm_command): expected ArmCommand, "
                            f"got {type(arm_command).__name__}")
        xp, ref = namespace(self.q_cmd), self.q_cmd
        palm_target = asarray(arm_command.palm_target, xp, like=ref)
        if palm_target.shape[0] != self.num_envs:
            raise ValueError(f"LowLevelController.step: ArmCommand has {palm_target.shape[0]} worlds, "
                             f"controller {self.num_envs}")
        if xp.any(xp.isnan(self.q_cmd)):
            raise RuntimeError("LowLevelController.step: reset() every world before the first step")
        N, na, nh, cfg = self.num_envs, self.n_arm, self.n_hand, self.config
        q_arm = asarray(q_arm, xp, like=ref)
        if tuple(q_arm.shape) != (N, na):
            raise ValueError(f"LowLevelController.step(q_arm): expected shape {(N, na)}, got {tuple(q_arm.shape)}")
        hand_q_tgt = asarray(hand_q_tgt, xp, like=ref)
        if tuple(hand_q_tgt.shape) != (N, nh):
            raise ValueError(f"LowLevelController.step(hand_q_tgt): expected shape {(N, nh)}, "
                             f"got {tuple(hand_q_tgt.shape)}")
        arm_prev, hand_prev = self.q_cmd[:, :na], self.q_cmd[:, na:]
        q_lin = q_arm if cfg.error_source == "measured" else arm_prev
        if self.qp_arm is None:
            qd_arm = arm_joint_velocity(self.chain, q_lin, palm_target, cfg)
        else:
            J, twist = palm_jacobian_and_twist(self.chain, q_lin, palm_target, cfg)
            qd_arm, self.arm_status = self.qp_arm.solve(q_lin, J, twist)
        arm_q, arm_qd = arm_command_sequence(arm_prev, qd_arm, cfg.dt, cfg.nstep, self.arm_lower,
                                             self.arm_upper, self.arm_qd_max)
        servo_q, servo_qd = (arm_q, arm_qd) if self.smoother is None else smooth_sequence(self.smoother, arm_q, arm_qd)
        if nh:
            hand_q, hand_qd = integrate_command(hand_prev, hand_q_tgt, self.hand_v_max, self.hand_d,
                                                cfg.dt, cfg.nstep)
        else:
            hand_q = hand_qd = xp.zeros((N, cfg.nstep, 0), dtype=xp.float64, device=self.tensor_device or "cpu")
        self.q_cmd = xp.concat([arm_q[:, -1], hand_q[:, -1]], axis=1)
        return xp.concat([servo_q, hand_q], axis=2), xp.concat([servo_qd, hand_qd], axis=2)


def smooth_sequence(smoother: "JointSmoother", q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smoother's output (N, T, n) positions and velocities, re-targeted at q[:, k] every step, to arrive at rest.

    Not at the command's velocity qd[:, k]: the command's velocity jumps at every policy step (a stop, a
    reversal when the target moves), and a smoother that planned to pass the command at its speed has no
    room left to brake when it does, so it overshoots by v^2 / 2a and lags far behind (14.6 cm of palm on a
    re-targeted reach at 3 rad/s^2). Planning to stop at the latest command keeps every stop reachable:
    the output never passes a command that halts (tests/test_arm_scenes.py).
    """
    out_q, out_qd = np.empty_like(q), np.empty_like(qd)
    for k in range(q.shape[1]):
        out_q[:, k] = smoother.step(q[:, k])
        out_qd[:, k] = smoother.velocity
    return out_q, out_qd

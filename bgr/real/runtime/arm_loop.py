"""The arm process (200 Hz): the arm module (reach, engage, score-driven lift) and DLS IK to arm joint commands.

Per tick: palm pose by FK of the measured arm joints, `TrainingArm.act` with the newest grasp
score, then one IK step integrated from the previous arm command (the low-level controller's
"command" error source), bounded by the joint limits and the controller's joint speed.
"""

from __future__ import annotations

import numpy as np

from bgr.arm.fsm import TrainingArm
from bgr.arm.interface import ArmInput
from bgr.control.ik import arm_command_sequence
from bgr.control.lowlevel import ARM_QD_MAX, LowLevelConfig, arm_joint_velocity
from bgr.geometry import mat_to_pose
from bgr.kinematics import palm_chain
from bgr.real.runtime.config import RuntimeConfig, table_z
from bgr.real.runtime.faults import FaultyWriter
from bgr.real.runtime.clock import lifeline
from bgr.real.runtime.loop import channels, loop_clock, robot_of, run_done, run_paced, write_timing
from bgr.real.runtime.messages import RUNNING, TRIGGER, ArmMsg


def palm_quat_of(robot, task) -> np.ndarray:
    """The palm orientation the arm holds: the task's, or the palm's at home."""
    if task.palm_quat is not None:
        return np.asarray(task.palm_quat, dtype=float)
    return mat_to_pose(palm_chain(robot).fk(robot.arm_home[None]))[0, 3:]


def beyond_limit(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, by: float = 0.5) -> np.ndarray:
    """`q` with the joint nearest to a limit commanded `by` rad past that limit (fault injection)."""
    gap = np.minimum(q - lower, upper - q)
    j = int(np.argmin(gap))
    out = q.copy()
    out[j] = upper[j] + by if upper[j] - q[j] <= q[j] - lower[j] else lower[j] - by
    return out


def main(cfg: RuntimeConfig, ready=None) -> None:
    robot = robot_of(cfg)
    chain = palm_chain(robot)
    arm = TrainingArm(1, cfg.task.arm_config(table_z(), palm_quat_of(robot, cfg.task)))
    ll = LowLevelConfig(dt=cfg.arm_period_s, nstep=1)
    lower, upper = robot.arm.lower, robot.arm.upper
    ch = channels(cfg, ("arm",), robot.arm.dof, robot.hand.group.dof)
    alive = lifeline(cfg.max_run_s)
    clock = loop_clock(cfg, ch["state"], alive)
    out = FaultyWriter(ch["arm"], cfg.fault, clock.now)
    sl = robot.arm_slice
    s = {"episode": -1, "q": None, "seq": 0, "held": None}

    def palm(q: np.ndarray) -> np.ndarray:
        return mat_to_pose(chain.fk(q[sl][None]))

    def body(now: float) -> bool:
        st = ch["state"].read()
        if run_done(st):
            return False
        if st is None or not st.flags & RUNNING:
            return True
        est = st.object_estimate[None]
        if st.episode != s["episode"]:
            arm.set_reach_offset(None, st.reach_offset[None])
            arm.reset(None, ArmInput(palm(st.q), est, np.zeros(1), np.zeros(1)))
            s.update(episode=st.episode, q=st.q[sl].copy(), held=None)
        hand = ch["hand"].read()
        score = hand.score if hand is not None and hand.episode == st.episode else 0.0
        cmd = arm.act(ArmInput(palm(st.q), est, np.array([score]), np.array([now - st.episode_t0])))
        qd = arm_joint_velocity(chain, s["q"][None], cmd.palm_target, ll)
        q_seq, qd_seq = arm_command_sequence(s["q"][None], qd, ll.dt, 1, lower, upper, ARM_QD_MAX)
        s["q"], v = q_seq[0, -1].copy(), qd_seq[0, -1].copy()
        armed = bool(st.flags & TRIGGER)
        out.armed = armed
        q_out = s["q"]
        if armed and cfg.fault.kind == "nan_target":
            q_out = np.full_like(q_out, np.nan)
        elif armed and cfg.fault.kind == "beyond_limit":
            s["held"] = beyond_limit(s["q"], lower, upper) if s["held"] is None else s["held"]
            q_out, v = s["held"], np.zeros_like(v)
        s["seq"] += 1
        out.write(ArmMsg(s["seq"], clock.now(), st.episode, st.seq, st.stamp, q_out, v,
                         cmd.palm_target[0], int(cmd.engage[0]), int(arm.phase[0])))
        return True

    monitor = run_paced("arm", cfg.arm_period_s, body, clock, alive, ready)
    write_timing(cfg, monitor)
    for c in ch.values():
        c.close()

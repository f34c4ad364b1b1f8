"""The hand process (11.9 Hz): joint history -> blind student -> Eq. 1 targets and grasp score.

It runs the reflex through `bgr.hand.HandModule` and `bgr.hand.student.StudentNet`, the code the
training env and the evaluation use; it imports neither TorchRL nor a simulator.
"""

from __future__ import annotations

import sys
import numpy as np
import torch

from bgr.control.synergy import synergy_from_state
from bgr.hand.module import HandModule
from bgr.hand.student import student_net
from bgr.learn.checkpoint import load_checkpoint
from bgr.real.runtime.config import RuntimeConfig
from bgr.real.runtime.faults import FaultyWriter
from bgr.real.runtime.clock import lifeline
from bgr.real.runtime.loop import channels, loop_clock, robot_of, run_done, run_paced, write_timing
from bgr.real.runtime.messages import RUNNING, TRIGGER, HandMsg


def load_student(path: str, robot):
    """(net, HandModule) of a student checkpoint: its observation mode, beta and synergy prior."""
    payload = load_checkpoint(path, kind="student", robot=robot)
    net, mode = student_net(payload)
    hand = HandModule.for_robot(robot, 1, synergy=synergy_from_state(payload.get("synergy")),
                                beta=float(payload.get("beta", 0.5)), student_obs=mode)
    return net, hand


def main(cfg: RuntimeConfig, ready=None) -> None:
    torch.set_num_threads(1)
    robot = robot_of(cfg)
    net, hand = load_student(cfg.checkpoint, robot)
    ch = channels(cfg, ("hand",), robot.arm.dof, robot.hand.group.dof)
    alive = lifeline(cfg.max_run_s)
    clock = loop_clock(cfg, ch["state"], alive)
    out = FaultyWriter(ch["hand"], cfg.fault, clock.now)
    sl = robot.hand_slice
    s = {"episode": -1, "q_tgt": None, "seq": 0, "last_state": 0}

    def body(now: float) -> bool:
        st = ch["state"].read()
        if run_done(st):
            return False
        if st is None or not st.flags & RUNNING or st.seq == s["last_state"]:
            return True
        s["last_state"] = st.seq
        q, q_cmd = st.q[sl][None], st.q_cmd[sl][None]
        if st.episode != s["episode"]:
            hand.reset(np.array([0]), q, q_cmd)
            s["episode"] = st.episode
        else:
            hand.record(q, q_cmd, s["q_tgt"])
        with torch.no_grad():
            action = net(torch.as_tensor(hand.observation(), dtype=torch.float32)).numpy().astype(np.float64)
        raw, score = hand.split(action)
        arm = ch["arm"].read()
        engage = np.array([bool(arm is not None and arm.episode == st.episode and arm.engage)])
        q_tgt = hand.targets(raw, engage)
        s["q_tgt"] = q_tgt
        armed = bool(st.flags & TRIGGER)
        out.armed = armed
        sent = q_tgt[0]
        if armed and cfg.fault.kind == "nan_target":
            sent = np.full_like(sent, np.nan)
        s["seq"] += 1
        out.write(HandMsg(s["seq"], clock.now(), st.episode, st.seq, st.stamp, sent, float(score[0])))
        return True

    monitor = run_paced("hand", cfg.hand_period_s, body, clock, alive, ready)
    write_timing(cfg, monitor, {"torchrl_imported": "torchrl" in sys.modules, "mujoco_imported": "mujoco" in sys.modules})
    for c in ch.values():
        c.close()

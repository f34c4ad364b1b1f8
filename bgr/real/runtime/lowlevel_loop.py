"""The low-level process (the driver loop): commands in, Eq. 4 for the hand, the safety layer, the driver.

Every period: the newest arm command (extrapolated along its velocity for at most one arm period)
and hand targets (integrated through the Eq. 4 velocity field from the last safe hand command) go
through `SafeRobot` (the safety layer before the driver); the joint reading the command was made
from is published with it. It owns the run: the start-up move to home, then the planned
episodes (with the sim driver: object placed, robot reset, each episode judged by the evaluation's
rule on the ground-truth object pose), then the run's records.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from bgr.control.velocity_field import integrate_command
from bgr.real.driver import JointCommand
from bgr.real.runtime.clock import WallClock, lifeline
from bgr.real.runtime.config import RuntimeConfig, table_z
from bgr.real.runtime.faults import FaultyDriver
from bgr.real.runtime.loop import channels, robot_of, run_paced, write_timing
from bgr.real.runtime.messages import DONE, LATCHED, RUNNING, SHUTDOWN, STOP, STOP_CAUSES, TRIGGER, StateMsg
from bgr.real.runtime.startup import StartupError, home_move
from bgr.real.safety import GroupCommand, Intervention, InterventionLog, SafetyConfig, SafetyLayer, SafeRobot, stop_duration
from bgr.scene import SceneSpec
from bgr.tasks.grasp_lift.evaluation import EpisodeTracker
from bgr.objects.library import materialize, object_set
from bgr.real.sim import SimConfig, SimDriver


def build_driver(cfg: RuntimeConfig, robot):
    """The sim driver (lock-step: this loop steps it) or the real robot (Flexiv arm + Dynamixel hand)."""
    if cfg.driver == "sim":

        scene = SceneSpec(robot=robot, objects=materialize(tuple(object_set(cfg.objects))))
        return SimDriver(scene, SimConfig(cfg.backend, cfg.lowlevel_period_s, realtime=False,
                                          clock="sim" if cfg.clock == "robot" else "wall"))
    from bgr.real.composite import CompositeDriver   # optional: the real-robot drivers (dynamixel-sdk, flexivrdk)
    from bgr.real.dynamixel.driver import DynamixelConfig, DynamixelHand   # optional: the real-robot drivers (dynamixel-sdk, flexivrdk)
    from bgr.real.flexiv import FlexivArm, FlexivConfig   # optional: the real-robot drivers (dynamixel-sdk, flexivrdk)

    r = cfg.real
    return CompositeDriver([FlexivArm(FlexivConfig(r.flexiv_serial, realtime=r.flexiv_realtime), robot.arm.joints),
                            DynamixelHand(DynamixelConfig(r.dynamixel_port), robot.hand.group.joints)])


class LowLevel:
    """The loop's state: driver behind the safety layer, channels, the episode being run, the record.

    `clock` is what everything is stamped and judged on (safety layer, episodes, events, latencies):
    the driver's clock (sim time with the sim driver) with cfg.clock "robot", else CLOCK_MONOTONIC.
    """

    LATENCY_RING = 4096       # wall time of the last published states, by seq (wall-clock latencies)

    def __init__(self, cfg: RuntimeConfig):
        self.cfg = cfg
        self.robot = robot = robot_of(cfg)
        self.sim = build_driver(cfg, robot)
        self.clock = clock = self.sim.now if cfg.clock == "robot" else time.monotonic
        self.driver = FaultyDriver(self.sim, robot.hand.group.joints[5]) if cfg.fault.kind == "driver_fault" else self.sim
        out = Path(cfg.out)
        out.mkdir(parents=True, exist_ok=True)
        self.log = InterventionLog(out / "interventions.jsonl")
        self.layer = SafetyLayer(robot, SafetyConfig(period_s=cfg.lowlevel_period_s), self.log)
        self.io = SafeRobot(self.driver, self.layer, clock)
        self.ch = channels(cfg, ("state",), robot.arm.dof, robot.hand.group.dof)
        self.events: list[dict] = []
        self.rows: list[np.ndarray] = []
        self.latency = {"arm": [], "hand": [], "arm_wall": [], "hand_wall": []}
        self.published_wall = np.full(self.LATENCY_RING, np.nan)
        self.outcomes: list[dict] = []
        self.seq = 0
        self.ep_i, self.ep, self.t0, self.t_ep = -1, -1, 0.0, 0.0
        self.tracker = EpisodeTracker(1, cfg.protocol, cfg.lowlevel_period_s)
        self.last_seq = {"arm": 0, "hand": 0, "control": 0}
        self.lost = {"arm": 0, "hand": 0}
        self.trigger_at = self.latched_at = self.end_at = None
        self.table_z = table_z()

    # ---------------------------------------------------------------- events
    def event(self, now: float, name: str, **detail) -> None:
        self.events.append({"stamp": now, "event": name, **detail})

    def start(self) -> None:
        if self.cfg.sim_start_q is not None and self.cfg.driver == "sim":
            self.sim.reset(np.asarray(self.cfg.sim_start_q, dtype=float))
        state = self.io.start()
        now = self.clock()
        self.traj = home_move(self.robot, state.position, self.cfg.startup, self.cfg.lowlevel_period_s)
        self.k = 0
        self.mode = "startup"
        self.event(now, "startup", duration_s=self.traj.duration, start=state.position.tolist())

    # ------------------------------------------------------------------ tick
    def tick(self, now: float) -> bool:
        if not self._control(now):
            return False
        if self.mode == "startup":
            self._startup(now)
        else:
            self._episode(now)
        if self.layer.latched is not None and self.latched_at is None:      # the run ends after the stop
            self.latched_at = now
            end = now + max(self.cfg.fault.run_after_s, stop_duration(self.layer._arm_velocity,
                                                                      self.layer.arm_deceleration))
            self.end_at = end if self.end_at is None else max(self.end_at, end)
            self.event(now, "latched", cause=self.layer.latched)
        return self.mode != "done" and (self.end_at is None or now < self.end_at)

    def _control(self, now: float) -> bool:
        msg = self.ch["control"].read()
        if msg is None or msg.seq == self.last_seq["control"]:
            return True
        self.last_seq["control"] = msg.seq
        if msg.command == STOP:
            cause = STOP_CAUSES.get(msg.code, "supervisor_stop")
            self.event(now, "control_stop", cause=cause, sent=msg.stamp)
            self.layer.estop(now, cause, f"supervisor at {msg.stamp:.6f}")
        return msg.command != SHUTDOWN

    def _step(self, now: float, arm: GroupCommand | None, hand: GroupCommand | None, flags: int,
              score: float = np.nan, engage: int = 0, phase: int = 0) -> None:
        state = self.io.step(arm, hand)
        if self.cfg.driver == "sim":
            self.sim.step()
        cmd = self.io.command.position
        flags |= LATCHED if self.layer.latched else 0
        flags |= TRIGGER if self.trigger_at is not None else 0
        e = self.cfg.episodes[self.ep_i] if self.ep_i >= 0 else None
        self.seq += 1
        self.published_wall[self.seq % self.LATENCY_RING] = time.monotonic()
        self.ch["state"].write(StateMsg(self.seq, state.stamp, self.ep, state.position, state.velocity, cmd,
                                        np.asarray(e.estimate if e else np.zeros(3)),
                                        np.asarray(e.reach_offset if e else np.zeros(3)), self.t0, flags))
        obj = self.sim.object_pose()[:3] if self.cfg.driver == "sim" else np.full(3, np.nan)
        self.rows.append(np.concatenate([[now, self.ep, self.t_ep, score, engage, phase, flags,
                                          arm is not None, hand is not None], obj, state.position, cmd]))

    def _startup(self, now: float) -> None:
        K, k = len(self.traj.time), self.k
        i = min(k, K - 1)
        q, v = self.traj.position[i], self.traj.velocity[i]
        r = self.robot
        self._step(now, GroupCommand(q[r.arm_slice], now, v[r.arm_slice]), GroupCommand(q[r.hand_slice], now), 0)
        self.k += 1
        settle = int(round(self.cfg.startup.settle_s / self.cfg.lowlevel_period_s))
        if k >= K - 1:
            err = float(np.max(np.abs(self.io.state.position - r.home)))
            if err <= self.cfg.startup.tolerance_rad:
                self.event(now, "startup_done", error_rad=err, periods=k + 1)
                self._next_episode(now)
            elif k >= K - 1 + settle:
                self.event(now, "startup_failed", error_rad=err)
                raise StartupError(f"start-up: {err:.3f} rad from home {self.cfg.startup.settle_s} s after the move")

    def _next_episode(self, now: float) -> None:
        self.ep_i += 1
        if self.ep_i >= len(self.cfg.episodes):
            self.mode = "done"
            return
        e = self.cfg.episodes[self.ep_i]
        r = self.robot
        if self.cfg.driver == "sim":
            self.sim.set_object(e.object_index, e.object_scale, e.mass, e.friction)
            self.sim.reset(r.home, np.asarray(e.pose))
            self.layer.reset(r.home, now)
            self.io.command = JointCommand(r.home.copy(), np.zeros(len(r.home)))
        self.ep, self.t0, self.t_ep = e.episode, now, 0.0
        self.tracker.reset(np.array([0]))
        self.mode = "episode"
        self.event(now, "episode_start", episode=e.episode, object=e.object_name)

    def _episode(self, now: float) -> None:
        cfg, r = self.cfg, self.robot
        arm_msg, hand_msg = self.ch["arm"].read(), self.ch["hand"].read()
        arm = hand = None
        engage = phase = 0
        score = np.nan
        if arm_msg is not None and arm_msg.episode == self.ep:
            self._latency("arm", arm_msg, now)
            ahead = min(max(now - arm_msg.stamp, 0.0), cfg.arm_period_s)
            arm = GroupCommand(arm_msg.q + arm_msg.qd * ahead, arm_msg.stamp, arm_msg.qd)
            engage, phase = arm_msg.engage, arm_msg.phase
        if hand_msg is not None and hand_msg.episode == self.ep:
            self._latency("hand", hand_msg, now)
            prev = self.io.command.position[r.hand_slice]
            hq, _ = integrate_command(prev[None], hand_msg.q_tgt[None], r.hand.v_max, r.hand.slow_down_distance,
                                      cfg.lowlevel_period_s, 1)
            hand, score = GroupCommand(hq[0, -1], hand_msg.stamp), hand_msg.score
        self._step(now, arm, hand, RUNNING, score, engage, phase)
        self.t_ep += cfg.lowlevel_period_s
        if cfg.driver != "sim":
            return
        self._judge(now, phase)

    def _latency(self, topic: str, msg, now: float) -> None:
        """Per new message: its reading-to-command latency; a gap in its sequence numbers is logged as loss."""
        last = self.last_seq[topic]
        if msg.seq == last:
            return
        if last and msg.seq > last + 1:
            if not self.lost[topic]:
                self.log.record(Intervention(now, "message_loss", topic, "count", values=(msg.seq - last - 1,),
                                             detail=f"{topic} seq {last} -> {msg.seq}"))
            self.lost[topic] += msg.seq - last - 1
        self.last_seq[topic] = msg.seq
        self.latency[topic].append(now - msg.source_stamp)
        if self.seq - msg.source_seq < self.LATENCY_RING:
            self.latency[f"{topic}_wall"].append(time.monotonic() - self.published_wall[msg.source_seq % self.LATENCY_RING])

    def _judge(self, now: float, phase: int) -> None:
        cfg, e = self.cfg, self.cfg.episodes[self.ep_i]
        obj = self.sim.object_pose()[:3]
        fault = bool(self.sim.faults())
        fell = obj[2] < self.table_z + cfg.task.fall_height
        self.tracker.update(self.t_ep, obj[None], np.asarray(e.goal)[None], np.array([e.z_rest]),
                            np.array([phase == 1]), np.array([fault]), np.array([fell]))
        held_s = self.t_ep - self.tracker.hold_start[0]
        if cfg.fault.kind != "none" and self.trigger_at is None and held_s >= cfg.fault.after_hold_s:
            self.trigger_at, self.end_at = now, now + cfg.fault.run_after_s
            if isinstance(self.driver, FaultyDriver):
                self.driver.armed = True
            self.event(now, "fault_injected", kind=cfg.fault.kind, delay_s=cfg.fault.delay_s, loss=cfg.fault.loss)
        faulted_run = cfg.fault.kind != "none" or self.latched_at is not None
        decided = (self.tracker.finished[0] and not faulted_run) or self.t_ep >= cfg.protocol.window_s - 1e-9
        if decided:
            self._finish_episode(now)
            self._next_episode(now)

    def _finish_episode(self, now: float, interrupted: str = "") -> None:
        e = self.cfg.episodes[self.ep_i]
        o = self.tracker.outcome(0, e.object_name, episode=e.episode).__dict__
        o.update(regrasps=max(o["attempts"] - 1, 0), steps=int(round(self.t_ep / self.cfg.lowlevel_period_s)))
        if o["physics_fault"]:
            o["fault_reason"] = self.sim.backend.fault_reason(0)
        if interrupted:
            o["interrupted"] = interrupted
        if not np.isfinite(o["time_to_hold_s"]):
            o["time_to_hold_s"] = None
        self.outcomes.append(o)
        self.event(now, "episode_end", episode=e.episode, success=o["success"])

    # ---------------------------------------------------------------- finish
    def finish(self) -> None:
        now = self.clock()
        if self.mode == "episode" and self.cfg.driver == "sim" and self.ep_i < len(self.cfg.episodes):
            self._finish_episode(now, interrupted=self.layer.latched or self.cfg.fault.kind)
        for _ in range(3):
            self.seq += 1
            self.ch["state"].write(StateMsg(self.seq, now, self.ep, self.io.state.position, self.io.state.velocity,
                                            self.io.command.position, np.zeros(3), np.zeros(3), self.t0, DONE))
        out = Path(self.cfg.out)
        rows = np.array(self.rows) if self.rows else np.zeros((0, 12 + 2 * len(self.robot.home)))
        np.savez_compressed(out / "record.npz", rows=rows, joint_names=np.array(self.robot.joint_names),
                            **{f"{k}_latency": np.array(v) for k, v in self.latency.items()})
        self.event(now, "messages_lost", **self.lost)
        (out / "outcomes.json").write_text(json.dumps(self.outcomes, indent=1))
        with open(out / "events.jsonl", "w") as f:
            for ev in self.events:
                f.write(json.dumps(ev) + "\n")
        self.log.close()


RECORD_COLUMNS = ("stamp", "episode", "t_episode", "score", "engage", "phase", "flags", "arm_valid", "hand_valid",
                  "object_x", "object_y", "object_z")


def main(cfg: RuntimeConfig, ready=None) -> None:
    ll = LowLevel(cfg)
    try:
        ll.start()
        monitor = run_paced("lowlevel", cfg.lowlevel_period_s, ll.tick, WallClock(), lifeline(cfg.max_run_s), ready,
                            stamp=ll.clock)      # paced to wall time, stamped on the robot's clock
        write_timing(cfg, monitor)
    except StartupError as err:
        ll.event(ll.clock(), "error", detail=str(err))
        raise
    finally:
        ll.finish()
        for c in ll.ch.values():
            c.close()
        ll.sim.close()

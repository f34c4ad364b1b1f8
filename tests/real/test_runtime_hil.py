"""Hardware in the loop with the sim driver: the three loops as processes, one episode, then each fault.

Every figure comes from the run's records (stamps of the machine's monotonic clock, written by the
processes), never from sleeping in the test. Each run ends by itself and the supervisor joins,
terminates or kills what is left.
"""

import json
import os

import numpy as np
import pytest

from bgr.real.deploy import DeployConfig, deploy
from bgr.real.faultcheck import fault_figures
from bgr.real.replay import replay
from bgr.real.runtime.faults import FaultPlan
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift.evaluation import EvalProtocol

EVAL_KEYS = ("episodes", "objects_grasped", "per_attempt_success", "time_to_hold_s", "physics_faults", "backend",
             "policy", "robot", "objects", "seed", "checkpoint_sha256", "bgr_version")
ROBOT = load_robot("default")
LOWER, UPPER = ROBOT.arm.lower, ROBOT.arm.upper
MIN_LIFT = EvalProtocol().min_lift
SLACK = 0.5          # s: scheduling on a loaded 2-core machine (load ~10), on top of each rule's own time


def test_one_episode_three_processes_records_and_replay(tmp_path):
    s = deploy(DeployConfig(episodes=1, out=str(tmp_path / "run"), max_run_s=120.0))
    assert set(EVAL_KEYS) <= set(s)
    assert s["supervisor"]["exitcodes"] == {"hand": 0, "arm": 0, "lowlevel": 0}
    assert s["episodes"] == 1 and s["objects_grasped"] == 1.0           # cube_5, grasped by `bgr eval` too
    hand = s["timing"]["hand"]
    assert hand["torchrl_imported"] is False and hand["mujoco_imported"] is False
    for loop in ("hand", "arm", "lowlevel"):
        assert s["timing"][loop]["ticks"] > 0
    saved = json.loads((tmp_path / "run" / "results.json").read_text())
    assert saved["checkpoint_sha256"] == s["checkpoint_sha256"]
    paths = replay(tmp_path / "run")
    assert [p.name for p in paths] == ["signals.png", "joints.png", "timing.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


FAULTS = {
    "kill_hand": (FaultPlan("kill_hand"), SLACK),
    "kill_arm": (FaultPlan("kill_arm"), SLACK),
    "delay_50ms": (FaultPlan("delay", delay_s=0.05), 0.025 + 0.05 + SLACK),
    "delay_500ms": (FaultPlan("delay", delay_s=0.5), 0.025 + SLACK),
    "loss_10pct": (FaultPlan("loss", loss=0.1), 1.0),
    "loss_100pct": (FaultPlan("loss", loss=1.0), 0.025 + SLACK),
    "nan_target": (FaultPlan("nan_target"), 0.084 + SLACK),
    "beyond_limit": (FaultPlan("beyond_limit", run_after_s=4.0), SLACK),   # ~1 rad to the nearest limit
    "driver_fault": (FaultPlan("driver_fault"), SLACK),
}
# Total loss and a 0.5 s delay also outlast the watchdog's timeout: a latched stop.
LATCH = {"kill_hand": "hand_process_exit", "kill_arm": "arm_process_exit", "delay_500ms": "watchdog_timeout",
         "loss_100pct": "watchdog_timeout", "driver_fault": "driver_fault"}
CAUSE = {"loss_100pct": "stale_command"}


# beyond_limit: the command is refused, so the arm stops like a stale one: at rest within the longest stop
# ramp (ARM_QD_MAX / max_acceleration = 1.5 / 3 = 0.5 s) after the reaction, plus SLACK.
REST_BOUND = {"beyond_limit": SLACK + 0.5 + SLACK}


# Ten seconds a fault (three processes, one held episode): the full suite runs all nine, the fast tier
# (-m "not slow") the NaN target, which crosses the whole stack (both producers, the layer, the log).
@pytest.mark.parametrize("name", [n if n == "nan_target" else pytest.param(n, marks=pytest.mark.slow) for n in FAULTS])
def test_fault_mid_grasp(name, tmp_path):
    plan, bound = FAULTS[name]
    run = tmp_path / name
    deploy(DeployConfig(episodes=1, out=str(run), fault=plan, max_run_s=120.0))
    f = fault_figures(run, LOWER, UPPER, cause=CAUSE.get(name))
    if os.environ.get("BGR_FAULT_FIGURES"):
        with open(os.environ["BGR_FAULT_FIGURES"], "a") as out:
            out.write(json.dumps({"name": name, **f.__dict__}) + "\n")
    assert 0.0 <= f.reaction_s <= bound, f          # the log names the cause, in time
    assert f.latched == LATCH.get(name), f
    assert np.isfinite(f.arm_rest_s), f              # the arm ends at rest ...
    assert f.arm_within_limits, f                    # ... within its joint limits
    assert f.object_lift_m > MIN_LIFT, f             # and the object is still held
    if name in REST_BOUND:
        assert f.arm_rest_s <= REST_BOUND[name], f
    if name == "beyond_limit":                       # refused (not clipped), naming the joint and its limit
        ivs = [json.loads(x) for x in (run / "interventions.jsonl").read_text().splitlines()]
        refused = [iv for iv in ivs if iv["cause"] == "position_limit" and iv["action"] == "refuse"]
        assert refused and refused[0]["group"] == "arm", refused
        j = ROBOT.arm.joints.index(refused[0]["joints"][0])
        assert abs(refused[0]["values"][0] - refused[0]["limits"][0]) == pytest.approx(0.5, abs=1e-6)
        assert refused[0]["limits"][0] in (LOWER[j], UPPER[j])

"""Shipped robot YAMLs (robots/*.yaml): each loads, passes `robots check` without warnings on every
installed engine, and its home puts the palm at its workspace's palm pose within 1 mm / 1 deg (an
independent forward kinematics: MuJoCo's, of the composed URDF). Skipped only where the package that
holds its URDF is absent."""
from __future__ import annotations

import importlib.metadata
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from bgr.robot.check import check_robot
from bgr.robot.home import pose_errors, task_palm_pose
from bgr.robot.loader import load_robot
from bgr.robot.spec import RobotSpecError

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
SHIPPED = {"panda_bgrhand": "pybullet_data", "iiwa_bgrhand": "pybullet_data", "xarm6_bgrhand": "pybullet_data",
           "ur5_bgrhand": "example-robot-data", "ur10_bgrhand": "example-robot-data", "default_side": None,
           "default_tilted": None, "default_hanging": None}


def _installed(package: str | None) -> bool:
    if package is None or importlib.util.find_spec(package.replace("-", "_")) is not None:
        return True
    try:
        importlib.metadata.distribution(package)
        return True
    except importlib.metadata.PackageNotFoundError:
        return False


def _mujoco_palm(spec) -> np.ndarray:
    """World pose of the palm at home from MuJoCo's own kinematics of the composed URDF (one body per link)."""
    from bgr.geometry import quat_to_mat           # optional: only here
    from test_porting import mujoco_at            # the tests folder is on sys.path (rootdir-relative imports)
    _, m, d = mujoco_at(spec, spec.home)
    body = m.body(spec.hand.palm.link).id
    B, P, M = np.eye(4), np.eye(4), np.eye(4)
    B[:3, :3], B[:3, 3] = d.xmat[body].reshape(3, 3), d.xpos[body]
    P[:3, :3], P[:3, 3] = quat_to_mat(np.array(spec.hand.palm.quat)), spec.hand.palm.pos
    M[:3, :3], M[:3, 3] = quat_to_mat(np.array(spec.mount_quat)), spec.mount_pos
    return M @ B @ P


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_robot_checks_clean_and_homes_on_its_workspace(name):
    if not _installed(SHIPPED[name]):
        pytest.skip(f"{SHIPPED[name]} (holding its URDF) is not installed")
    spec = load_robot(ROBOTS / f"{name}.yaml")
    report = check_robot(spec, None)
    assert report.warnings == [], report.warnings
    pos, ang = pose_errors(_mujoco_palm(spec), task_palm_pose(spec))
    assert pos < 1e-3 and np.degrees(ang) < 1.0, (pos, np.degrees(ang))


def test_mounting_variants_state_their_workspace():
    side = load_robot(ROBOTS / "default_side.yaml").workspace
    assert side.spawn_x == (0.43, 0.67) and side.spawn_y == (-0.15, 0.0)
    assert load_robot("default").workspace is None


def test_workspace_errors_name_the_field(tmp_path):
    src = (ROBOTS / "default_side.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(src.replace("spawn_y: [-0.15, 0.0]", "spawn_y: [0.1, -0.1]").replace("name: bgr-default-side",
                                                                                        "name: bad"))
    with pytest.raises(RobotSpecError, match=r"workspace.spawn_y.*min < max"):
        load_robot(bad)


def test_missing_data_package_is_named(tmp_path):
    src = (ROBOTS / "ur5_bgrhand.yaml").read_text().replace("python://example-robot-data/", "python://no-such-robot-data/")
    f = tmp_path / "ur5.yaml"
    f.write_text(src)
    with pytest.raises(RobotSpecError, match=r"'no-such-robot-data' is not installed"):
        load_robot(f)


def test_distill_rollouts_spawn_in_the_robot_workspace():
    from bgr.learn.distill import StudentRunConfig, distill_task
    from bgr.learn.policies import load_teacher, shipped_policy_path

    path = ROBOTS / "default_side.yaml"
    robot = load_robot(path)
    teacher = load_teacher(shipped_policy_path("teacher", robot), robot)
    task = distill_task(StudentRunConfig(teacher="t.pt", robot=str(path)), robot, teacher)
    assert (task.spawn_x, task.spawn_y) == ((0.43, 0.67), (-0.15, 0.0))       # the YAML's workspace box
    assert task.beta == teacher.beta                                          # the teacher's action space
    spawned = distill_task(StudentRunConfig(teacher="t.pt", robot=str(path), spawn="0.5,0.6,-0.1,0.1"), robot, teacher)
    assert (spawned.spawn_x, spawned.spawn_y) == ((0.5, 0.6), (-0.1, 0.1))    # --spawn over it

"""Hand policies are keyed to the hand: the same hand on another arm setup loads them, another hand is refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from bgr.learn.checkpoint import CheckpointError, hand_fingerprint, load_checkpoint, robot_fingerprint
from bgr.learn.policies import resolve_policy, shipped_policy_path
from bgr.robot.loader import expanded_document, load_robot

DEFAULT_YAML = Path(load_robot("default").source)


def _variant(tmp_path: Path, name: str, edit) -> Path:
    """A copy of the default robot YAML (its URDF and synergy by absolute path) changed by `edit(doc)`."""
    doc = expanded_document(DEFAULT_YAML)         # parts expanded, file paths absolute
    doc["name"] = name
    edit(doc)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _other_arm_setup(doc):
    doc["mount"] = {"pos": [0.02, -0.03, 0.0], "rpy": [0.0, 0.0, 0.1]}     # moved and turned on the table
    doc["arm"]["kd"] = [70.0, 60.0, 45.0, 45.0, 10.0, 10.0, 6.0]


def test_the_shipped_student_runs_on_another_arm_setup_with_the_same_hand(tmp_path):
    robot = load_robot(_variant(tmp_path, "moved-arm", _other_arm_setup))
    default = load_robot("default")
    assert robot_fingerprint(robot) != robot_fingerprint(default)
    assert hand_fingerprint(robot) == hand_fingerprint(default)
    # The shipped student predates hand fingerprints: it names the packaged robot it was made on.
    path = shipped_policy_path("student", robot)
    assert path == shipped_policy_path("student", default)
    policy = resolve_policy("student", robot)
    assert policy.obs_dim == 200
    load_checkpoint(path, kind="student", robot=robot)


@pytest.mark.parametrize("edit, what", [
    (lambda d: d.setdefault("limits", {}).update(finger_r_joint6=[0.0, 1.8]), "other joint limits"),
    (lambda d: d["hand"]["contact_links"].pop("finger_r_link20"), "other contact links"),
    (lambda d: d["hand"].update(kp=4.0), "other servo gains"),
])
def test_another_hand_is_refused(tmp_path, edit, what):
    robot = load_robot(_variant(tmp_path, "other-hand", edit))
    assert hand_fingerprint(robot) != hand_fingerprint(load_robot("default")), what
    with pytest.raises(CheckpointError, match="not for the hand of 'other-hand'"):
        load_checkpoint(shipped_policy_path("student", load_robot("default")), kind="student", robot=robot)
    with pytest.raises(FileNotFoundError, match="no shipped student policy for the hand"):
        resolve_policy("student", robot)


def test_a_hand_with_other_link_names_is_refused(tmp_path):
    """The same hand URDF with its little-finger tip link renamed: same joints and limits, other links."""
    default = load_robot("default")
    urdf = tmp_path / "renamed_hand.urdf"
    urdf.write_text(Path(default.description[1].file).read_text().replace('"finger_r_link20"', '"little_tip"'))

    def rename(d):
        d["description"][1]["file"] = str(urdf)
        d["hand"]["contact_links"] = {("little_tip" if k == "finger_r_link20" else k): w
                                      for k, w in d["hand"]["contact_links"].items()}

    robot = load_robot(_variant(tmp_path, "renamed-hand", rename))
    assert robot.hand.group.joints == default.hand.group.joints
    assert "little_tip" in robot.hand.contact_links and "finger_r_link20" not in robot.hand.contact_links
    assert hand_fingerprint(robot) != hand_fingerprint(default)
    with pytest.raises(CheckpointError, match="not for the hand of 'renamed-hand'"):
        load_checkpoint(shipped_policy_path("student", default), kind="student", robot=robot)


def test_run_checkpoints_stay_keyed_to_the_whole_robot(tmp_path):
    from bgr.learn.checkpoint import save_checkpoint

    default = load_robot("default")
    path = save_checkpoint(tmp_path / "checkpoint.pt", {"x": 1}, kind="teacher-run", robot=default)
    moved = load_robot(_variant(tmp_path, "moved-arm", _other_arm_setup))
    with pytest.raises(CheckpointError, match="made for robot 'bgr-default'"):
        load_checkpoint(path, kind="teacher-run", robot=moved)
    # A policy saved now carries the hand fingerprint and loads on the moved arm.
    policy = save_checkpoint(tmp_path / "policy.pt", {"x": 1}, kind="student", robot=default)
    assert load_checkpoint(policy, kind="student", robot=moved)["x"] == 1

"""Robot YAML loading: typed values and strict errors that name the file and the field."""

from __future__ import annotations

import copy
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from bgr.robot.loader import expanded_document, load_robot, packaged_robots, resolve_robot
from bgr.robot.spec import RobotSpec, RobotSpecError
from bgr.robot.urdf import composed_urdf
from bgr.robots import procedural

ROBOTS = Path(procedural.__file__).resolve().parent
DEFAULT_YAML = ROBOTS / "default.yaml"
ASSETS = Path(__file__).resolve().parents[2] / "shared" / "assets"
BASE = expanded_document(DEFAULT_YAML)      # parts expanded, paths absolute: copies load from tmp


def write(tmp_path: Path, doc: dict, name: str = "robot.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def edited(**changes) -> dict:
    """A copy of default.yaml with dotted-path changes; value None deletes the key."""
    doc = copy.deepcopy(BASE)
    for dotted, value in changes.items():
        keys = dotted.split("__")
        node = doc
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        last = keys[-1]
        if value is None:
            del node[last]
        elif isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return doc


def expect_error(path: Path, field: str, *words: str, **kwargs) -> str:
    with pytest.raises(RobotSpecError) as info:
        load_robot(path, **kwargs)
    msg = str(info.value)
    assert msg.startswith(f"{path}: field '{field}': "), msg
    for w in words:
        assert w in msg, msg
    return msg


# ----------------------------------------------------------------------------- valid input


def test_default_spec_types_and_values():
    spec = load_robot("default")
    assert isinstance(spec, RobotSpec) and spec.source == DEFAULT_YAML
    assert spec.nq == 27 and spec.arm.dof == 7 and spec.hand.group.dof == 20
    assert spec.joint_names[:7] == tuple(f"joint{i}" for i in range(1, 8))
    assert spec.joint_names[7:] == tuple(f"finger_r_joint{i}" for i in range(1, 21))
    np.testing.assert_array_equal(spec.hand.group.kp, np.full(20, 3.0))               # scalar broadcast
    np.testing.assert_array_equal(spec.arm.kp, [600, 600, 400, 400, 150, 150, 100])   # list
    np.testing.assert_array_equal(spec.arm.effort, [123, 123, 64, 64, 39, 39, 39])    # URDF default
    assert spec.hand.pregrasp[0] == 0.3 and spec.hand.pregrasp[16] == 0.3             # mapping by name
    assert spec.home.shape == (27,) and spec.stacked("kd").shape == (27,)
    assert spec.hand.contact_links[0] == "hx5_d20_right_base"
    assert spec.hand.contact_weights.shape == (21,)
    assert spec.description[0].file == procedural.ARM_OUTPUT and spec.description[0].parent_link is None
    assert spec.description[1].file == procedural.HAND_OUTPUT and spec.description[1].parent_link == "flange"
    with pytest.raises(ValueError):
        spec.arm.kp[0] = 1.0                                   # the spec is immutable


def test_packaged_names_resolve():
    assert {"default", "rizon4_hx5"} <= set(packaged_robots())
    assert resolve_robot("default") == DEFAULT_YAML
    with pytest.raises(RobotSpecError, match=r"no packaged robot.*packaged: .*default"):
        load_robot("no_such_robot")
    with pytest.raises(RobotSpecError, match="robot YAML file not found"):
        load_robot("missing/robot.yaml")


def test_per_joint_forms_agree(tmp_path):
    joints = BASE["arm"]["joints"]
    values = [600.0, 600.0, 400.0, 400.0, 150.0, 150.0, 100.0]
    as_map = load_robot(write(tmp_path, edited(arm__kp=dict(zip(joints, values))), "a.yaml"))
    as_list = load_robot(write(tmp_path, edited(arm__kp=values), "b.yaml"))
    np.testing.assert_array_equal(as_map.arm.kp, as_list.arm.kp)
    # mapping with missing joints: allowed where a default exists (effort from the URDF)
    partial = load_robot(write(tmp_path, edited(arm__effort={"joint7": 20.0}), "c.yaml"))
    np.testing.assert_array_equal(partial.arm.effort, [123, 123, 64, 64, 39, 39, 20])


def test_yaml12_exponent_and_rpy(tmp_path):
    path = tmp_path / "e.yaml"
    # The packaged parts, two hand keys overridden (a part's keys yield to the robot YAML's own).
    path.write_text(DEFAULT_YAML.read_text() + "hand:\n  armature: 2e-3\n"
                    "  palm: {link: hx5_d20_right_base, pos: [0.015, -0.0025, 0.0475],\n"
                    "         rpy: [3.141592653589793, -1.5707963267948966, 0.0]}\n")
    spec = load_robot(path)
    np.testing.assert_array_equal(spec.hand.group.armature, 0.002)
    np.testing.assert_allclose(spec.hand.palm.quat, [0, 2**-0.5, 0, 2**-0.5], atol=1e-12)


def test_limits_override(tmp_path):
    spec = load_robot(write(tmp_path, edited(limits={"joint1": [-1.5, 1.5], "finger_r_joint6": [0.1, 1.9]})))
    assert (spec.arm.lower[0], spec.arm.upper[0]) == (-1.5, 1.5)
    assert (spec.hand.group.lower[5], spec.hand.group.upper[5]) == (0.1, 1.9)
    text = composed_urdf(spec, directory=tmp_path).read_text()
    assert re.search(r'<joint name="joint1".*?lower="-1.5" upper="1.5"', text, re.S)


# ----------------------------------------------------------------------------- malformed input


def test_unknown_field(tmp_path):
    expect_error(write(tmp_path, edited(hand__kpp=3.0)), "hand.kpp", "unknown field", "expected one of", "kp")
    expect_error(write(tmp_path, edited(colour="red")), "colour", "unknown field")
    expect_error(write(tmp_path, edited(description__0__scale=2)), "description[0].scale", "unknown field")


def test_missing_field(tmp_path):
    expect_error(write(tmp_path, edited(hand__v_max=None)), "hand.v_max", "required")


def test_wrong_type(tmp_path):
    expect_error(write(tmp_path, edited(hand__kp="stiff")), "hand.kp", "expected a number", "'stiff'")
    expect_error(write(tmp_path, edited(arm__kd=[75, 65, 48, True, 11, 11, 6.5])), "arm.kd[3]", "expected a number")
    expect_error(write(tmp_path, edited(hand__palm="palm")), "hand.palm", "expected a mapping")
    expect_error(write(tmp_path, edited(hand__v_max=-1.0)), "hand.v_max", "> 0")
    expect_error(write(tmp_path, edited(hand__kp=[3.0] * 19 + [-1.0])), "hand.kp[19]", ">= 0")


def test_wrong_length(tmp_path):
    expect_error(write(tmp_path, edited(hand__kp=[3.0, 3.0, 3.0])), "hand.kp", "expected 20 values", "got 3")
    expect_error(write(tmp_path, edited(arm__home=[0.0] * 6)), "arm.home", "expected 7 values")
    expect_error(write(tmp_path, edited(hand__palm__pos=[0.0, 0.0])), "hand.palm.pos", "3 numbers")


def test_unknown_joint(tmp_path):
    expect_error(write(tmp_path, edited(hand__kp={"finger_r_joint99": 3.0})), "hand.kp.finger_r_joint99",
                 "unknown joint")
    joints = list(BASE["arm"]["joints"])
    joints[2] = "joint33"
    expect_error(write(tmp_path, edited(arm__joints=joints)), "arm.joints[2]", "'joint33' is not in the URDF")
    joints[2] = "link7_to_flange"
    expect_error(write(tmp_path, edited(arm__joints=joints)), "arm.joints[2]", "fixed", "revolute, continuous or prismatic")
    expect_error(write(tmp_path, edited(limits={"joint8": [0, 1]})), "limits.joint8", "unknown joint")


def test_unlisted_or_misplaced_joint(tmp_path):
    doc = edited()
    doc["hand"]["joints"] = doc["hand"]["joints"][:19]
    doc["hand"]["pregrasp"].pop("finger_r_joint20")
    expect_error(write(tmp_path, doc), "hand.joints", "'finger_r_joint20'", "must be actuated")
    arm = list(BASE["arm"]["joints"])
    hand = list(BASE["hand"]["joints"])
    arm[6], hand[0] = hand[0], arm[6]
    expect_error(write(tmp_path, edited(arm__joints=arm, hand__joints=hand)), "arm.joints[6]",
                 "not on the chain")


def test_links_must_exist(tmp_path):
    doc = edited()
    doc["hand"]["contact_links"]["finger_r_link99"] = 1.0
    expect_error(write(tmp_path, doc), "hand.contact_links.finger_r_link99", "not in the URDF")
    expect_error(write(tmp_path, edited(hand__palm__link="link3")), "hand.palm.link", "not a hand link")
    expect_error(write(tmp_path, edited(arm__flange_link="tool0")), "arm.flange_link", "'tool0' is not in the URDF")
    expect_error(write(tmp_path, edited(arm__base_link="link3", arm__flange_link="link2")),
                 "arm.flange_link", "not below")


def test_out_of_limit_postures(tmp_path):
    home = list(BASE["arm"]["home"])
    home[3] = 3.0                                            # joint4 upper limit 2.6878
    expect_error(write(tmp_path, edited(arm__home=home)), "arm.home[3]", "outside the limits", "2.6878", "joint4")
    pre = dict(BASE["hand"]["pregrasp"], finger_r_joint2=0.5)  # upper limit 0
    expect_error(write(tmp_path, edited(hand__pregrasp=pre)), "hand.pregrasp.finger_r_joint2", "outside the limits")
    expect_error(write(tmp_path, edited(limits={"joint1": [0.0, 1.0]})), "arm.home[0]", "outside the limits")
    expect_error(write(tmp_path, edited(limits={"joint1": [1.0, 0.0]})), "limits.joint1", "lower < upper")


def test_description_errors(tmp_path):
    expect_error(write(tmp_path, edited(description__0__file="nowhere.urdf")), "description[0].file",
                 "file not found", str(tmp_path / "nowhere.urdf"))
    expect_error(write(tmp_path, edited(description__0__parent_link="flange")), "description[0].parent_link",
                 "root")
    doc = edited()
    doc["description"].append({"file": str(procedural.HAND_OUTPUT), "parent_link": "tool0"})
    expect_error(write(tmp_path, doc), "description[2].parent_link", "'tool0' is not in an earlier part")
    doc["description"][2]["parent_link"] = "flange"
    expect_error(write(tmp_path, doc), "description", "already used by an earlier part")
    doc["description"][2].update(rpy=[0, 0, 0], quat=[1, 0, 0, 0])
    expect_error(write(tmp_path, doc), "description[2].quat", "either rpy or quat")


def test_duplicate_key_and_bad_yaml(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text(DEFAULT_YAML.read_text() + "hand:\n  v_max: 2.5\n  v_max: 3.0\n")
    with pytest.raises(RobotSpecError, match=rf"{re.escape(str(path))}: not valid YAML: .*duplicate key 'v_max'"):
        load_robot(path)
    path.write_text("name: [unclosed")
    with pytest.raises(RobotSpecError, match="not valid YAML"):
        load_robot(path)


def test_asset_dir_required(tmp_path, monkeypatch):
    monkeypatch.delenv("BGR_ASSET_DIR", raising=False)
    path = tmp_path / "rizon.yaml"
    shutil.copy(ROBOTS / "rizon4_hx5.yaml", path)
    expect_error(path, "description[0].file", "'asset://rizon4/rizon4.urdf'", "asset directory", "BGR_ASSET_DIR")
    expect_error(path, "description[0].file", "does not exist", asset_dir=tmp_path / "absent")
    (tmp_path / "assets").mkdir()
    expect_error(path, "description[0].file", "file not found", asset_dir=tmp_path / "assets")


@pytest.mark.skipif(not (ASSETS / "rizon4").is_dir(), reason=f"vendor URDFs not found under {ASSETS}")
def test_asset_dir_from_environment(monkeypatch):
    monkeypatch.setenv("BGR_ASSET_DIR", str(ASSETS))
    spec = load_robot("rizon4_hx5")
    assert spec.description[0].file == (ASSETS / "rizon4" / "rizon4.urdf").resolve()
    assert spec.description[1].parent_link == "flange" and spec.description[1].quat == (1.0, 0.0, 0.0, 0.0)


def test_synergy_file_checked(tmp_path):
    n = 20
    np.savez(tmp_path / "good.npz", mean=np.zeros(n), basis=np.eye(n)[:5])
    spec = load_robot(write(tmp_path, edited(hand__synergy="good.npz")))
    assert spec.hand.synergy_file == (tmp_path / "good.npz").resolve()
    np.savez(tmp_path / "bad.npz", mean=np.zeros(n), basis=np.eye(n - 1))
    expect_error(write(tmp_path, edited(hand__synergy="bad.npz")), "hand.synergy", "basis (k, 20)")
    expect_error(write(tmp_path, edited(hand__synergy="none.npz")), "hand.synergy", "file not found")


def test_collision_exclude_pairs_are_read_and_checked(tmp_path):
    from importlib.resources import files

    from bgr.robot.loader import load_robot
    from bgr.robot.spec import RobotSpecError

    text = (files("bgr.robots") / "default.yaml").read_text()
    text = text.replace("file: default/", f"file: {files('bgr.robots')}/default/")
    text = text.replace("synergy: default/", f"synergy: {files('bgr.robots')}/default/")
    good = tmp_path / "good.yaml"
    good.write_text(text + "\ncollision_exclude:\n  - [hx5_d20_right_base, finger_r_link2]\n")
    assert load_robot(good).collision_exclude == (("hx5_d20_right_base", "finger_r_link2"),)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text + "\ncollision_exclude:\n  - [hx5_d20_right_base, no_such_link]\n")
    with pytest.raises(RobotSpecError, match=r"bad\.yaml.*collision_exclude\[0\]\[1\].*no_such_link"):
        load_robot(bad)


def test_arm_motion_limits_are_read_defaulted_and_checked(tmp_path):
    spec = load_robot(DEFAULT_YAML)
    np.testing.assert_allclose(spec.arm_max_velocity, np.radians([120, 120, 140, 140, 280, 280, 280]), atol=1e-4)
    np.testing.assert_array_equal(spec.arm_max_acceleration, np.full(7, 10.0))
    np.testing.assert_array_equal(spec.arm_max_jerk, np.full(7, 150.0))
    # Absent: velocity from the URDF <limit velocity>, acceleration and jerk None.
    bare = load_robot(write(tmp_path, edited(arm__max_velocity=None, arm__max_acceleration=None,
                                             arm__max_jerk=None)))
    np.testing.assert_allclose(bare.arm_max_velocity, spec.arm_max_velocity)
    assert bare.arm_max_acceleration is None and bare.arm_max_jerk is None
    mapping = load_robot(write(tmp_path, edited(arm__max_velocity={"joint3": 1.0})))
    assert mapping.arm_max_velocity[2] == 1.0 and mapping.arm_max_velocity[0] == spec.arm_max_velocity[0]
    for field, value, words in [("max_velocity", 0.0, ("> 0",)), ("max_acceleration", -1.0, ("> 0",)),
                                ("max_jerk", float("nan"), ("finite",)),
                                ("max_acceleration", [3.0] * 6, ("expected 7 values",)),
                                ("max_jerk", {"joint1": 10.0}, ("missing joints",))]:
        path = write(tmp_path, edited(**{f"arm__{field}": value}))
        expect_error(path, f"arm.{field}", *words)
    expect_error(write(tmp_path, edited(arm__max_velocity=[1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0])),
                 "arm.max_velocity[2]", "> 0")
def test_a_robots_urdf_is_parsed_once_for_the_loader_and_the_kinematics(monkeypatch, tmp_path):
    """bgr.robot.urdf.read_urdf keeps the loader's parse: palm_chain (SerialChain.from_urdf) reads no file again."""
    from importlib.resources import files

    import bgr.robot.urdf as urdf
    from bgr.kinematics import palm_chain

    robots = Path(str(files("bgr.robots")))
    shutil.copytree(robots / "default", tmp_path / "default")      # a fresh file: not parsed in this process yet
    shutil.copytree(robots / "parts", tmp_path / "parts")
    text = (robots / "default.yaml").read_text()
    (tmp_path / "default.yaml").write_text(text.replace("part: bgr_arm", "part: parts/bgr_arm.yaml")
                                           .replace("part: bgr_hand", "part: parts/bgr_hand.yaml"))
    parsed = []
    parse = urdf.parse_urdf
    monkeypatch.setattr(urdf, "parse_urdf", lambda path: parsed.append(str(path)) or parse(path))
    spec = load_robot(tmp_path / "default.yaml")
    after_loading = len(parsed)
    palm_chain(spec)
    assert after_loading >= 1 and parsed[after_loading:] == []

"""Porting a robot in YAML: parts with drops and .xacro, the IK home, and `bgr robots check`'s report.

Expectations: the Franka Panda URDF of pybullet_data (its gripper joints), an independent forward
kinematics (yourdfpy) for the solved home, closed-form inertia of a one-joint arm for the damping
ratio, MuJoCo's mass matrix for the default robot, and crafted YAMLs with a known self-contact and a
known wrist depth below the palm face.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from bgr.cli import main
from bgr.learn.checkpoint import hand_fingerprint
from bgr.robot.check import check_robot, engine_self_contacts
from bgr.robot.dynamics import damping_ratios, mass_matrix
from bgr.robot.home import reference_palm_pose, solve_home
from bgr.robot.loader import expanded_document, load_robot
from bgr.robot.spec import RobotSpecError
from bgr.robot.urdf import composed_urdf, robot_model

try:
    import pybullet_data
    PANDA = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
except ImportError:
    PANDA = None
needs_panda = pytest.mark.skipif(PANDA is None or not PANDA.is_file(),
                                 reason="pybullet_data (the Franka Panda URDF) is not installed")


def mujoco_at(spec, q):
    """MuJoCo's model and data of the composed URDF (one body per link) at joint positions q."""
    mujoco = pytest.importorskip("mujoco")
    s = mujoco.MjSpec.from_file(str(composed_urdf(spec)))
    s.compiler.fusestatic = False
    m = s.compile()
    d = mujoco.MjData(m)
    for name, v in zip(spec.joint_names, q):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
    mujoco.mj_forward(m, d)
    return mujoco, m, d


def write(path: Path, doc: dict) -> Path:
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def panda_doc(drop: bool = True) -> dict:
    entry = {"file": "python://pybullet_data/franka_panda/panda.urdf"}     # wherever pybullet_data is installed
    if drop:
        entry["drop"] = ["panda_hand"]
    return {"name": "panda-bgrhand",
            "description": [entry, {"part": "bgr_hand", "parent_link": "panda_link8", "rpy": [0.0, 0.0, -0.785]}],
            "arm": {"base_link": "panda_link0", "flange_link": "panda_link8",
                    "joints": [f"panda_joint{i}" for i in range(1, 8)],
                    "home": [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8], "kp": 300.0, "kd": 30.0}}


# ----------------------------------------------------------------------------- parts


@needs_panda
def test_dropping_the_panda_gripper_gives_a_robot_without_its_joints(tmp_path):
    spec = load_robot(write(tmp_path / "panda.yaml", panda_doc()))
    model = robot_model(spec)
    for gone in ("panda_hand", "panda_leftfinger", "panda_rightfinger"):
        assert gone not in model.links
    assert not {"panda_finger_joint1", "panda_finger_joint2", "panda_hand_joint"} & set(model.joints)
    assert spec.joint_names[:7] == tuple(f"panda_joint{i}" for i in range(1, 8)) and spec.nq == 27
    assert spec.description[0].drop == ("panda_hand",) and spec.description[0].file == PANDA.resolve()
    assert hand_fingerprint(spec) == hand_fingerprint(load_robot("default"))     # the shipped student fits
    with pytest.raises(RobotSpecError, match=r"panda_finger_joint1.*every moving joint must be actuated.*drop"):
        load_robot(write(tmp_path / "gripper.yaml", panda_doc(drop=False)))
    missing = panda_doc()
    missing["description"][0]["file"] = "python://no_such_package_bgr/arm.urdf"
    with pytest.raises(RobotSpecError, match=r"description\[0\]\.file.*no_such_package_bgr.*not installed"):
        load_robot(write(tmp_path / "missing.yaml", missing))
    bad = panda_doc()
    bad["description"][0]["drop"] = ["no_such_link"]
    with pytest.raises(RobotSpecError, match=r"description\[0\].*no_such_link.*neither a link nor a joint"):
        load_robot(write(tmp_path / "bad.yaml", bad))


def test_a_part_yaml_error_names_the_part_file(tmp_path):
    part = tmp_path / "my_hand.yaml"
    hand = expanded_document("default")["hand"]
    part.write_text(yaml.safe_dump({"name": "my_hand", "file": str(Path(load_robot("default").description[1].file)),
                                    "hand": {**hand, "kp": -1.0}}, sort_keys=False))
    doc = {"name": "r", "description": [{"part": "bgr_arm"}, {"part": str(part), "parent_link": "flange"}]}
    with pytest.raises(RobotSpecError, match=rf"^{part}: field 'hand.kp': expected a number >= 0"):
        load_robot(write(tmp_path / "robot.yaml", doc))
    doc["hand"] = {"kp": 3.0}                                   # the robot YAML's own key wins over the part's
    assert load_robot(write(tmp_path / "robot.yaml", doc)).hand.group.kp[0] == 3.0


XACRO = """<?xml version="1.0"?>
<robot name="two_link" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="L" value="0.3"/>
  <xacro:macro name="segment" params="i parent">
    <link name="seg${i}">
      <inertial><origin xyz="0 0 ${L/2}"/><mass value="1.0"/>
        <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial>
      <collision><origin xyz="0 0 ${L/2}"/><geometry><cylinder radius="0.03" length="${L}"/></geometry></collision>
    </link>
    <joint name="j${i}" type="revolute"><parent link="${parent}"/><child link="seg${i}"/>
      <origin xyz="0 0 ${0.1 if i == 1 else L}"/><axis xyz="0 1 0"/>
      <limit lower="-2" upper="2" effort="50" velocity="2"/></joint>
  </xacro:macro>
  <link name="base"/>
  <xacro:segment i="1" parent="base"/>
  <xacro:segment i="2" parent="seg1"/>
  <link name="tool"/>
  <joint name="tool_fixed" type="fixed"><parent link="seg2"/><child link="tool"/><origin xyz="0 0 ${L}"/></joint>
</robot>
"""


def xacro_doc(path: Path) -> dict:
    return {"name": "xacro-arm", "description": [{"file": str(path)}, {"part": "bgr_hand", "parent_link": "tool"}],
            "arm": {"base_link": "base", "flange_link": "tool", "joints": ["j1", "j2"], "home": [0.3, 0.5],
                    "kp": 100.0, "kd": 10.0}}


def test_a_xacro_part_loads(tmp_path):
    pytest.importorskip("xacrodoc", reason="xacrodoc (the .xacro compiler, bgr[xacro]) is not installed")
    (tmp_path / "arm.urdf.xacro").write_text(XACRO)
    spec = load_robot(write(tmp_path / "robot.yaml", xacro_doc(tmp_path / "arm.urdf.xacro")))
    model = robot_model(spec)
    assert {"seg1", "seg2", "tool", "hx5_d20_right_base"} <= set(model.links)
    assert model.joints["j2"].xyz == (0.0, 0.0, 0.3) and model.joints["j1"].xyz == (0.0, 0.0, 0.1)
    assert spec.arm.joints == ("j1", "j2")
    assert composed_urdf(spec).is_file()


def test_a_xacro_part_without_xacrodoc_names_the_file(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "xacrodoc", None)        # import fails as if not installed
    (tmp_path / "arm.xacro").write_text(XACRO)
    with pytest.raises(RobotSpecError, match=r"arm\.xacro.*xacrodoc.*not installed"):
        load_robot(write(tmp_path / "robot.yaml", xacro_doc(tmp_path / "arm.xacro")))


# ----------------------------------------------------------------------------- home by IK


def test_ik_home_reproduces_the_task_palm_pose_with_the_margin(tmp_path):
    doc = expanded_document("default")
    doc["arm"]["home"] = [0.0, -0.5, 0.0, 1.0, 0.0, 0.5, 0.0]          # palm somewhere else
    path = tmp_path / "robot.yaml"
    path.write_text("# my robot\n" + yaml.safe_dump(doc, sort_keys=False))
    margin = 0.3
    assert main(["robots", "home", str(path), "--margin", str(margin), "--starts", "8"]) == 0
    assert path.read_text().startswith("# my robot\n")                 # the rest of the file kept
    spec = load_robot(path)
    lo, hi = spec.arm.lower + margin, spec.arm.upper - margin
    assert np.all(spec.arm_home >= lo - 1e-4) and np.all(spec.arm_home <= hi + 1e-4)   # 4 decimals written
    # Independent FK: MuJoCo's of the composed URDF at the written home, the palm offset applied by hand.
    _, m, d = mujoco_at(spec, spec.home)
    body = m.body(spec.hand.palm.link).id
    palm = spec.hand.palm
    w, x, y, z = palm.quat
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    T_link, T_palm = np.eye(4), np.eye(4)
    T_link[:3, :3], T_link[:3, 3] = d.xmat[body].reshape(3, 3), d.xpos[body]
    T_palm[:3, :3], T_palm[:3, 3] = R, palm.pos
    T = T_link @ T_palm                                                 # mount is identity
    ref = reference_palm_pose()
    assert np.linalg.norm(T[:3, 3] - ref[:3, 3]) < 1e-3
    cos = (np.trace(ref[:3, :3] @ T[:3, :3].T) - 1) / 2
    assert math.degrees(math.acos(min(1.0, cos))) < 1.0


def test_ik_home_out_writes_elsewhere_and_refuses_an_impossible_margin(tmp_path, capsys):
    doc = expanded_document("default")
    src = write(tmp_path / "robot.yaml", doc)
    before = src.read_text()
    assert main(["robots", "home", str(src), "--out", str(tmp_path / "solved.yaml"), "--starts", "2"]) == 0
    assert src.read_text() == before and load_robot(tmp_path / "solved.yaml").arm_home.shape == (7,)
    assert main(["robots", "home", str(src), "--margin", "3.0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bgr: error: ") and "--margin 3" in err and "narrower" in err


@needs_panda
def test_ik_home_prefers_a_posture_without_a_low_wrist_and_says_when_there_is_none(tmp_path):
    good = load_robot(write(tmp_path / "good.yaml", panda_doc()))       # hand turned -45 deg about the flange
    sol = solve_home(good, starts=8)
    assert sol.low_links == ()
    doc = panda_doc()
    doc["description"][1]["rpy"] = [0.0, 0.0, 0.785]                  # +45 deg: the wrist housing hangs low
    bad = load_robot(write(tmp_path / "bad.yaml", doc))
    sol = solve_home(bad, starts=8)
    assert "panda_link7" in sol.low_links


# ----------------------------------------------------------------------------- gains


ONE_JOINT = """<?xml version="1.0"?>
<robot name="one">
  <link name="base"/>
  <link name="bar"><inertial><origin xyz="{r} 0 0"/><mass value="{m}"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="{izz}"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="bar"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <link name="palm"><inertial><mass value="1e-9"/>
    <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial></link>
  <joint name="palm_fixed" type="fixed"><parent link="bar"/><child link="palm"/><origin xyz="0 0 0"/></joint>
  <link name="finger"><inertial><mass value="1e-9"/>
    <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial></link>
  <joint name="f1" type="revolute"><parent link="palm"/><child link="finger"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="2"/></joint>
</robot>
"""


def test_damping_ratio_of_a_joint_with_a_closed_form_inertia(tmp_path):
    m, r, izz, kp, kd, armature = 2.0, 0.25, 0.03, 200.0, 12.0, 0.05
    (tmp_path / "one.urdf").write_text(ONE_JOINT.format(m=m, r=r, izz=izz))
    doc = {"name": "one", "description": [{"file": "one.urdf"}],
           "arm": {"base_link": "base", "flange_link": "palm", "joints": ["j1"], "home": [0.4], "kp": kp, "kd": kd,
                   "armature": armature},
           "hand": {"joints": ["f1"], "kp": 1.0, "kd": 0.1, "v_max": 1.0, "slow_down_distance": 0.1, "pregrasp": [0.0],
                    "palm": {"link": "palm"}, "contact_links": {"finger": 1.0}}}
    spec = load_robot(write(tmp_path / "one.yaml", doc))
    inertia = izz + m * r ** 2                                          # parallel-axis theorem about j1
    M = mass_matrix(spec, spec.home)
    assert M[0, 0] == pytest.approx(inertia, rel=1e-6)
    zeta = damping_ratios(spec.arm.kp, spec.arm.kd, M[0, 0] + spec.arm.armature)[0]
    assert zeta == pytest.approx(kd / (2 * math.sqrt(kp * (inertia + armature))), rel=1e-6)
    line = next(l for l in check_robot(spec, engines=[]).lines if l.strip().startswith("j1 "))
    assert f"{zeta:.2f}" in line and f"{2 * math.sqrt(kp * (inertia + armature)):.4g}" in line


def test_mass_matrix_equals_mujocos_for_the_default_robot():
    spec = load_robot("default")
    mujoco, m, d = mujoco_at(spec, spec.home)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    dofs = [m.jnt_dofadr[m.joint(n).id] for n in spec.joint_names]
    np.testing.assert_allclose(mass_matrix(spec, spec.home), full[np.ix_(dofs, dofs)], atol=1e-9)


# ----------------------------------------------------------------------------- robots check


def test_check_flags_a_home_with_a_self_contact(tmp_path):
    doc = expanded_document("default")
    doc["hand"]["pregrasp"] = dict(doc["hand"]["pregrasp"], finger_r_joint5=0.6, finger_r_joint9=-0.6)  # index on middle
    spec = load_robot(write(tmp_path / "crossed.yaml", doc))
    report = check_robot(spec, engines=["mujoco"])
    hits = [w for w in report.warnings if w.startswith("mujoco: links")]
    assert any("'finger_r_link5'" in w and "'finger_r_link9'" in w for w in hits), report.warnings
    assert check_robot(load_robot("default"), engines=["mujoco"]).warnings == []
    for engine in ("pybullet", "sapien"):                               # the same overlap on the other engines
        pytest.importorskip(engine)
        pairs = {tuple(sorted((c.link_a, c.link_b))) for c in engine_self_contacts(spec, engine)}
        assert ("finger_r_link5", "finger_r_link9") in pairs, engine


def test_check_flags_a_link_below_the_palm_face(tmp_path, capsys):
    doc = expanded_document("default")
    doc["description"][1]["pos"] = [-0.06, 0.0, 0.0]      # hand 6 cm up its palm normal: the wrist hangs lower
    path = write(tmp_path / "low_wrist.yaml", doc)
    report = check_robot(load_robot(path), engines=[])
    low = [w for w in report.warnings if "below the palm face" in w]
    # link6 reaches 3.5 cm below the default palm face (robots/parts/bgr_arm.yaml), now 9.5 cm; the hand 4.2 cm.
    assert any(w.startswith("link 'link6' reaches 9.5 cm below") for w in low), report.warnings
    assert any("palm at home is 60.0 mm" in w for w in report.warnings)
    assert main(["robots", "check", str(path), "--engines", "none", "--strict"]) == 1
    assert "link 'link6' reaches 9.5 cm below the palm face" in capsys.readouterr().out


CONTINUOUS = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="seg1"><inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial></link>
  <link name="seg2"><inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial></link>
  <link name="tool"/>
  <joint name="j1" type="continuous"><parent link="base"/><child link="seg1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit effort="50" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="seg1"/><child link="seg2"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="50" velocity="2"/></joint>
  <joint name="tool_fixed" type="fixed"><parent link="seg2"/><child link="tool"/><origin xyz="0 0 0.3"/></joint>
</robot>
"""


def test_a_continuous_arm_joint_is_bounded_by_its_limits(tmp_path):
    (tmp_path / "arm.urdf").write_text(CONTINUOUS)
    doc = xacro_doc(tmp_path / "arm.urdf")
    with pytest.raises(RobotSpecError, match=r"field 'limits'.*'j1' has no <limit lower upper>.*give limits.j1"):
        load_robot(write(tmp_path / "robot.yaml", doc))
    doc["limits"] = {"j1": [-3.0, 3.0]}
    spec = load_robot(write(tmp_path / "robot.yaml", doc))
    j1 = robot_model(spec).joints["j1"]
    assert (j1.type, j1.lower, j1.upper) == ("revolute", -3.0, 3.0)
    _, m, _ = mujoco_at(spec, spec.home)                 # the engine loads it bounded
    jid = m.joint("j1").id
    assert m.jnt_limited[jid] and np.allclose(m.jnt_range[jid], [-3.0, 3.0])


# ----------------------------------------------------------------------------- palm compliance


def _stiffer_default(tmp_path: Path, factor: float) -> Path:
    doc = expanded_document("default")
    doc["name"] = "stiff-default"
    doc["arm"]["kp"] = [factor * k for k in doc["arm"]["kp"]]
    doc["arm"]["kd"] = [math.sqrt(factor) * k for k in doc["arm"]["kd"]]     # same damping ratios
    return write(tmp_path / "stiff.yaml", doc)


def test_palm_compliance_equals_mujocos_jacobian():
    from bgr.geometry import quat_to_mat
    from bgr.robot.compliance import palm_compliance

    spec = load_robot("default")
    mujoco, m, d = mujoco_at(spec, spec.home)
    body = m.body(spec.hand.palm.link).id
    R_body = d.xmat[body].reshape(3, 3)
    point = d.xpos[body] + R_body @ np.asarray(spec.hand.palm.pos)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jacp, jacr, point, body)
    cols = [m.jnt_dofadr[m.joint(j).id] for j in spec.arm.joints]
    R = R_body @ quat_to_mat(np.asarray(spec.hand.palm.quat))           # palm frame in the world (mount: identity)
    J = np.vstack([R.T @ jacp[:, cols], R.T @ jacr[:, cols]])
    expected = J @ np.diag(1.0 / np.asarray(spec.arm.kp)) @ J.T
    assert np.allclose(palm_compliance(spec), expected, atol=1e-9)


def test_matched_kp_recovers_scaled_gains_and_check_flags_a_stiff_arm(tmp_path, capsys):
    from bgr.robot.compliance import matched_kp

    default = load_robot("default")
    stiff = load_robot(_stiffer_default(tmp_path, 3.0))
    # Compliance is linear in 1/kp: the stiff arm matches the default at the default's kp, and back.
    assert np.allclose(matched_kp(stiff, default), default.arm.kp, rtol=1e-6)
    assert np.allclose(matched_kp(default, stiff), 3.0 * np.asarray(default.arm.kp), rtol=1e-6)
    warned = [w for w in check_robot(stiff, engines=[]).warnings if "palm is stiffer" in w]
    assert len(warned) == 1 and "ratio 0.33, 0.33, 0.33" in warned[0]
    assert "[600, 600, 400, 400, 150, 150, 100]" in warned[0]
    assert not [w for w in check_robot(load_robot(_stiffer_default(tmp_path, 1.5)), engines=[]).warnings
                if "palm is" in w]                                       # within a factor 2: no warning

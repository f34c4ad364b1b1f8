"""The packaged robots: default kinematics equal the vendor URDFs', composition, MuJoCo loading, postures.

Expectations come from the shared vendor URDFs (parsed here with ElementTree), a numpy forward
kinematics written in this file, closed-form damping ratios and a MuJoCo simulation.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from bgr.robot.loader import load_robot
from bgr.robot.summary import robot_summary
from bgr.robot.urdf import (composed_urdf, joint_axes, joint_limits, joint_types, link_names, robot_model,
                            total_mass)
from bgr.robots import procedural

ASSETS = Path(__file__).resolve().parents[2] / "shared" / "assets"
RIZON = ASSETS / "rizon4" / "rizon4.urdf"
HX5 = ASSETS / "hx5_d20_right" / "hx5_d20_right.urdf"
needs_assets = pytest.mark.skipif(not RIZON.is_file() or not HX5.is_file(),
                                  reason=f"vendor URDFs not found under {ASSETS}")
ARM = [f"joint{i}" for i in range(1, 8)]
HAND = [f"finger_r_joint{i}" for i in range(1, 21)]


# ----------------------------------------------------------------------------- independent URDF reader / FK


def _rot(rpy):
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _nums(el, attr, default):
    return np.array([float(v) for v in el.get(attr).split()]) if el is not None and el.get(attr) else np.array(default)


def read_joints(path: Path) -> dict[str, dict]:
    """name -> {type, parent, child, T (origin 4x4), axis, lower, upper} straight from the XML."""
    out = {}
    for j in ET.parse(path).getroot().findall("joint"):
        o, a, lim = j.find("origin"), j.find("axis"), j.find("limit")
        T = np.eye(4)
        T[:3, :3] = _rot(_nums(o, "rpy", [0, 0, 0]))
        T[:3, 3] = _nums(o, "xyz", [0, 0, 0])
        out[j.get("name")] = dict(
            type=j.get("type"), parent=j.find("parent").get("link"), child=j.find("child").get("link"), T=T,
            axis=_nums(a, "xyz", [1, 0, 0]),
            lower=None if lim is None else float(lim.get("lower")), upper=None if lim is None else float(lim.get("upper")))
    return out


def fk(joints: dict[str, dict], link: str, q: dict[str, float]) -> np.ndarray:
    """Pose of `link` in the root frame (Rodrigues rotation about each revolute axis)."""
    by_child = {j["child"]: (name, j) for name, j in joints.items()}
    T = np.eye(4)
    while link in by_child:
        name, j = by_child[link]
        M = np.eye(4)
        if j["type"] == "revolute":
            a = j["axis"] / np.linalg.norm(j["axis"])
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            t = q.get(name, 0.0)
            M[:3, :3] = np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K
        T = j["T"] @ M @ T
        link = j["parent"]
    return T


def quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def default():
    return load_robot("default")


@pytest.fixture(scope="module")
def default_joints(default):
    return read_joints(composed_urdf(default))


# ----------------------------------------------------------------------------- default robot


def test_generated_urdf_is_committed():
    assert procedural.ARM_OUTPUT.read_text() == procedural.generate_arm_urdf()
    assert procedural.HAND_OUTPUT.read_text() == procedural.generate_hand_urdf()
    assert procedural.generate_hand_urdf() == procedural.generate_hand_urdf()


def _parts_joints() -> dict[str, dict]:
    return {**read_joints(procedural.ARM_OUTPUT), **read_joints(procedural.HAND_OUTPUT)}


@needs_assets
@pytest.mark.parametrize("vendor", [RIZON, HX5], ids=["rizon4", "hx5"])
def test_default_kinematics_equal_vendor_urdfs(vendor):
    ours = _parts_joints()
    theirs = read_joints(vendor)
    compared = 0
    for name, j in theirs.items():
        if j["parent"] == "world":          # the vendor's world link; ours is placed by `mount`
            continue
        mine = ours[name]
        assert (mine["type"], mine["parent"], mine["child"]) == (j["type"], j["parent"], j["child"]), name
        np.testing.assert_allclose(mine["T"], j["T"], atol=1e-10, err_msg=name)
        if j["type"] != "fixed":
            np.testing.assert_allclose(mine["axis"], j["axis"], atol=0, err_msg=name)
            assert (mine["lower"], mine["upper"]) == (j["lower"], j["upper"]), name
        compared += 1
    assert compared == (8 if vendor == RIZON else 25)


def test_default_hand_continues_flange_z(default, default_joints):
    mount = default_joints["flange_to_hx5_d20_right_base"]
    assert (mount["type"], mount["parent"], mount["child"]) == ("fixed", "flange", "hx5_d20_right_base")
    np.testing.assert_allclose(mount["T"], np.eye(4), atol=1e-12)
    q = dict(zip(default.joint_names, default.home))
    flange, hand = fk(default_joints, "flange", q), fk(default_joints, "hx5_d20_right_base", q)
    np.testing.assert_allclose(hand, flange, atol=1e-12)


@needs_assets
def test_default_mass_equals_vendor_mass(default):
    def mass(path):
        return sum(float(m.get("value")) for m in ET.parse(path).getroot().iter("mass"))
    ours = sum(float(m.get("value")) for m in ET.parse(composed_urdf(default)).getroot().iter("mass"))
    assert ours == pytest.approx(mass(RIZON) + mass(HX5), abs=1e-4)   # + 6 frame links of 1e-5 kg


def _capsule_end(link_el):
    """Far end (link frame) of the single capsule of a link."""
    c = link_el.find("collision")
    xyz = _nums(c.find("origin"), "xyz", [0, 0, 0])
    R = _rot(_nums(c.find("origin"), "rpy", [0, 0, 0]))
    cap = c.find("geometry/capsule")
    return xyz + R[:, 2] * float(cap.get("length")) / 2, float(cap.get("radius"))


def test_fingertip_geometry_reaches_fingertip_frames(default_joints):
    links = {l.get("name"): l for l in ET.parse(procedural.HAND_OUTPUT).getroot().findall("link")}
    for k, distal in enumerate(["finger_r_link4", "finger_r_link8", "finger_r_link12", "finger_r_link16",
                                "finger_r_link20"], start=1):
        end, radius = _capsule_end(links[distal])
        tip = default_joints[f"finger_end_r_joint{k}"]
        assert tip["parent"] == distal
        np.testing.assert_allclose(end, tip["T"][:3, 3], atol=1e-9)   # the end cap is the tip sphere
        assert radius >= 0.009


def test_home_palm_faces_down_above_table(default, default_joints):
    q = dict(zip(default.joint_names, default.home))
    T = fk(default_joints, default.hand.palm.link, q)
    R = T[:3, :3] @ quat_matrix(default.hand.palm.quat)
    p = T[:3, :3] @ np.array(default.hand.palm.pos) + T[:3, 3]
    assert R[:, 2] @ np.array([0, 0, -1.0]) > math.cos(math.radians(0.1))
    assert 0.25 <= p[2] <= 0.35
    assert np.linalg.norm(p[:2] - [0.5, 0.0]) < 0.01
    # palm frame: z out of the palm face = hand +x (the side fingers flex toward), x toward the fingers
    np.testing.assert_allclose(quat_matrix(default.hand.palm.quat) @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(quat_matrix(default.hand.palm.quat) @ [1, 0, 0], [0, 0, 1], atol=1e-12)


def test_thumb_opposes_fingers(default, default_joints):
    """Flexing the fingers (toward hand +x) and curling the swung-out thumb brings the tips together."""
    def tips(hand_q):
        q = dict(zip(HAND, hand_q))
        return {k: fk(default_joints, f"finger_end_r_link{k}", q)[:3, 3] for k in range(1, 6)}
    pre = tips(default.hand.pregrasp)
    palm_face_x = default.hand.palm.pos[0]
    assert pre[1][0] > palm_face_x + 0.05                   # thumb tip well out of the palm face
    closed = np.array([0.5, -1.57, 1.0, 1.0] + [0.0, 1.2, 1.0, 0.8] * 4)
    c = tips(closed)
    assert np.linalg.norm(c[1] - c[3]) < 0.03               # thumb meets the middle finger
    assert np.linalg.norm(pre[1] - pre[3]) > 0.12           # far apart when open
    assert all(c[k][0] > palm_face_x for k in range(1, 6))  # everything closes on the palm side


def _compile(robot):
    mujoco = pytest.importorskip("mujoco")
    spec = mujoco.MjSpec.from_file(str(composed_urdf(robot)))
    spec.compiler.fusestatic = False                        # one body per URDF link
    return mujoco, spec.compile()


@pytest.fixture(scope="module")
def mj_default(default):
    return _compile(default)


def _min_clearance(mujoco, m, d):
    """Smallest distance between geoms of links that are not parent and child (URDF semantics)."""
    best, pair, fromto = np.inf, None, np.zeros(6)
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
            if b1 == b2 or m.body_parentid[b1] == b2 or m.body_parentid[b2] == b1:
                continue
            dist = mujoco.mj_geomDistance(m, d, g1, g2, 0.05, fromto)
            if dist < best:
                best, pair = dist, (m.body(b1).name, m.body(b2).name)
    return best, pair


@pytest.mark.parametrize("posture", ["home", "hand_zero"])
def test_no_self_collision(default, mj_default, posture):
    mujoco, m = mj_default
    d = mujoco.MjData(m)
    q = default.home.copy()
    if posture == "hand_zero":
        q[default.hand_slice] = 0.0
    for name, v in zip(default.joint_names, q):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
    mujoco.mj_forward(m, d)
    assert d.ncon == 0
    clearance, pair = _min_clearance(mujoco, m, d)
    assert clearance > 1e-3, pair                           # incl. neighbouring fingers at the splay


def test_mujoco_loads_default(default, mj_default):
    mujoco, m = mj_default
    assert m.nq == 27
    assert sorted(m.joint(i).name for i in range(m.njnt)) == sorted(default.joint_names)
    assert m.body_subtreemass[0] == pytest.approx(21.1204, abs=1e-3)
    for name, lo, hi in zip(default.joint_names, default.stacked("lower"), default.stacked("upper")):
        np.testing.assert_allclose(m.jnt_range[m.joint(name).id], [lo, hi])


def test_hand_gains_near_critical(default, mj_default):
    """kd / (2 sqrt(kp (armature + M_ii))) at the pre-grasp posture, M from MuJoCo."""
    mujoco, m = mj_default
    d = mujoco.MjData(m)
    for name, v in zip(default.joint_names, default.home):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    g = default.hand.group
    dofs = [m.jnt_dofadr[m.joint(n).id] for n in g.joints]
    inertia = M[dofs, dofs]
    zeta = g.kd / (2 * np.sqrt(g.kp * (g.armature + inertia)))
    assert np.all((zeta > 0.85) & (zeta < 1.15)), zeta
    assert np.all((g.armature >= 1e-3) & (g.armature <= 5e-3))
    assert np.all((g.kp >= 2) & (g.kp <= 5)) and np.all((g.effort >= 1) & (g.effort <= 3))


def test_arm_tracks_within_1cm_under_gravity_compensation(default):
    """Joint PD (Eq. 5) + gravity compensation on MuJoCo follows a 0.3 m/s palm motion within 1 cm."""
    mujoco, m = _compile(default)                           # fresh model: armature is set below
    m.opt.timestep = 0.004
    arm_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in default.arm.joints])
    arm_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in default.arm.joints])
    hand_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in default.hand.group.joints])
    m.dof_armature[arm_dof] = default.arm.armature
    m.dof_armature[hand_dof] = default.hand.group.armature
    d, ref = mujoco.MjData(m), mujoco.MjData(m)
    body = m.body(default.hand.palm.link).id
    palm = np.array(default.hand.palm.pos)

    def palm_at(data):
        return data.xpos[body] + data.xmat[body].reshape(3, 3) @ palm

    n, dt = 250, 0.004
    s = np.linspace(0, 1, n + 1)
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    delta = np.array([0.25, 0.2, 0.0, -0.25, 0.0, 0.15, 0.0])
    q_ref = default.arm_home + blend[:, None] * delta
    v_ref = np.gradient(q_ref, dt, axis=0)
    for qd, data in ((default.home, d), (default.home, ref)):
        for name, v in zip(default.joint_names, qd):
            data.qpos[m.jnt_qposadr[m.joint(name).id]] = v
        mujoco.mj_forward(m, data)
    start = palm_at(ref).copy()
    errors = []
    hand_target = default.hand.pregrasp
    for k in range(1, n + 1):
        qa, va = d.qpos[arm_qpos], d.qvel[arm_dof]
        tau = default.arm.kp * (q_ref[k] - qa) + default.arm.kd * (v_ref[k] - va)
        qh = np.array([d.qpos[m.jnt_qposadr[m.joint(j).id]] for j in default.hand.group.joints])
        tau_h = default.hand.group.kp * (hand_target - qh) - default.hand.group.kd * d.qvel[hand_dof]
        d.qfrc_applied[:] = d.qfrc_bias                     # gravity (and Coriolis) compensation
        d.qfrc_applied[arm_dof] += np.clip(tau, -default.arm.effort, default.arm.effort)
        d.qfrc_applied[hand_dof] += np.clip(tau_h, -default.hand.group.effort, default.hand.group.effort)
        mujoco.mj_step(m, d)
        ref.qpos[arm_qpos] = q_ref[k]
        mujoco.mj_kinematics(m, ref)
        errors.append(np.linalg.norm(palm_at(d) - palm_at(ref)))
    travel = np.linalg.norm(palm_at(ref) - start)
    assert travel > 0.15                                    # a real motion: > 0.15 m in 1 s
    assert max(errors) < 0.01, max(errors)


def test_urdf_helpers_match_independent_reading(default, default_joints):
    model = robot_model(default)
    names = list(default.joint_names)
    lo, hi = joint_limits(model, names)
    np.testing.assert_array_equal(lo, [default_joints[n]["lower"] for n in names])
    np.testing.assert_array_equal(hi, [default_joints[n]["upper"] for n in names])
    np.testing.assert_array_equal(joint_axes(model, names), [default_joints[n]["axis"] for n in names])
    assert joint_types(model, ["joint1", "link7_to_flange"]) == ("revolute", "fixed")
    assert set(link_names(model)) == {j["child"] for j in default_joints.values()} | {"base_link"}
    assert total_mass(model) == pytest.approx(21.1204, abs=1e-3)
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = dict(zip(names, rng.uniform(lo, hi)))
        for link in ("flange", "finger_end_r_link1", "finger_end_r_link5"):
            np.testing.assert_allclose(model.link_pose(link, q), fk(default_joints, link, q), atol=1e-12)


def test_summary_reports_robot(default):
    text = robot_summary(default)
    assert "DoF: 27 (arm 7 + hand 20)" in text
    for name in default.joint_names + default.hand.contact_links:
        assert name in text
    assert "total mass: 21.12" in text and "hx5_d20_right_base" in text


def test_composed_urdf_cached_atomic_and_visual_free(default, tmp_path):
    a = composed_urdf(default, directory=tmp_path)
    b = composed_urdf(default, directory=tmp_path)
    assert a == b and a.parent == tmp_path and not list(tmp_path.glob(".*tmp"))
    nv = composed_urdf(default, visuals=False, directory=tmp_path)
    root = ET.parse(nv).getroot()
    assert nv != a and not list(root.iter("visual")) and len(list(root.iter("collision"))) == 29
    assert len(list(ET.parse(a).getroot().iter("visual"))) == 29


# ----------------------------------------------------------------------------- real robot


@pytest.fixture(scope="module")
def rizon():
    if not RIZON.is_file():
        pytest.skip(f"vendor URDFs not found under {ASSETS}")
    return load_robot("rizon4_hx5", asset_dir=ASSETS)


def test_rizon4_hx5_loads(rizon):
    assert rizon.nq == 27
    assert rizon.joint_names == tuple(ARM + HAND)
    assert rizon.arm.dof == 7 and rizon.hand.group.dof == 20
    vendor = {**read_joints(RIZON), **read_joints(HX5)}
    for name in rizon.joint_names:
        i = rizon.joint_names.index(name)
        assert (rizon.stacked("lower")[i], rizon.stacked("upper")[i]) == (vendor[name]["lower"], vendor[name]["upper"])
    np.testing.assert_array_equal(rizon.arm.effort, [123, 123, 64, 64, 39, 39, 39])   # from the URDF
    np.testing.assert_array_equal(rizon.hand.group.effort, 2.0)                       # overrides the 1000
    np.testing.assert_array_equal(rizon.hand.group.damping, 0.0)                      # overrides 0.05
    assert rizon.hand.contact_links[0] == "hx5_d20_right_base" and len(rizon.hand.contact_links) == 21
    joints = read_joints(composed_urdf(rizon))
    T = fk(joints, rizon.hand.palm.link, dict(zip(rizon.joint_names, rizon.home)))
    palm_normal = T[:3, :3] @ quat_matrix(rizon.hand.palm.quat) @ [0, 0, 1]
    assert palm_normal @ [0, 0, -1] > math.cos(math.radians(0.1))     # same home, palm down
    assert 0.25 <= (T[:3, :3] @ rizon.hand.palm.pos + T[:3, 3])[2] <= 0.35


def test_the_vendor_hand_has_no_shipped_student_and_runs_scripted(rizon):
    from bgr.learn.checkpoint import hand_fingerprint
    from bgr.learn.policies import resolve_policy

    assert hand_fingerprint(rizon) != hand_fingerprint(load_robot("default"))    # another hand model
    with pytest.raises(FileNotFoundError, match="no shipped student policy for the hand of robot 'rizon4-hx5'"):
        resolve_policy("student", rizon)
    assert rizon.hand.close is not None and len(rizon.hand.close) == 20         # what --policy scripted needs


def test_rizon4_hx5_hand_on_flange(rizon):
    path = composed_urdf(rizon)
    root = ET.parse(path).getroot()
    joints = read_joints(path)
    mount = joints["flange_to_hx5_d20_right_base"]
    assert (mount["type"], mount["parent"], mount["child"]) == ("fixed", "flange", "hx5_d20_right_base")
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = dict(zip(rizon.joint_names, rng.uniform(rizon.stacked("lower"), rizon.stacked("upper"))))
        np.testing.assert_allclose(fk(joints, "hx5_d20_right_base", q), fk(joints, "flange", q), atol=1e-12)
    meshes = [Path(m.get("filename")) for m in root.iter("mesh")]
    assert meshes and all(p.is_absolute() and p.is_file() for p in meshes)
    for name in rizon.joint_names:                          # spec values written into the joints
        el = root.find(f"joint[@name='{name}']")
        assert float(el.find("limit").get("effort")) == rizon.stacked("effort")[rizon.joint_names.index(name)]
        assert float(el.find("dynamics").get("damping")) == 0.0


def test_mujoco_loads_rizon4_hx5(rizon):
    mujoco = pytest.importorskip("mujoco")
    m = mujoco.MjSpec.from_file(str(composed_urdf(rizon))).compile()
    assert m.nq == 27
    assert sorted(m.joint(i).name for i in range(m.njnt)) == sorted(rizon.joint_names)

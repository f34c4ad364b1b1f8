"""SAPIEN backend (PhysX CPU, no render system) against closed forms and physical laws.

Objects only: rest heights, the sliding onset on an incline (tan(theta) = mu) and the Coulomb
acceleration past it, read-back of mass and inertia, velocity disturbances (finite differences of
free flight), worker processes that give the same numbers as one process, faults that stop only
their world. With the default robot: joint order and limits by name against the URDF, the PD step
response of a hand joint and an arm joint against the analytic second-order response, effort
clipping, gravity compensation holding the arm, and the normal of a fingertip touch.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

pytest.importorskip("sapien")

from bgr.backends import make_backend  # noqa: E402
from bgr.backends.sapien import SapienBackend  # noqa: E402
from bgr.backends.sapien.friction import (  # noqa: E402
    ROBOT_FRICTION, mujoco_pair_frictions, pair_friction, physx_frictions)
from bgr.backends.sapien.notes import SapienFidelityWarning  # noqa: E402
from bgr.backends.sapien.selfcollision import excluded_pairs, ignore_cliques, ignore_masks  # noqa: E402
from bgr.backends.sapien.servo import ServoGains, servo_step, servo_torque  # noqa: E402
from bgr.robot.loader import load_robot  # noqa: E402
from bgr.robot.urdf import composed_urdf  # noqa: E402
from bgr.backends.sapien.shapes import ELLIPSOID_RINGS  # noqa: E402
from bgr.objects.mesh import ellipsoid_points  # noqa: E402
from bgr.control.pd import pd_torque  # noqa: E402
from bgr.objects.library import default_objects  # noqa: E402
from bgr.objects.mesh import object_inertia, rest_height  # noqa: E402
from bgr.objects.spec import ObjectSpec  # noqa: E402
from bgr.scene import PhysicsSpec, SceneSpec, TableSpec  # noqa: E402

BOX = ObjectSpec("box", "box", (0.02, 0.03, 0.04), mass=0.2)
SPHERE = ObjectSpec("sphere", "sphere", (0.03,), mass=0.1)
CYLINDER = ObjectSpec("cylinder", "cylinder", (0.035, 0.05), mass=0.15)
CAPSULE = ObjectSpec("capsule", "capsule", (0.02, 0.03), mass=0.1)
ELLIPSOID = ObjectSpec("ellipsoid", "ellipsoid", (0.03, 0.02, 0.025), mass=0.1)


def _backend(scene, n, **kw) -> SapienBackend:
    kw.setdefault("num_threads", 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SapienFidelityWarning)
        return SapienBackend(scene, n, **kw)


def _upright(n, xy=(0.55, 0.0), z=0.1):
    pose = np.zeros((n, 7))
    pose[:, 0], pose[:, 1], pose[:, 2], pose[:, 3] = xy[0], xy[1], z, 1.0
    return pose


def _none(n):
    return np.zeros((n, 0))


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_rotate(q, v):
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r @ v


# ----------------------------------------------------------------------------- pure rules
def test_physx_frictions_reproduce_mujoco_pair_frictions():
    for mu_o in (0.0, 0.3, 0.5, 0.8, 1.0, 1.2, 2.0):
        for mu_t in (0.2, 1.0, 1.5):
            f = physx_frictions(mu_o, mu_t)
            ot, orb, rt = mujoco_pair_frictions(mu_o, mu_t)
            assert min(f.object, f.table, f.robot) >= 0.0
            assert pair_friction(f.object, f.table) == pytest.approx(ot)        # object pairs: always exact
            assert pair_friction(f.object, f.robot) == pytest.approx(orb)
            expected_rt = rt if 2 * mu_o >= max(mu_t, ROBOT_FRICTION) else 2 * mu_o
            assert pair_friction(f.robot, f.table) == pytest.approx(expected_rt)


def test_servo_step_gives_the_servo_law():
    # At the state it was computed from, drive + joint force equal Eq. 5 (with its effort clip) plus the
    # passive damping -d qd, for saturated and unsaturated joints, zero and nonzero gains.
    rng = np.random.default_rng(0)
    n = 400
    kp = rng.uniform(0.5, 50, n) * (rng.random(n) > 0.3)
    kd = rng.uniform(0.0, 5, n) * (rng.random(n) > 0.3)
    d = rng.uniform(0.0, 1, n) * (rng.random(n) > 0.5)
    effort = rng.uniform(0.5, 40, n)
    q, qd, q_cmd, qd_cmd, tau_g = (rng.normal(size=n) for _ in range(5))
    s = servo_step(ServoGains(kp, kd, d, effort), q, qd, q_cmd, qd_cmd, tau_g)
    expected = pd_torque(q, qd, q_cmd, qd_cmd, kp, kd, tau_g, effort) - d * qd
    np.testing.assert_allclose(servo_torque(s, q, qd), expected, atol=1e-9)
    assert s.saturated.any() and (~s.saturated).any()
    np.testing.assert_array_equal(s.force[~s.saturated], tau_g[~s.saturated])   # gravity never rides in the drive


def _tree(urdf: Path):
    """(parent index, fixed flag) per link, in the order SAPIEN's loader builds them (parents first)."""
    root = ET.parse(urdf).getroot()
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    names = [l.get("name") for l in root.findall("link")]
    order = [n for n in names if n not in joints]
    stack = list(order)
    while stack:
        p = stack.pop()
        for c, j in joints.items():
            if j.find("parent").get("link") == p:
                order.append(c)
                stack.append(c)
    index = {n: i for i, n in enumerate(order)}
    parent = [None if n not in joints else index[joints[n].find("parent").get("link")] for n in order]
    fixed = [True if n not in joints else joints[n].get("type") == "fixed" for n in order]
    return order, parent, fixed


def test_self_collision_groups_are_mujocos_exclusions():
    urdf = composed_urdf(load_robot("default"))      # the default arm and hand parts, composed
    names, parent, fixed = _tree(urdf)
    masks = ignore_masks(parent, fixed)
    filtered = set()
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            # PhysX: an articulation never collides a link with its parent; collision groups do the rest.
            if parent[b] == a or parent[a] == b or masks[a] & masks[b]:
                filtered.add((a, b))
    mujoco = excluded_pairs(parent, fixed)
    idx = {n: i for i, n in enumerate(names)}
    # the hand base is welded to link7 (via the flange): MuJoCo skips their contacts, PhysX would not
    assert (idx["link7"], idx["hx5_d20_right_base"]) in mujoco
    # and a finger's base link against link7 (parent weld of the finger's weld)
    assert tuple(sorted((idx["link7"], idx["finger_r_link1"]))) in mujoco
    # fingers do collide with each other
    assert tuple(sorted((idx["finger_r_link2"], idx["finger_r_link6"]))) not in mujoco
    # the same pairs, except the parent-child pairs under a world-welded link, which PhysX always filters
    world_children = {(min(a, b), max(a, b)) for b, a in enumerate(parent) if a is not None
                      and not fixed[b] and all(fixed[k] for k in _ancestors(parent, b))}
    assert filtered - mujoco == world_children
    assert mujoco <= filtered
    assert len(ignore_cliques(parent, fixed)) <= 32


def _ancestors(parent, i):
    out = []
    while parent[i] is not None:
        i = parent[i]
        out.append(i)
    return out


def test_ellipsoid_polytope_has_exact_extents():
    v = ellipsoid_points((0.03, 0.02, 0.025), ELLIPSOID_RINGS)
    assert len(v) <= 255
    np.testing.assert_allclose(v.max(axis=0), [0.03, 0.02, 0.025], rtol=1e-12)
    np.testing.assert_allclose(v.min(axis=0), [-0.03, -0.02, -0.025], rtol=1e-12)
    np.testing.assert_allclose(((v / [0.03, 0.02, 0.025]) ** 2).sum(axis=1), 1.0, rtol=1e-12)


# --------------------------------------------------------------------------- objects only
def test_registry_builds_sapien_backend_and_warns_differences():
    with pytest.warns(SapienFidelityWarning, match="ellipsoid"):
        b = make_backend("sapien", SceneSpec(robot=None, objects=(BOX, ELLIPSOID)), 2, num_threads=1)
    assert isinstance(b, SapienBackend) and b.dt == PhysicsSpec().dt and b.nq == 0
    assert any("hard contacts" in n for n in b.notes)
    b.close()


@pytest.mark.parametrize("spec", [BOX, SPHERE, CYLINDER, CAPSULE, ELLIPSOID], ids=lambda s: s.shape)
def test_dropped_object_rests_at_half_height(spec):
    b = _backend(SceneSpec(robot=None, objects=(spec,)), 1)
    b.reset([0], _none(1), _upright(1, z=rest_height(spec) + 0.02))
    b.hold(_none(1), 375)    # 1.5 s
    pose, vel = b.object_state()
    assert abs(pose[0, 2] - rest_height(spec)) < 2e-3
    assert np.abs(vel[0, :3]).max() < 1e-3 and np.abs(vel[0, 3:]).max() < 1e-2   # at rest, not asleep-frozen
    assert abs(abs(pose[0, 3]) - 1.0) < 1e-4
    assert not b.faults().any()


def test_contacts_stay_rigid_under_a_large_load():
    """PhysX contacts are hard: a 36 g ball loaded with 30x its weight stays at its radius above the table.

    The scripted grasp presses light objects with loads like this (docs/engines.md, "Scripted baseline");
    MuJoCo's own default soft contacts let the same ball sink (1 - d)/d^2 * a/k = 6.0 mm at a = 300 m/s^2
    (0.18 mm with PhysicsSpec's MuJoCo contacts; test_mujoco_backend.py).
    """
    ball = ObjectSpec("ball", "sphere", (0.02,), mass=0.036)
    for g in (9.81, 300.0):
        b = _backend(SceneSpec(robot=None, objects=(ball,), physics=PhysicsSpec(gravity=(0.0, 0.0, -g))), 1)
        b.reset([0], _none(1), _upright(1, z=ball.size[0]))
        b.hold(_none(1), 250)    # 1 s
        pose, vel = b.object_state()
        assert abs(pose[0, 2] - ball.size[0]) < 1e-4, f"g = {g}: ball centre {pose[0, 2]:.6f} m, radius 0.02 m"
        assert np.abs(vel[0, :3]).max() < 1e-3
        b.close()


def _slide(mu, pitch, table_friction, steps=100):
    """Speed gained along a table pitched by `pitch` over `steps` steps by a box released at rest."""
    box = ObjectSpec("box", "box", (0.03, 0.03, 0.02), mass=0.2, friction=mu)
    table = TableSpec(top_center=(0.5, 0.0, 0.1), pitch=pitch, friction=table_friction)
    b = _backend(SceneSpec(robot=None, objects=(box,), table=table), 1)
    n = np.array([np.sin(pitch), 0.0, np.cos(pitch)])
    start = np.array(table.top_center) + (box.size[2] + 1e-4) * n
    q = np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])   # box face-down on the table
    b.reset([0], _none(1), np.concatenate([start, q])[None])
    b.hold(_none(1), 25)
    v0 = b.object_state()[1][0, :3]
    b.hold(_none(1), steps)
    v1 = b.object_state()[1][0, :3]
    return np.linalg.norm(v1 - v0), b.dt * steps


def test_box_on_tilted_table_starts_sliding_at_atan_mu():
    # Object friction 0.5 on a table of friction 1.0: the object's coefficient is the pair's (MuJoCo's
    # contact priority), so sliding starts at atan(0.5) = 26.57 degrees.
    mu = 0.5
    crit = np.degrees(np.arctan(mu))
    angles = np.arange(crit - 4.0, crit + 4.01, 0.5)
    sliding = [(_slide(mu, np.radians(a), 1.0)[0] > 0.01) for a in angles]   # > 1 cm/s gained in 0.4 s
    assert not all(sliding) and any(sliding)
    onset = angles[int(np.argmax(sliding))]
    assert all(sliding[int(np.argmax(sliding)):])        # and keeps sliding on every steeper table
    assert abs(onset - crit) <= 2.0
    # Past the onset the box accelerates by Coulomb's law, g (sin th - mu cos th) (static = dynamic friction).
    for a in (crit + 3.0, 40.0):
        th = np.radians(a)
        dv, t = _slide(mu, th, 1.0)
        assert dv / t == pytest.approx(9.81 * (np.sin(th) - mu * np.cos(th)), rel=0.05)


def test_object_mass_and_inertia_read_back_match_the_spec():
    objs = default_objects()
    b = _backend(SceneSpec(robot=None, objects=objs), len(objs))
    np.testing.assert_allclose(b.object_mass(), [o.mass for o in objs], rtol=1e-6)
    np.testing.assert_allclose(np.sort(b.object_inertia(), axis=1),
                               [np.sort(object_inertia(o).moments) for o in objs], rtol=1e-5)
    before = b.object_inertia()[3]
    b.set_object_mass([3, 5], [0.5, 0.05])
    np.testing.assert_allclose(b.object_mass()[[3, 5]], [0.5, 0.05], rtol=1e-6)
    np.testing.assert_allclose(b.object_inertia()[3], before * 0.5 / objs[3].mass, rtol=1e-5)
    b.set_object([0, 1], [2, 0], [1.1, 0.9])
    np.testing.assert_allclose(b.object_mass()[[0, 1]], [objs[2].mass * 1.331, objs[0].mass * 0.729], rtol=1e-6)
    np.testing.assert_allclose(np.sort(b.object_inertia()[0]), np.sort(object_inertia(objs[2].scaled(1.1)).moments),
                               rtol=1e-5)


def test_set_object_changes_shape_and_scale():
    meshes = tuple(o for o in default_objects() if o.shape == "mesh")[:2]
    objs = (BOX, SPHERE, CYLINDER) + meshes
    b = _backend(SceneSpec(robot=None, objects=objs), 3)
    b.set_object([0, 1, 2], [2, 0, 3], [1.1, 0.9, 1.1])
    expected = [rest_height(CYLINDER.scaled(1.1)), rest_height(BOX.scaled(0.9)), rest_height(meshes[0].scaled(1.1))]
    b.reset([0, 1, 2], _none(3), _upright(3, z=0.0) + np.array([[0, 0, h + 0.01, 0, 0, 0, 0] for h in expected]))
    b.hold(_none(3), 300)
    pose, _ = b.object_state()
    np.testing.assert_allclose(pose[:, 2], expected, atol=2e-3)


def test_velocity_disturbance_gives_the_commanded_velocity():
    scene = SceneSpec(robot=None, objects=(SPHERE,), physics=PhysicsSpec(gravity=(0.0, 0.0, 0.0), dt=0.001))
    b = _backend(scene, 2)
    pose = _upright(2, z=0.5)
    pose[:, 3:] = [np.cos(0.6), np.sin(0.6) / np.sqrt(2), 0.0, np.sin(0.6) / np.sqrt(2)]   # rotated body frame
    b.reset([0, 1], _none(2), pose)
    dv = np.array([[0.3, -0.2, 0.1, 1.0, -2.0, 0.5]])
    b.apply_object_velocity([1], dv)
    _, vel = b.object_state()
    np.testing.assert_allclose(vel[1], dv[0], atol=1e-6)
    np.testing.assert_allclose(vel[0], 0.0, atol=1e-12)
    p0, _ = b.object_state()
    b.hold(_none(2), 1)
    p1, vel1 = b.object_state()
    # finite differences of free flight: (v, w) constant in the world frame
    np.testing.assert_allclose((p1[1, :3] - p0[1, :3]) / b.dt, dv[0, :3], rtol=1e-4, atol=1e-5)
    dq = _quat_mul(p1[1, 3:], p0[1, 3:] * [1, -1, -1, -1])
    w_fd = 2 * np.arctan2(np.linalg.norm(dq[1:]), dq[0]) * dq[1:] / np.linalg.norm(dq[1:]) / b.dt
    np.testing.assert_allclose(w_fd, dv[0, 3:], rtol=1e-3)
    np.testing.assert_allclose(vel1[1], dv[0], atol=1e-5)
    b.apply_object_velocity([1], dv)     # a second disturbance adds to the current velocity
    np.testing.assert_allclose(b.object_state()[1][1], 2 * dv[0], atol=1e-5)


def test_velocity_is_the_object_frame_origins_for_an_off_centre_mass():
    # A mesh whose centre of mass is off its frame origin: the reported linear velocity is the origin's,
    # v_o = v_com + w x (o - com), so the origin's finite difference matches it in free flight.
    mesh = next(o for o in default_objects() if o.name == "mug_hull")
    com = object_inertia(mesh).com
    assert np.linalg.norm(com) > 2e-3
    scene = SceneSpec(robot=None, objects=(mesh,), physics=PhysicsSpec(gravity=(0.0, 0.0, 0.0), dt=0.0005))
    b = _backend(scene, 1)
    b.reset([0], _none(1), _upright(1, z=0.5))
    cmd = np.array([[0.2, 0.1, -0.1, 0.0, 0.0, 3.0]])
    b.apply_object_velocity([0], cmd)
    p0, v0 = b.object_state()
    np.testing.assert_allclose(v0[0], cmd[0], atol=1e-5)
    b.hold(_none(1), 2)
    p1, _ = b.object_state()
    mid = (p1[0, :3] - p0[0, :3]) / (2 * b.dt)
    np.testing.assert_allclose(mid, cmd[0, :3], atol=2e-3)
    # the centre of mass moves in a straight line at v_com = v_o + w x com
    c0 = p0[0, :3] + _quat_rotate(p0[0, 3:], com)
    c1 = p1[0, :3] + _quat_rotate(p1[0, 3:], com)
    np.testing.assert_allclose((c1 - c0) / (2 * b.dt), cmd[0, :3] + np.cross(cmd[0, 3:], com), atol=1e-4)


@pytest.mark.slow
def test_worker_processes_match_one_process_and_partial_reset_is_local():
    objs = (BOX, SPHERE, CYLINDER, CAPSULE)
    runs = []
    for threads in (1, 2):
        b = _backend(SceneSpec(robot=None, objects=objs), 4, num_threads=threads)
        assert b.num_shards == threads
        pose = _upright(4, z=0.12)
        pose[:, 3:] = [np.cos(0.4), np.sin(0.4), 0.0, 0.0]   # tumbling drops: many contacts
        b.reset(np.arange(4), _none(4), pose)
        b.apply_object_velocity(np.arange(4), np.tile([0.1, 0.0, 0.0, 0.0, 3.0, 1.0], (4, 1)))
        b.hold(_none(4), 50)
        b.reset([2], _none(1), _upright(1, xy=(0.3, 0.2), z=0.2))
        b.hold(_none(4), 30)
        runs.append(b.object_state())
        b.close()
    for a, c in zip(*runs):
        np.testing.assert_array_equal(a, c)
    # the reset world fell freely for 30 steps from rest at 0.2 m (semi-implicit Euler: v_k = -g k dt)
    g, dt, k = 9.81, PhysicsSpec().dt, 30
    assert runs[0][0][2, 2] == pytest.approx(0.2 - g * dt**2 * k * (k + 1) / 2, abs=1e-5)


@pytest.mark.slow
def test_fault_stops_only_its_world_until_reset():
    b = _backend(SceneSpec(robot=None, objects=(BOX, SPHERE)), 2, num_threads=2)
    b.reset([0, 1], _none(2), _upright(2, z=0.06))
    b.apply_object_velocity([1], [[1e4, 0.0, 0.0, 0.0, 0.0, 0.0]])   # diverged: far above any real speed
    b.hold(_none(2), 21)
    np.testing.assert_array_equal(b.faults(), [False, True])
    assert "object speed" in b.fault_reason(1) and b.fault_reason(0) == ""
    frozen = b.object_state()[0][1].copy()
    b.hold(_none(2), 21)
    np.testing.assert_array_equal(b.object_state()[0][1], frozen)   # world 1 stopped
    assert abs(b.object_state()[0][0, 2] - rest_height(BOX)) < 2e-3  # world 0 went on
    b.reset([1], _none(1), _upright(1, z=0.06))
    assert not b.faults().any() and b.fault_reason(1) == ""
    b.hold(_none(2), 21)
    assert not b.faults().any()
    b.close()


def test_free_fall_off_the_table_is_not_a_fault():
    # No floor below the table: an object knocked off it falls without end, which is physics, not divergence.
    b = _backend(SceneSpec(robot=None, objects=(SPHERE,)), 1)
    b.reset([0], _none(1), _upright(1, xy=(2.0, 2.0), z=0.5))
    b.hold(_none(1), 3000)                      # 12 s: 118 m/s
    _, vel = b.object_state()
    assert vel[0, 2] == pytest.approx(-9.81 * 12.0, rel=1e-3)
    assert not b.faults().any()


def test_input_validation():
    b = _backend(SceneSpec(robot=None, objects=(BOX,)), 2)
    with pytest.raises(ValueError, match="object_pose"):
        b.reset([0], _none(1), np.zeros((2, 7)))
    with pytest.raises(ValueError, match="quaternion"):
        b.reset([0], _none(1), np.zeros((1, 7)))
    with pytest.raises(IndexError, match="env_ids"):
        b.set_object_mass([5], [0.1])
    with pytest.raises(ValueError, match="step"):
        b.step(np.zeros((2, 3, 1)), np.zeros((2, 3, 1)))
    with pytest.raises(ValueError, match="T must be"):
        b.step(np.zeros((2, 0, 0)), np.zeros((2, 0, 0)))
    with pytest.raises(IndexError, match="object_index"):
        b.set_object([0], [3])
    with pytest.raises(ValueError, match="link"):
        b.link_pose("palm")
    with pytest.raises(ValueError, match="num_threads"):
        SapienBackend(SceneSpec(robot=None, objects=(BOX,)), 1, num_threads=-1)


# ------------------------------------------------------------------------------ the robot
def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _axis_angle(a, t):
    a = np.asarray(a, float) / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


def _floats(el, attr, default):
    return np.array([float(v) for v in (default if el is None else el.get(attr, default)).split()])


class _Urdf:
    """Just enough of a URDF for reference values: joints by name, forward kinematics, inertials."""

    def __init__(self, text: str):
        root = ET.fromstring(text)
        self.joints = {j.get("name"): j for j in root.findall("joint")}
        self.links = {l.get("name"): l for l in root.findall("link")}
        self.by_child = {j.find("child").get("link"): j for j in self.joints.values()}
        self.root = next(n for n in self.links if n not in self.by_child)

    def limits(self, name):
        lim = self.joints[name].find("limit")
        return float(lim.get("lower")), float(lim.get("upper"))

    def fk(self, link, q: dict, base: np.ndarray) -> np.ndarray:
        """(4, 4) world transform of `link`'s frame, joints at q (by name; missing = 0)."""
        chain = []
        while link in self.by_child:
            chain.append(self.by_child[link])
            link = self.by_child[link].find("parent").get("link")
        t = base.copy()
        for j in reversed(chain):
            org = j.find("origin")
            m = np.eye(4)
            m[:3, :3], m[:3, 3] = _rpy(*_floats(org, "rpy", "0 0 0")), _floats(org, "xyz", "0 0 0")
            t = t @ m
            if j.get("type") in ("revolute", "continuous"):
                r = np.eye(4)
                r[:3, :3] = _axis_angle(_floats(j.find("axis"), "xyz", "1 0 0"), q.get(j.get("name"), 0.0))
                t = t @ r
        return t

    def children(self, link: str) -> list:
        return [j for j in self.joints.values() if j.find("parent").get("link") == link]

    def is_distal(self, joint: str) -> bool:
        """No moving joint below `joint`: its child and what is fixed to it move as one body."""
        stack = [self.joints[joint].find("child").get("link")]
        while stack:
            for j in self.children(stack.pop()):
                if j.get("type") != "fixed":
                    return False
                stack.append(j.find("child").get("link"))
        return True

    def inertial(self, link: str):
        """(mass, centre of mass, inertia tensor about it) in the link frame, or None."""
        ine = self.links[link].find("inertial")
        if ine is None:
            return None
        org, i = ine.find("origin"), ine.find("inertia")
        v = {k: float(i.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        tensor = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                           [v["ixz"], v["iyz"], v["izz"]]])
        rot = _rpy(*_floats(org, "rpy", "0 0 0"))
        return float(ine.find("mass").get("value")), _floats(org, "xyz", "0 0 0"), rot @ tensor @ rot.T

    def axis_inertia(self, joint: str, q: dict, base: np.ndarray) -> float:
        """Inertia about `joint`'s axis of everything below it, the other joints locked at q (kg m^2)."""
        j = self.joints[joint]
        child = j.find("child").get("link")
        tj = self.fk(child, q, base)
        axis = _floats(j.find("axis"), "xyz", "1 0 0")
        axis = tj[:3, :3] @ (axis / np.linalg.norm(axis))
        total, stack = 0.0, [child]
        while stack:
            link = stack.pop()
            stack += [c.find("child").get("link") for c in self.children(link)]
            ine = self.inertial(link)
            if ine is None:
                continue
            mass, com, tensor = ine
            t = self.fk(link, q, base)
            r = np.cross(t[:3, :3] @ com + t[:3, 3] - tj[:3, 3], axis)
            total += axis @ t[:3, :3] @ tensor @ t[:3, :3].T @ axis + mass * r @ r
        return float(total)


@pytest.fixture(scope="module")
def robot():
    from bgr.robot.loader import load_robot

    return load_robot("default")


@pytest.fixture(scope="module")
def urdf(robot) -> _Urdf:
    from bgr.robot.urdf import composed_urdf

    out = composed_urdf(robot, visuals=False)
    text = str(out)
    return _Urdf(text if text.lstrip().startswith("<") else Path(text).read_text())


def _mount(robot) -> np.ndarray:
    t = np.eye(4)
    w, x, y, z = robot.mount_quat
    t[:3, :3] = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                          [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                          [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    t[:3, 3] = robot.mount_pos
    return t


def _far_box():
    return _upright(1, xy=(1.5, 1.5), z=BOX.size[2])


def test_joint_order_and_limits_by_name_match_the_urdf(robot, urdf):
    b = _backend(SceneSpec(robot=robot, objects=(BOX,)), 1)
    assert b.joint_names == robot.joint_names and b.nq == robot.nq
    lower, upper = b.joint_limits()
    ref = np.array([urdf.limits(n) for n in robot.joint_names])
    np.testing.assert_allclose(lower, ref[:, 0], atol=1e-6)
    np.testing.assert_allclose(upper, ref[:, 1], atol=1e-6)
    # Positions written by name land on the joints of that name: link frames match the URDF's
    # forward kinematics at a random in-limit configuration.
    rng = np.random.default_rng(3)
    q = lower + (upper - lower) * rng.uniform(0.2, 0.8, robot.nq)
    b.reset([0], q[None], _far_box())
    named = dict(zip(robot.joint_names, q))
    qr, _ = b.joint_state()
    np.testing.assert_allclose(qr[0], q, atol=1e-6)
    for link in ("link7", robot.hand.palm.link) + robot.hand.contact_links[::3]:
        t = urdf.fk(link, named, _mount(robot))
        pose = b.link_pose(link)[0]
        np.testing.assert_allclose(pose[:3], t[:3, 3], atol=1e-5, err_msg=link)
        assert abs(abs(np.dot(pose[3:], _mat_quat(t[:3, :3]))) - 1.0) < 1e-6, link
    b.close()


def _mat_quat(r):
    w = np.sqrt(max(1e-12, 1 + np.trace(r))) / 2
    if w > 1e-3:
        return np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                         (r[1, 0] - r[0, 1]) / (4 * w)])
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    x = np.sqrt(1 + r[i, i] - r[j, j] - r[k, k]) / 2
    q = np.zeros(4)
    q[0], q[1 + i] = (r[k, j] - r[j, k]) / (4 * x), x
    q[1 + j], q[1 + k] = (r[j, i] + r[i, j]) / (4 * x), (r[k, i] + r[i, k]) / (4 * x)
    return q / np.linalg.norm(q)


def _step_metrics(t, y):
    """10-90 % rise time and overshoot of a unit step response y(t)."""
    return t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)], max(0.0, y.max() - 1.0)


def _analytic_step(t, kp, kd, inertia):
    a = np.array([[0.0, 1.0], [-kp / inertia, -kd / inertia]])
    return np.array([1.0 - (expm(a * s) @ [1.0, 0.0])[0] for s in t])


def _distal_hand_joint(robot, urdf):
    for name in robot.hand.group.joints:
        if urdf.is_distal(name):
            return name
    raise AssertionError("the hand has no distal joint")


def _with_kd(robot, factor):
    """The robot with every kd scaled by `factor` (an underdamped servo shows overshoot)."""
    a, h = robot.arm, robot.hand
    hand = replace(h, group=replace(h.group, kd=h.group.kd * factor))
    return replace(robot, arm=replace(a, kd=a.kd * factor), hand=hand)


@pytest.mark.slow
@pytest.mark.parametrize("pd_mode", ["drive", "torque"])
@pytest.mark.parametrize("kd_factor", [1.0, 0.25], ids=["spec_kd", "underdamped"])
@pytest.mark.parametrize("which", ["hand", "arm"])
def test_pd_step_response_matches_second_order(robot, urdf, which, kd_factor, pd_mode):
    # Gravity off, the other joints held. A distal finger joint is one rigid link on a fixed axis; the
    # last arm joint carries the hand, whose held fingers make it nearly rigid. Each then follows
    # I x'' = -kp x - (kd + d) x', I = the URDF's inertia about the axis + armature.
    r = _with_kd(robot, kd_factor)
    name = _distal_hand_joint(r, urdf) if which == "hand" else r.arm.joints[-1]
    i = r.joint_names.index(name)
    kp, kd = r.stacked("kp")[i], r.stacked("kd")[i]
    d, arm = r.stacked("damping")[i], r.stacked("armature")[i]
    q0 = r.home.copy()
    inertia = urdf.axis_inertia(name, dict(zip(r.joint_names, q0)), _mount(r)) + arm
    if which == "hand":
        lo, hi = r.stacked("lower")[i], r.stacked("upper")[i]
        step = 0.25 * (hi - lo) * (1 if q0[i] < 0.5 * (lo + hi) else -1)
    else:
        step = 0.2
    b = _backend(SceneSpec(robot=r, objects=(BOX,), physics=PhysicsSpec(gravity=(0.0, 0.0, 0.0))), 1, pd_mode=pd_mode)
    b.reset([0], q0[None], _far_box())
    target = q0.copy()
    target[i] += step
    ys = []
    for _ in range(200):
        b.step(target[None, None], np.zeros((1, 1, r.nq)))
        ys.append((b.joint_state()[0][0, i] - q0[i]) / step)
    ys = np.array(ys)
    t = b.dt * np.arange(1, len(ys) + 1)
    ref = _analytic_step(t, kp, kd + d, inertia)
    rise, over = _step_metrics(t, ys)
    rise_a, over_a = _step_metrics(t, ref)
    assert rise == pytest.approx(rise_a, rel=0.10, abs=b.dt)
    assert over == pytest.approx(over_a, rel=0.10, abs=0.01)
    assert abs(ys[-1] - 1.0) < 0.02
    if pd_mode == "drive":       # the default: the implicit drive tracks the continuous response closely
        assert np.abs(ys - ref).max() < 0.02
    assert not b.faults().any()
    b.close()


@pytest.mark.parametrize("pd_mode", ["drive", "torque"])
def test_effort_clipping_limits_the_joint_torque(robot, urdf, pd_mode):
    # A saturated servo is a constant torque: constant acceleration effort / I while the command is far away.
    name = _distal_hand_joint(robot, urdf)
    i = robot.joint_names.index(name)
    effort = 0.002                                           # N m, far below kp * error
    hand = robot.hand
    eff = hand.group.effort.copy()
    eff[hand.group.joints.index(name)] = effort
    small = replace(robot, hand=replace(hand, group=replace(hand.group, effort=eff)))
    named = dict(zip(robot.joint_names, robot.home))
    inertia = urdf.axis_inertia(name, named, _mount(robot)) + robot.stacked("armature")[i]
    b = _backend(SceneSpec(robot=small, objects=(BOX,), physics=PhysicsSpec(gravity=(0.0, 0.0, 0.0))), 1,
                 pd_mode=pd_mode)
    q0 = robot.home.copy()
    lo, hi = robot.stacked("lower")[i], robot.stacked("upper")[i]
    sign = 1.0 if q0[i] < 0.5 * (lo + hi) else -1.0
    b.reset([0], q0[None], _far_box())
    target = q0.copy()
    target[i] = hi if sign > 0 else lo
    n = 10
    b.hold(target[None], n)
    moved = sign * (b.joint_state()[0][0, i] - q0[i])
    # PhysX integrates semi-implicitly (v_k = k a dt, x_n = sum v_k dt): x_n = a dt^2 n (n + 1) / 2,
    # the continuous a t^2 / 2 plus 10 % at n = 10
    assert moved == pytest.approx(effort / inertia * b.dt**2 * n * (n + 1) / 2, rel=0.02)
    b.close()


def test_low_object_friction_warns_once(robot):
    b = _backend(SceneSpec(robot=robot, objects=(BOX,)), 2)
    with pytest.warns(SapienFidelityWarning, match="robot-table"):
        b.set_object_friction([0, 1], [0.3, 0.8])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        b.set_object_friction([0], [0.2])     # once per backend
        b.set_object_friction([1], [0.9])     # exact: no warning
    b.close()


def test_gravity_compensation_holds_the_arm_at_home(robot):
    # kp = 0: only the compensation and damping act; any error in tau_g would make the arm sag.
    b = _backend(SceneSpec(robot=robot, objects=(BOX,)), 1)
    b.set_gains([0], np.zeros((1, robot.nq)), robot.stacked("kd")[None])
    b.reset([0], robot.home[None], _far_box())
    palm0 = b.link_pose(robot.hand.palm.link)[0, :3]
    b.hold(robot.home[None], 500)     # 2 s
    drift = np.linalg.norm(b.link_pose(robot.hand.palm.link)[0, :3] - palm0)
    assert drift < 1e-3
    # with the default gains the arm holds too
    b.set_gains([0], robot.stacked("kp")[None], robot.stacked("kd")[None])
    b.reset([0], robot.home[None], _far_box())
    b.hold(robot.home[None], 500)
    assert np.linalg.norm(b.link_pose(robot.hand.palm.link)[0, :3] - palm0) < 1e-3
    b.close()


def test_base_link_sits_at_the_mount_pose(robot):
    b = _backend(SceneSpec(robot=robot, objects=(BOX,)), 1)
    pose = b.link_pose(robot.base_link)[0]
    np.testing.assert_allclose(pose[:3], robot.mount_pos, atol=1e-6)
    assert abs(abs(np.dot(pose[3:], robot.mount_quat)) - 1.0) < 1e-6
    b.close()


def test_fingertip_touch_sets_its_flag_and_the_normal_points_into_the_object(robot, urdf):
    # Zero gravity; a small sphere glides toward the fingertip of a distal link. At first touch only
    # that finger's links are flagged, and every contact normal points from the hand into the sphere:
    # along (centre - point) / |centre - point| for a sphere, the analytic normal.
    name = _distal_hand_joint(robot, urdf)
    link = urdf.joints[name].find("child").get("link")
    assert link in robot.hand.contact_links
    ball = ObjectSpec("ball", "sphere", (0.01,), mass=0.01)
    b = _backend(SceneSpec(robot=robot, objects=(ball,), physics=PhysicsSpec(gravity=(0.0, 0.0, 0.0))), 1)
    b.reset([0], robot.home[None], _far_box())
    tip = b.link_pose(link)[0]
    # outward along the distal segment: from the link frame (the last joint) to its fingertip frame
    segment = [c for c in urdf.joints.values() if c.find("parent").get("link") == link]
    assert segment, f"{link} has no fingertip frame"
    end = b.link_pose(segment[0].find("child").get("link"))[0, :3]
    out = end - tip[:3]
    out /= np.linalg.norm(out)
    start = end + 0.03 * out
    pose = np.concatenate([start, [1.0, 0.0, 0.0, 0.0]])[None]
    b.reset([0], robot.home[None], pose, object_velocity=np.concatenate([-0.2 * out, np.zeros(3)])[None])
    L = robot.hand.contact_links
    for _ in range(60):
        b.hold(robot.home[None], 1)
        if b.contact_flags()[0].any():
            break
    flags = b.contact_flags()[0]
    assert flags[L.index(link)], f"no touch on {link}: flags {dict(zip(L, flags))}"
    c = b.contacts(0)
    assert len(c.forces) > 0 and np.all(c.forces >= 0)
    centre = b.object_state()[0][0, :3]
    for p, n, lk in zip(c.points, c.normals, c.link):
        expected = (centre - p) / np.linalg.norm(centre - p)
        assert np.degrees(np.arccos(np.clip(n @ expected, -1, 1))) < 10.0
        assert flags[lk]
    b.close()


@pytest.mark.slow
def test_robot_worlds_match_across_worker_processes(robot):
    runs = []
    for threads in (1, 2):
        b = _backend(SceneSpec(robot=robot, objects=(BOX, SPHERE)), 2, num_threads=threads)
        b.reset([0, 1], np.repeat(robot.home[None], 2, axis=0), np.repeat(_far_box(), 2, axis=0))
        target = np.repeat(robot.home[None], 2, axis=0)
        target[:, robot.hand_slice] += 0.1
        b.hold(target, 42)
        runs.append(b.joint_state() + (b.link_pose(robot.hand.palm.link),))
        rate = b.raw_step_rate(50)
        assert rate > 0
        b.close()
    for a, c in zip(*runs):
        np.testing.assert_array_equal(a, c)


def test_a_diverging_joint_faults_its_world_only(robot):
    b = _backend(SceneSpec(robot=robot, objects=(BOX,)), 2)
    qd = np.zeros((2, robot.nq))
    qd[1, -1] = 5e3                                            # rad/s: far beyond any servo
    b.reset([0, 1], np.repeat(robot.home[None], 2, axis=0), np.repeat(_far_box(), 2, axis=0), qd=qd)
    b.hold(np.repeat(robot.home[None], 2, axis=0), 5)
    np.testing.assert_array_equal(b.faults(), [False, True])
    assert "joint speed" in b.fault_reason(1)
    b.close()


def test_collision_exclude_pairs_get_a_bit_of_their_own():
    """Each spec pair shares exactly one new ignore bit; no other pair becomes filtered."""
    parent, fixed = [None, 0, 1, 2, 1], [True, False, False, False, False]
    base = ignore_masks(parent, fixed)
    masks = ignore_masks(parent, fixed, extra_pairs=((0, 3),))
    filtered = lambda m: {(a, b) for a in range(5) for b in range(a + 1, 5) if m[a] & m[b]}  # noqa: E731
    assert filtered(masks) == filtered(base) | {(0, 3)}

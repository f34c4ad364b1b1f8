"""MuJoCo backend against closed forms: PD step response, rest heights, touch flags, inertia, velocities.

Plus the batch properties every training run relies on: bit-identical results across thread
counts, partial resets that leave other worlds alone, and faults that stop only their world.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from scipy.linalg import expm

from bgr.backends import make_backend
from bgr.backends.mujoco import MujocoBackend
from bgr.objects.library import default_objects
from bgr.objects.mesh import object_inertia, rest_height, stable_rest_pose
from bgr.objects.spec import ObjectSpec
from bgr.scene import PhysicsSpec, SceneSpec, TableSpec

BOX = ObjectSpec("box", "box", (0.02, 0.03, 0.04), mass=0.2)
SPHERE = ObjectSpec("sphere", "sphere", (0.03,), mass=0.1)
CYLINDER = ObjectSpec("cylinder", "cylinder", (0.035, 0.05), mass=0.15)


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


# --------------------------------------------------------------------------- objects only
def test_registry_builds_mujoco_backend():
    b = make_backend("mujoco", SceneSpec(robot=None, objects=(BOX,)), 2, num_threads=1)
    assert isinstance(b, MujocoBackend) and b.dt == PhysicsSpec().dt and b.nq == 0


@pytest.mark.parametrize("spec", [BOX, SPHERE, CYLINDER], ids=lambda s: s.shape)
def test_dropped_object_rests_at_half_height(spec):
    b = MujocoBackend(SceneSpec(robot=None, objects=(spec,)), 1, num_threads=1)
    b.reset([0], _none(1), _upright(1, z=rest_height(spec) + 0.02))
    b.hold(_none(1), 375)    # 1.5 s
    pose, vel = b.object_state()
    assert abs(pose[0, 2] - rest_height(spec)) < 2e-3
    assert np.abs(vel[0, :3]).max() < 1e-3 and np.abs(vel[0, 3:]).max() < 1e-2   # at rest
    assert abs(abs(pose[0, 3]) - 1.0) < 1e-4      # still upright
    assert not b.faults().any()


def _soft_contact_sink(accel: float, solref, solimp) -> float:
    """MuJoCo's steady penetration under acceleration a: r = (1 - d) / d^2 * a / k, d = d(r) (fixed point).

    At rest the constrained acceleration (1 - d) a0 + d aref vanishes, with aref = -k d r (MuJoCo
    scales the reference stiffness by the impedance), k = 1 / (dmax^2 timeconst^2 dampratio^2) and
    d(r) the solimp sigmoid from dmin at r = 0 to dmax at r = width (MuJoCo docs, "Solver parameters").
    """
    tc, dr = solref
    dmin, dmax, width, mid, power = solimp
    k = 1.0 / (dmax ** 2 * tc ** 2 * dr ** 2)

    def d(r):
        x = min(r / width, 1.0)
        y = x ** power / mid ** (power - 1) if x <= mid else 1 - (1 - x) ** power / (1 - mid) ** (power - 1)
        return dmin + y * (dmax - dmin)

    r = 0.0
    for _ in range(200):
        r = (1 - d(r)) / d(r) ** 2 * accel / k
    return r


@pytest.mark.parametrize("contact", ["default", "mujoco"], ids=["PhysicsSpec", "mujoco-defaults"])
def test_loaded_ball_sinks_the_soft_contact_depth(contact):
    # A 36 g ball under 30 g (the scripted grasp's push on light objects, docs/engines.md) sinks by the
    # closed-form depth: 0.18 mm with PhysicsSpec's contacts, 6.0 mm with MuJoCo's own defaults.
    ball = ObjectSpec("ball", "sphere", (0.02,), mass=0.036)
    phys = PhysicsSpec(gravity=(0.0, 0.0, -300.0))
    if contact == "mujoco":
        phys = replace(phys, mujoco_contact_solref=(0.02, 1.0), mujoco_contact_solimp=(0.9, 0.95, 0.001, 0.5, 2.0))
    b = MujocoBackend(SceneSpec(robot=None, objects=(ball,), physics=phys), 1, num_threads=1)
    b.reset([0], _none(1), _upright(1, z=ball.size[0]))
    b.hold(_none(1), 250)    # 1 s
    sink = ball.size[0] - b.object_state()[0][0, 2]
    want = _soft_contact_sink(300.0, phys.mujoco_contact_solref, phys.mujoco_contact_solimp)
    assert abs(sink - want) < 0.05 * want + 1e-6, (sink, want)
    assert (want < 3e-4) if contact == "default" else (want > 5e-3)


def test_contact_softness_is_validated():
    for kw in (dict(mujoco_contact_solref=(0.004, 1.0)), dict(mujoco_contact_solref=(0.01,)),
               dict(mujoco_contact_solimp=(0.99, 0.9, 0.001, 0.5, 2.0))):
        with pytest.raises(ValueError, match="mujoco_contact_sol"):
            MujocoBackend(SceneSpec(robot=None, objects=(BOX,), physics=PhysicsSpec(**kw)), 1, num_threads=1)


def test_every_default_object_stays_at_its_stable_rest_after_a_kick():
    objs = default_objects()
    n = len(objs)
    b = MujocoBackend(SceneSpec(robot=None, objects=objs), n, num_threads=2)
    pose = _upright(n)
    rest = np.array([stable_rest_pose(o)[0] for o in objs])
    pose[:, 2] = rest + 0.003
    pose[:, 3:] = [stable_rest_pose(o)[1] for o in objs]
    b.reset(np.arange(n), _none(n), pose)
    b.hold(_none(n), 50)
    b.apply_object_velocity(np.arange(n), np.tile([0.0, 0.0, 0.0, 1.5, 1.0, 0.0], (n, 1)))   # a rocking kick
    b.hold(_none(n), 375)
    got, vel = b.object_state()
    bad = [(o.name, round(1000 * (z - r), 2)) for o, z, r in zip(objs, got[:, 2], rest) if abs(z - r) > 2e-3]
    assert not bad, f"objects not back at their stable rest height (mm off): {bad}"


def test_resting_on_pitched_table_top_face():
    # The table's top face passes through top_center, tilted by pitch; a sphere held by friction
    # (cone elliptic) rests with its centre one radius along the face normal.
    pitch = 0.2
    table = TableSpec(top_center=(0.5, 0.0, 0.1), pitch=pitch)
    b = MujocoBackend(SceneSpec(robot=None, objects=(BOX,), table=table), 1, num_threads=1)
    n = np.array([np.sin(pitch), 0.0, np.cos(pitch)])
    start = np.array(table.top_center) + (BOX.size[2] + 0.002) * n
    q = np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])   # box aligned with the face
    b.reset([0], _none(1), np.concatenate([start, q])[None])
    b.hold(_none(1), 250)
    pose, _ = b.object_state()
    height = (pose[0, :3] - np.array(table.top_center)) @ n
    assert abs(height - BOX.size[2]) < 2e-3
    assert np.linalg.norm(pose[0, :3] - start) < 5e-3    # mu = 1 > tan(0.2): no sliding


def test_object_mass_and_inertia_read_back_from_model():
    objs = default_objects()
    b = MujocoBackend(SceneSpec(robot=None, objects=objs), len(objs), num_threads=1)
    np.testing.assert_allclose(b.object_mass(), [o.mass for o in objs], rtol=1e-12)
    bid = b.layout.object_body
    for i, o in enumerate(objs):
        m = b.model(i)
        ref = object_inertia(o)
        np.testing.assert_allclose(np.sort(m.body_inertia[bid]), np.sort(ref.moments), rtol=1e-6, err_msg=o.name)
        np.testing.assert_allclose(m.body_ipos[bid], ref.com, atol=1e-9, err_msg=o.name)
    # mass edits scale inertia with mass
    before = b.model(3).body_inertia[bid].copy()
    b.set_object_mass([3, 5], [0.5, 0.05])
    np.testing.assert_allclose(b.object_mass()[[3, 5]], [0.5, 0.05])
    np.testing.assert_allclose(b.model(3).body_inertia[bid], before * 0.5 / objs[3].mass)
    b.set_object_friction([2], [0.3])
    assert b.model(2).geom_friction[b.layout.object_geom, 0] == 0.3


def test_velocity_disturbance_sets_world_frame_velocity():
    scene = SceneSpec(robot=None, objects=(SPHERE,), physics=PhysicsSpec(gravity=(0.0, 0.0, 0.0), dt=0.001))
    b = MujocoBackend(scene, 2, num_threads=1)
    pose = _upright(2, z=0.5)
    pose[:, 3:] = [np.cos(0.6), np.sin(0.6) / np.sqrt(2), 0.0, np.sin(0.6) / np.sqrt(2)]   # rotated body frame
    b.reset([0, 1], _none(2), pose)
    dv = np.array([[0.3, -0.2, 0.1, 1.0, -2.0, 0.5]])
    b.apply_object_velocity([1], dv)
    _, vel = b.object_state()
    np.testing.assert_allclose(vel[1], dv[0], atol=1e-12)
    np.testing.assert_allclose(vel[0], 0.0, atol=1e-12)
    p0, _ = b.object_state()
    b.hold(_none(2), 1)
    p1, vel1 = b.object_state()
    # finite differences of the pose: free flight of a sphere keeps (v, w) constant in the world frame
    np.testing.assert_allclose((p1[1, :3] - p0[1, :3]) / b.dt, dv[0, :3], atol=1e-9)
    dq = _quat_mul(p1[1, 3:], p0[1, 3:] * [1, -1, -1, -1])
    w_fd = 2 * np.arctan2(np.linalg.norm(dq[1:]), dq[0]) * dq[1:] / np.linalg.norm(dq[1:]) / b.dt
    np.testing.assert_allclose(w_fd, dv[0, 3:], rtol=1e-6)
    np.testing.assert_allclose(vel1[1], dv[0], atol=1e-9)
    # a second disturbance adds to the current velocity
    b.apply_object_velocity([1], dv)
    np.testing.assert_allclose(b.object_state()[1][1], 2 * dv[0], atol=1e-9)


def test_set_object_changes_shape_and_scale():
    objs = (BOX, SPHERE, CYLINDER) + tuple(o for o in default_objects() if o.shape == "mesh")[:2]
    b = MujocoBackend(SceneSpec(robot=None, objects=objs), 3, num_threads=1)
    geom = b.layout.object_geom
    assert b.model(1).geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
    b.set_object([0, 1, 2], [2, 0, 3], [1.1, 0.9, 1.1])
    assert b.model(0).geom_type[geom] == mujoco.mjtGeom.mjGEOM_CYLINDER
    np.testing.assert_allclose(b.model(0).geom_size[geom, :2], 1.1 * np.array(CYLINDER.size))
    assert b.model(2).geom_type[geom] == mujoco.mjtGeom.mjGEOM_MESH
    idx, scale = b.object_assignment()
    np.testing.assert_array_equal(idx, [2, 0, 3])
    np.testing.assert_allclose(b.object_mass(), [CYLINDER.mass * 1.331, BOX.mass * 0.729, objs[3].mass * 1.331])
    expected = [rest_height(objs[2].scaled(1.1)), rest_height(BOX.scaled(0.9)), rest_height(objs[3].scaled(1.1))]
    assert expected[2] == pytest.approx(1.1 * rest_height(objs[3]))
    b.reset([0, 1, 2], _none(3), _upright(3, z=0.0) + np.array([[0, 0, h + 0.01, 0, 0, 0, 0] for h in expected]))
    b.hold(_none(3), 300)
    pose, _ = b.object_state()
    np.testing.assert_allclose(pose[:, 2], expected, atol=2e-3)


def test_thread_count_gives_bit_identical_results():
    objs = default_objects()
    runs = []
    for threads in (1, 2):
        b = MujocoBackend(SceneSpec(robot=None, objects=objs), 8, num_threads=threads)
        pose = _upright(8, z=0.12)
        pose[:, 3:] = [np.cos(0.4), np.sin(0.4), 0.0, 0.0]   # tumbling drops: many contacts
        b.reset(np.arange(8), _none(8), pose)
        b.apply_object_velocity(np.arange(8), np.tile([0.1, 0.0, 0.0, 0.0, 3.0, 1.0], (8, 1)))
        for _ in range(10):
            b.hold(_none(8), 21)
        runs.append(b.object_state())
        assert b.batch.nthread == threads
    for a, c in zip(*runs):
        np.testing.assert_array_equal(a, c)


def test_partial_reset_leaves_other_worlds_untouched():
    objs = (BOX, SPHERE, CYLINDER)
    a = MujocoBackend(SceneSpec(robot=None, objects=objs), 3, num_threads=2)
    c = MujocoBackend(SceneSpec(robot=None, objects=objs), 3, num_threads=2)
    for b in (a, c):
        b.reset(np.arange(3), _none(3), _upright(3, z=0.1))
        b.hold(_none(3), 30)
    a.reset([1], _none(1), _upright(1, xy=(0.3, 0.2), z=0.2))
    for b in (a, c):
        b.hold(_none(3), 30)
    pa, va = a.object_state()
    pc, vc = c.object_state()
    np.testing.assert_array_equal(pa[[0, 2]], pc[[0, 2]])
    np.testing.assert_array_equal(va[[0, 2]], vc[[0, 2]])
    # the reset world fell freely for 30 steps from rest at 0.2 m (semi-implicit Euler: v_k = -g k dt)
    g, dt, k = 9.81, a.dt, 30
    assert pa[1, 2] == pytest.approx(0.2 - g * dt**2 * k * (k + 1) / 2, abs=1e-9)
    np.testing.assert_allclose(pa[1, :2], [0.3, 0.2])


def test_fault_stops_only_its_world_until_reset(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)   # MuJoCo writes MUJOCO_LOG.TXT into the working directory
    objs = (BOX, SPHERE)
    a = MujocoBackend(SceneSpec(robot=None, objects=objs), 2, num_threads=2)
    c = MujocoBackend(SceneSpec(robot=None, objects=objs), 2, num_threads=2)
    for b in (a, c):
        b.reset([0, 1], _none(2), _upright(2, z=0.06))
    a.apply_object_velocity([1], [[1e12, 0.0, 0.0, 0.0, 0.0, 0.0]])   # beyond mjMAXVAL: MuJoCo warns
    for b in (a, c):
        b.hold(_none(2), 21)
    np.testing.assert_array_equal(a.faults(), [False, True])
    assert "BADQVEL" in a.fault_reason(1)
    frozen = a.object_state()[0][1].copy()
    for b in (a, c):
        b.hold(_none(2), 21)
    np.testing.assert_array_equal(a.object_state()[0][0], c.object_state()[0][0])   # world 0 unaffected
    np.testing.assert_array_equal(a.object_state()[0][1], frozen)                    # world 1 stopped
    a.reset([1], _none(1), _upright(1, z=0.06))
    assert not a.faults().any() and a.fault_reason(1) == ""
    a.hold(_none(2), 21)
    assert not a.faults().any()


def test_input_validation():
    b = MujocoBackend(SceneSpec(robot=None, objects=(BOX,)), 2, num_threads=1)
    with pytest.raises(ValueError, match="object_pose"):
        b.reset([0], _none(1), np.zeros((2, 7)))
    with pytest.raises(ValueError, match="quaternion"):
        b.reset([0], _none(1), np.zeros((1, 7)))
    with pytest.raises(IndexError, match="env_ids"):
        b.set_object_mass([5], [0.1])
    with pytest.raises(ValueError, match="step"):
        b.step(np.zeros((2, 3, 1)), np.zeros((2, 3, 1)))
    with pytest.raises(IndexError, match="object_index"):
        b.set_object([0], [3])


# --------------------------------------------------------------------------- with the default robot
@pytest.fixture(scope="module")
def robot():
    from bgr.robot.loader import load_robot

    return load_robot("default")


SMALL = ObjectSpec("small_sphere", "sphere", (0.02,), mass=0.05)


def _far_object(table=TableSpec()):
    """An object pose on the table's far corner, away from the robot at home."""
    c = np.array(table.top_center)
    return np.array([[c[0] + 0.4, c[1] + 0.55, c[2] + SMALL.size[0], 1.0, 0.0, 0.0, 0.0]])


def _mass_matrix(b, env=0):
    m, d = b.model(env), b.batch.get_data(env)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    return full


def _pick_joint(robot_spec, group: str) -> str:
    """A joint of `group` whose effective inertia does not depend on its own angle: the arm's first
    joint (base axis) and, for the hand, a finger's proximal flexion joint (second joint of a finger)."""
    return robot_spec.arm.joints[0] if group == "arm" else robot_spec.hand.group.joints[5]


@pytest.mark.parametrize("zeta_set", [None, 0.3], ids=["spec_gains", "underdamped"])
@pytest.mark.parametrize("group", ["arm", "hand"])
def test_pd_step_response_matches_second_order_closed_form(robot, group, zeta_set):
    dt = 0.0005   # fine step: the comparison is with the continuous-time solution
    b = MujocoBackend(SceneSpec(robot=robot, objects=(SMALL,), physics=PhysicsSpec(dt=dt)), 1, num_threads=1)
    q0 = robot.home.copy()
    b.reset([0], q0[None], _far_object())
    name = _pick_joint(robot, group)
    j = robot.joint_names.index(name)
    kp, kd, effort, damping = (float(robot.stacked(k)[j]) for k in ("kp", "kd", "effort", "damping"))
    assert kp > 0
    inertia = _mass_matrix(b)[b.layout.joint_dof[j], b.layout.joint_dof[j]]   # includes armature
    if zeta_set is not None:
        # Per-world gains: this joint's kd lowered to a damping ratio of zeta_set; the other joints
        # held 10x stiffer, so that the reaction of the oscillation barely moves them (M_jj is the
        # inertia with the others held).
        kd = 2.0 * zeta_set * np.sqrt(kp * inertia) - damping
        kps, kds = 10.0 * robot.stacked("kp")[None], np.sqrt(10.0) * robot.stacked("kd")[None]
        kps[0, j], kds[0, j] = kp, kd
        b.set_gains([0], kps, kds)
    lo, hi = b.joint_limits()
    delta = min(0.4 * effort / kp, 0.3)                 # stays below the effort limit
    sign = 1.0 if q0[j] + delta < hi[j] - 0.05 else -1.0
    q_cmd = q0.copy()
    q_cmd[j] += sign * delta
    wn = np.sqrt(kp / inertia)
    zeta = (kd + damping) / (2.0 * np.sqrt(kp * inertia))
    n = int(min(max(8.0 / (zeta * wn), 12.0 / wn), 1.0) / dt)
    traj = np.empty(n)
    for k in range(n):
        b.hold(q_cmd[None], 1)
        traj[k] = b.joint_state()[0][0, j]
    # closed form of I e'' + (kd + b) e' + kp e = 0, e = q - q_cmd, e(0) = -delta, e'(0) = 0
    a = np.array([[0.0, 1.0], [-kp / inertia, -(kd + damping) / inertia]])
    t = dt * np.arange(1, n + 1)
    lam, vec = np.linalg.eig(a)                  # x(t) = expm(a t) x0 = V exp(lam t) V^-1 x0
    coef = np.linalg.solve(vec, np.array([-sign * delta, 0.0]))
    ref = q_cmd[j] + np.real((vec[0] * coef)[None, :] * np.exp(np.outer(t, lam))).sum(axis=1)
    assert np.allclose(ref[[0, n // 2, -1]] - q_cmd[j], [(expm(a * t[k]) @ [-sign * delta, 0.0])[0] for k in (0, n // 2, -1)])
    err = np.abs(traj - ref).max() / delta
    assert err < 0.04, f"{name}: max deviation {err:.3f} of the step (I={inertia:.3g}, wn={wn:.1f}, zeta={zeta:.2f})"
    overshoot_sim = (sign * (traj - q_cmd[j])).max() / delta    # past the target, in the direction of motion
    overshoot_ref = (sign * (ref - q_cmd[j])).max() / delta
    assert overshoot_sim == pytest.approx(overshoot_ref, abs=0.03)
    assert abs(traj[-1] - q_cmd[j]) < 0.02 * delta


def test_gravity_compensation_holds_robot_and_counts_in_effort_limit(robot):
    b = MujocoBackend(SceneSpec(robot=robot, objects=(SMALL,)), 1, num_threads=1)
    q0 = robot.home[None]
    b.reset([0], q0, _far_object())
    b.set_gains([0], np.zeros((1, robot.nq)), np.zeros((1, robot.nq)))   # no PD at all
    b.hold(q0, 250)
    q, qd = b.joint_state()
    assert np.abs(q - q0).max() < 1e-6 and np.abs(qd).max() < 1e-5       # tau_g alone holds the robot still
    # With a tiny effort limit the gravity torque is clipped too: the arm sags.
    weak = replace(robot, arm=replace(robot.arm, effort=np.full(robot.arm.dof, 1e-3)))
    w = MujocoBackend(SceneSpec(robot=weak, objects=(SMALL,)), 1, num_threads=1)
    w.reset([0], q0, _far_object())
    w.hold(q0, 100)
    assert np.abs(w.joint_state()[0] - q0)[0, robot.arm_slice].max() > 0.01


def test_joint_state_is_mapped_by_name(robot):
    b = MujocoBackend(SceneSpec(robot=robot, objects=(SMALL,)), 1, num_threads=1)
    lo, hi = b.joint_limits()
    np.testing.assert_allclose(lo, robot.stacked("lower"))
    np.testing.assert_allclose(hi, robot.stacked("upper"))
    rng = np.random.default_rng(1)
    q = lo + (hi - lo) * rng.uniform(0.3, 0.7, size=robot.nq)
    b.reset([0], q[None], _far_object())
    d = b.batch.get_data(0)
    for k, name in enumerate(robot.joint_names):
        assert d.joint(name).qpos[0] == q[k]
        assert b.model(0).actuator(b.layout.actuators[k]).trnid[0] == b.model(0).joint(name).id


def test_link_pose_is_current_after_step(robot):
    b = MujocoBackend(SceneSpec(robot=robot, objects=(SMALL,)), 2, num_threads=2)
    q0 = np.tile(robot.home, (2, 1))
    b.reset([0, 1], q0, np.repeat(_far_object(), 2, axis=0))
    q_cmd = q0.copy()
    q_cmd[:, 0] += 0.2
    b.hold(q_cmd, 21)
    palm = robot.hand.palm.link
    got = b.link_pose(palm)
    m, d = b.model(1), b.batch.get_data(1)
    mujoco.mj_kinematics(m, d)
    bid = m.body(palm).id
    np.testing.assert_allclose(got[1], np.concatenate([d.xpos[bid], d.xquat[bid]]), atol=1e-12)
    with pytest.raises(KeyError, match="not a robot link"):
        b.link_pose("no_such_link")


def _fingertip_touch(b, robot_spec, radius):
    """Where to put a sphere of `radius` so it just touches the distal end of one contact link's capsule."""
    m, d = b.model(0), b.batch.get_data(0)
    mujoco.mj_forward(m, d)
    base = d.xpos[m.body(robot_spec.hand.palm.link).id]
    best = None
    for link, bid in zip(robot_spec.hand.contact_links, b.layout.contact_bodies):
        for g in np.flatnonzero(m.geom_bodyid == bid):
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
                continue
            axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
            r, h = m.geom_size[g, :2]
            for s in (1.0, -1.0):
                end = d.geom_xpos[g] + s * h * axis
                dist = np.linalg.norm(end - base)
                if best is None or dist > best[0]:
                    best = (dist, link, end, s * axis, r)
    assert best is not None, "no contact link with a capsule geom"
    _, link, end, out, r = best
    return link, end + out * (r + radius - 0.001), out     # 1 mm interpenetration along the axis


def test_fingertip_touch_sets_exactly_that_flag_and_normal_points_into_object(robot):
    radius = 0.01
    obj = ObjectSpec("probe", "sphere", (radius,), mass=0.01)
    b = MujocoBackend(SceneSpec(robot=robot, objects=(obj,), physics=PhysicsSpec(gravity=(0, 0, 0))), 2, num_threads=1)
    q0 = np.tile(robot.home, (2, 1))
    b.reset([0, 1], q0, np.repeat(_far_object(), 2, axis=0))
    assert not b.contact_flags().any()
    link, centre, out = _fingertip_touch(b, robot, radius)
    b.reset([0], q0[:1], np.concatenate([centre, [1.0, 0.0, 0.0, 0.0]])[None])
    flags = b.contact_flags()
    expected = np.array([name == link for name in robot.hand.contact_links])
    np.testing.assert_array_equal(flags[0], expected)
    assert not flags[1].any()
    c = b.contacts(0)
    assert len(c.forces) >= 1
    assert set(c.link.tolist()) == {robot.hand.contact_links.index(link)}
    for n in c.normals:
        assert n @ out > 0.99     # from the fingertip into the object
    assert np.all(c.forces > 0)
    np.testing.assert_allclose(c.points, np.repeat(centre[None] - out * (radius - 0.0005), len(c.forces), 0), atol=1e-3)
    assert len(b.contacts(1).forces) == 0


def test_robot_worlds_bit_identical_across_threads(robot):
    runs = []
    rng = np.random.default_rng(0)
    targets = robot.home + 0.1 * rng.standard_normal((4, 1, robot.nq))
    for threads in (1, 2):
        b = MujocoBackend(SceneSpec(robot=robot, objects=(BOX, SPHERE)), 4, num_threads=threads)
        b.reset(np.arange(4), np.tile(robot.home, (4, 1)), _upright(4, z=0.05))
        for _ in range(5):
            seq = np.repeat(targets, 21, axis=1)
            b.step(seq, np.zeros_like(seq))
            if threads == 2:   # reading derived quantities must not perturb the dynamics
                b.contact_flags()
                b.link_pose(robot.hand.palm.link)
                b.contacts(0)
        runs.append(b.joint_state() + b.object_state())
    for a, c in zip(*runs):
        np.testing.assert_array_equal(a, c)


def test_zero_kp_joint_tracks_velocity_command(robot):
    # kp = 0: tau = kd (qd_cmd - qd) - b qd, so the joint settles at qd = kd qd_cmd / (kd + b).
    b = MujocoBackend(SceneSpec(robot=robot, objects=(SMALL,)), 1, num_threads=1)
    q0 = robot.home[None]
    b.reset([0], q0, _far_object())
    j = robot.joint_names.index(robot.arm.joints[0])
    kp, kd = robot.stacked("kp")[None].copy(), robot.stacked("kd")[None].copy()
    kp[0, j] = 0.0
    b.set_gains([0], kp, kd)
    damping = robot.stacked("damping")[j]
    inertia = _mass_matrix(b)[b.layout.joint_dof[j], b.layout.joint_dof[j]]
    nstep = int(np.clip(10 * inertia / (kd[0, j] + damping), 0.1, 3.0) / b.dt)   # 10 time constants
    seq_q = np.repeat(q0[:, None, :], nstep, axis=1)
    seq_qd = np.zeros_like(seq_q)
    seq_qd[:, :, j] = 0.2
    b.step(seq_q, seq_qd)
    qd = b.joint_state()[1][0, j]
    assert qd == pytest.approx(kd[0, j] * 0.2 / (kd[0, j] + damping), rel=0.02)

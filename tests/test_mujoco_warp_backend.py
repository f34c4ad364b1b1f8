"""MuJoCo Warp backend (CPU kernels): parity with the MuJoCo backend on the same scene, buffer overflows as faults.

The expectation for parity is the MuJoCo backend itself (the same MjModel, float64 C MuJoCo); Warp
runs float32, so trajectories agree to single-precision accumulation, not bit for bit. Overflow cases
craft buffers too small for the contacts a resting box makes (4 box-table contacts, 3 rows each).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco_warp", reason="the mujoco_warp extra (pip install 'bgr[warp]') is not installed")

from bgr.backends import make_backend  # noqa: E402
from bgr.objects.library import default_objects  # noqa: E402
from bgr.objects.spec import ObjectSpec  # noqa: E402
from bgr.scene import SceneSpec  # noqa: E402

pytestmark = pytest.mark.slow      # kernels compile on first use (minutes from a clean cache), then ~10 ms per step

BOX = ObjectSpec("w_box", "box", (0.02, 0.02, 0.02), mass=0.1)
ON_TABLE = [0.55, 0.0, 0.02, 1.0, 0.0, 0.0, 0.0]            # resting: 4 contacts with the table
IN_AIR = [0.55, 0.0, 0.60, 1.0, 0.0, 0.0, 0.0]              # no contact for 10 steps


def _none(n):
    return np.zeros((n, 0))


def test_device_is_cpu_without_a_gpu_and_the_mujoco_backend_says_cpu():
    b = make_backend("mujoco_warp", SceneSpec(robot=None, objects=(BOX,)), 2, device="cpu")
    m = make_backend("mujoco", SceneSpec(robot=None, objects=(BOX,)), 2, num_threads=1)
    assert b.device == "cpu" and m.device == "cpu"
    with pytest.raises(ValueError, match="device 'nonsense'"):
        make_backend("mujoco_warp", SceneSpec(robot=None, objects=(BOX,)), 1, device="nonsense")


def test_constraint_overflow_faults_only_its_world_with_the_reason():
    """njmax = 6 rows: the resting box needs 12 (4 contacts x 3), the box in the air none."""
    b = make_backend("mujoco_warp", SceneSpec(robot=None, objects=(BOX,)), 2, njmax=6, device="cpu")
    b.reset([0, 1], _none(2), np.array([ON_TABLE, IN_AIR]))
    b.hold(_none(2), 10)
    assert b.faults().tolist() == [True, False]
    assert "NEFC overflow" in b.fault_reason(0) and "njmax = 6" in b.fault_reason(0)
    assert b.fault_reason(1) == ""
    frozen = b.object_state()[0][0].copy()
    b.hold(_none(2), 10)
    np.testing.assert_array_equal(b.object_state()[0][0], frozen)      # the faulted world stays frozen
    b.reset([0], _none(1), np.array([IN_AIR]))
    b.hold(_none(2), 5)
    assert not b.faults().any()


def test_shared_contact_buffer_overflow_faults_every_world():
    """nconmax = 1 per world (naconmax = 2 shared): two resting boxes make 8 contacts; no world can be trusted."""
    b = make_backend("mujoco_warp", SceneSpec(robot=None, objects=(BOX,)), 2, nconmax=1, device="cpu")
    b.reset([0, 1], _none(2), np.array([ON_TABLE, ON_TABLE]))
    b.hold(_none(2), 3)
    assert b.faults().tolist() == [True, True]
    for i in range(2):
        assert "NARROWPHASE overflow" in b.fault_reason(i) or "BROADPHASE overflow" in b.fault_reason(i)
        assert "naconmax = 2" in b.fault_reason(i)


def test_robot_rollout_matches_the_mujoco_backend(robot_scene):
    """A hand closure with the arm moving, 100 steps, 2 worlds with different objects: Warp tracks MuJoCo."""
    scene, robot = robot_scene
    w = make_backend("mujoco_warp", scene, 2, device="cpu")
    m = make_backend("mujoco", scene, 2, num_threads=1)
    home = robot.home.astype(float)
    target = home.copy()
    target[0] += 0.2
    hand = robot.hand_slice
    target[hand] = home[hand] + 0.4 * (np.asarray(robot.hand.group.upper) - home[hand]).clip(0, None)
    s = np.linspace(0, 1, 100)[:, None]
    cmd = np.repeat((home + s * (target - home))[None], 2, axis=0)
    for b in (w, m):
        b.step(cmd, np.zeros_like(cmd))
    qw, qm = w.joint_state()[0], m.joint_state()[0]
    assert np.abs(qw - qm).max() < 1e-3, np.abs(qw - qm).max()
    np.testing.assert_allclose(w.object_state()[0], m.object_state()[0], atol=1e-4)
    np.testing.assert_allclose(w.link_pose(robot.hand.palm.link), m.link_pose(robot.hand.palm.link), atol=1e-4)
    np.testing.assert_array_equal(w.contact_flags(), m.contact_flags())
    np.testing.assert_allclose(w.joint_limits(), m.joint_limits(), atol=1e-7)
    assert not w.faults().any()


def test_a_new_scale_recompiles_the_union_and_keeps_every_world(robot_scene):
    """set_object at an unseen scale rebuilds the model; the other world's state is carried over exactly."""
    scene, robot = robot_scene
    w = make_backend("mujoco_warp", scene, 2, device="cpu")
    m = make_backend("mujoco", scene, 2, num_threads=1)
    w.hold(np.tile(robot.home, (2, 1)), 5)
    before = np.concatenate([w.joint_state()[0], w.object_state()[0]], axis=1)
    for b in (w, m):
        b.set_object([1], [5], [1.1])
    after = np.concatenate([w.joint_state()[0], w.object_state()[0]], axis=1)
    np.testing.assert_array_equal(after, before)
    np.testing.assert_allclose(w.object_mass(), m.object_mass(), rtol=1e-6)
    np.testing.assert_allclose(w.object_inertia(), m.object_inertia(), rtol=1e-5)
    np.testing.assert_allclose(w.object_friction(), m.object_friction(), rtol=1e-6)
    assert [tuple(x) for x in np.column_stack(w.object_assignment())] == [(0, 1.0), (5, 1.1)]


@pytest.fixture(scope="module")
def robot_scene():
    from bgr.robot.loader import load_robot

    robot = load_robot("default")
    return SceneSpec(robot=robot, objects=tuple(default_objects())[:6]), robot

"""Joint order, limits and kinematics read back by name on every engine match the composed URDF.

The expectation is the URDF itself, parsed by the suite's own reader (conftest.UrdfModel) with its own
forward kinematics: not the robot loader's tables, not bgr.kinematics, not any engine.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bgr.objects.spec import ObjectSpec
from bgr.scene import PhysicsSpec, SceneSpec

ZERO_G = PhysicsSpec(gravity=(0.0, 0.0, 0.0))
FAR_SPHERE = ObjectSpec("far_sphere", "sphere", (0.02,), mass=0.05)
FAR_POSE = np.array([[0.95, 0.55, 0.02, 1.0, 0.0, 0.0, 0.0]])     # a table corner, away from the arm


def mount_transform(robot) -> np.ndarray:
    """(4, 4) world pose of the robot's base link."""
    t = np.eye(4)
    w, x, y, z = robot.mount_quat
    t[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    t[:3, 3] = robot.mount_pos
    return t


def test_joint_order_and_limits_match_the_urdf(backend_name, make, robot, urdf, measure):
    """joint_names is the spec's order (arm then hand); joint_limits() by name equals the URDF's <limit>."""
    b = make(backend_name, SceneSpec(robot=robot, objects=(FAR_SPHERE,), physics=ZERO_G), 1)
    assert tuple(b.joint_names) == tuple(robot.arm.joints) + tuple(robot.hand.group.joints)
    movable = {n for n, j in urdf.joints.items() if j.type in ("revolute", "prismatic", "continuous")}
    assert set(b.joint_names) == movable, "the spec's joints are not exactly the URDF's movable joints"
    limits = b.joint_limits()
    assert isinstance(limits, tuple) and len(limits) == 2, \
        f"joint_limits(): expected a (lower, upper) tuple, got {type(limits).__name__} of shape {np.shape(limits)}"
    lower, upper = (np.asarray(x, dtype=float) for x in limits)
    assert lower.shape == upper.shape == (b.nq,)
    want_lo = np.array([urdf.joints[n].lower for n in b.joint_names])
    want_hi = np.array([urdf.joints[n].upper for n in b.joint_names])
    err = max(np.abs(lower - want_lo).max(), np.abs(upper - want_hi).max())
    measure("joint limits max |engine - URDF| (rad)", f"{err:.1e}")
    bad = [(n, lo, hi, wl, wh) for n, lo, hi, wl, wh in zip(b.joint_names, lower, upper, want_lo, want_hi)
           if abs(lo - wl) > 1e-5 or abs(hi - wh) > 1e-5]
    assert not bad, f"joint limits differ from the URDF (name, lower, upper, URDF lower, URDF upper): {bad}"


def test_joint_positions_map_by_name_to_the_urdf_kinematics(backend_name, make, robot, urdf, measure):
    """A distinct angle per joint, set by name, puts every fingertip and the flange where the URDF's FK says."""
    b = make(backend_name, SceneSpec(robot=robot, objects=(FAR_SPHERE,), physics=ZERO_G), 1)
    names = b.joint_names
    lo = np.array([urdf.joints[n].lower for n in names])
    hi = np.array([urdf.joints[n].upper for n in names])
    frac = 0.25 + 0.5 * ((np.arange(len(names)) * 7) % len(names)) / max(len(names) - 1, 1)   # distinct, inside
    q = lo + frac * (hi - lo)
    b.reset([0], q[None], FAR_POSE)
    q_read, qd_read = b.joint_state()
    np.testing.assert_allclose(q_read[0], q, atol=1e-5, err_msg="joint_state after reset differs from the q set")
    np.testing.assert_allclose(qd_read[0], 0.0, atol=1e-6)

    poses = urdf.fk(dict(zip(names, q)), base=mount_transform(robot))
    leaves = [link for link in urdf.collisions if link not in urdf.child_joints]     # fingertip frames
    links = sorted(set(leaves) | {robot.flange_link, robot.hand.palm.link})
    worst_p, worst_r = 0.0, 0.0
    for link in links:
        got = b.link_pose(link)[0]
        want = poses[link]
        dp = np.linalg.norm(got[:3] - want[:3, 3])
        w, x, y, z = got[3:]
        r = Rotation.from_quat([x, y, z, w]).as_matrix()
        dr = np.linalg.norm(Rotation.from_matrix(r.T @ want[:3, :3]).as_rotvec())
        worst_p, worst_r = max(worst_p, dp), max(worst_r, dr)
        assert dp < 1e-4, f"{link}: position {got[:3]} vs URDF FK {want[:3, 3]} ({dp * 1e3:.3f} mm)"
        assert dr < 1e-3, f"{link}: orientation off by {np.degrees(dr):.3f} deg from URDF FK"
    measure("FK by name: max link pos / rot error", f"{worst_p * 1e6:.1f} um / {np.degrees(worst_r):.1e} deg")

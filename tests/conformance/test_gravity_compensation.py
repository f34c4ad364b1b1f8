"""Gravity compensation on every engine: the arm, commanded to home under gravity, stays there (drift < 1 mm in 2 s).

Expectation: with tau = kp (q_home - q) - kd qd + tau_g(q) the robot starting at rest at home is in
equilibrium, so the flange and palm stay where the URDF's forward kinematics puts them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bgr.objects.spec import ObjectSpec
from bgr.scene import SceneSpec

FAR_SPHERE = ObjectSpec("far_sphere", "sphere", (0.02,), mass=0.05)
FAR_POSE = np.array([[0.95, 0.55, 0.02, 1.0, 0.0, 0.0, 0.0]])     # resting on a table corner, away from the arm
HOLD_S = 2.0
SAMPLE_EVERY = 25


def _base(robot) -> np.ndarray:
    t = np.eye(4)
    w, x, y, z = robot.mount_quat
    t[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    t[:3, 3] = robot.mount_pos
    return t


def test_gravity_compensation_holds_the_arm_at_home(backend_name, make, robot, urdf, measure):
    """Flange and palm drift below 1 mm over 2 s at home under gravity; they start at the URDF FK pose."""
    b = make(backend_name, SceneSpec(robot=robot, objects=(FAR_SPHERE,)), 1)
    home = robot.home.astype(float)[None]
    b.reset([0], home, FAR_POSE)
    links = (robot.flange_link, robot.hand.palm.link)
    fk = urdf.fk(dict(zip(robot.joint_names, home[0])), base=_base(robot))
    start = {link: b.link_pose(link)[0, :3] for link in links}
    for link in links:
        err = np.linalg.norm(start[link] - fk[link][:3, 3])
        assert err < 1e-4, f"{link} starts {err * 1e3:.3f} mm from its URDF FK position at home"
    tips = [link for link in urdf.collisions if link not in urdf.child_joints]
    tip0 = {link: b.link_pose(link)[0, :3] for link in tips}
    drift = {link: 0.0 for link in links}
    tip_drift = 0.0
    for _ in range(int(round(HOLD_S / b.dt)) // SAMPLE_EVERY):
        b.hold(home, SAMPLE_EVERY)
        for link in links:
            drift[link] = max(drift[link], float(np.linalg.norm(b.link_pose(link)[0, :3] - start[link])))
        tip_drift = max(tip_drift, max(float(np.linalg.norm(b.link_pose(k)[0, :3] - tip0[k])) for k in tips))
    q_err = np.abs(b.joint_state()[0][0] - home[0])
    measure("gravity comp: drift flange / palm / fingertips (um, 2 s)",
            f"{drift[links[0]] * 1e6:.3f} / {drift[links[1]] * 1e6:.3f} / {tip_drift * 1e6:.3f}")
    assert not b.faults().any()
    for link in links:
        assert drift[link] < 1e-3, f"{link} drifted {drift[link] * 1e3:.3f} mm in {HOLD_S} s (joint errors {q_err.round(5)})"

    # Positive control: the readings follow motion. Swing the base joint by 0.1 rad; the flange moves
    # by centimetres and stays where the URDF FK of the measured joint angles puts it.
    cmd = home.copy()
    cmd[0, 0] += 0.1
    b.hold(cmd, 100)
    q = b.joint_state()[0][0]
    moved = b.link_pose(links[0])[0, :3]
    fk = urdf.fk(dict(zip(robot.joint_names, q)), base=_base(robot))
    assert np.linalg.norm(moved - start[links[0]]) > 0.01, "the flange reading did not follow a 0.1 rad base swing"
    assert np.linalg.norm(moved - fk[links[0]][:3, 3]) < 1e-4, "flange pose and joint_state disagree after motion"

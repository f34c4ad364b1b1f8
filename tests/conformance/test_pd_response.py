"""SI joint PD on every engine: the step response of one hand joint and one arm joint is the analytic second-order one.

Expectation: with the other joints held, joint j obeys I qdd = kp (q_cmd - q) - (kd + d) qd, where
I is the inertia of the rigid subtree beyond j about its axis (from the URDF inertials and the URDF's
forward kinematics at the held posture, conftest.UrdfModel.axis_inertia) plus the joint's armature on
engines that have one (PyBullet has none), and d the spec's passive damping. Its rise time (10-90 %)
and overshoot follow from omega_n = sqrt(kp / I) and zeta = (kd + d) / (2 sqrt(kp I)).

Choice of joints: the index finger's distal flexion joint (its subtree is one link and a massless
fingertip frame) and the elbow, joint4 (its subtree, forearm, wrist and hand, carries most of the
arm's inertia, 1.28 kg m^2 of links plus 0.1 armature at home; the suite's value equals MuJoCo's
mass-matrix entry M_jj to 1e-15). "Other joints held": in the elbow's world the other arm joints get
10x their kp and sqrt(10)x their kd; at their default gains (natural frequencies 15-30 rad/s) their
compliance slows the elbow's rise by ~7 % at 8 rad/s, the same on all three engines, a property of
the coupled arm, not of an engine. Gains of the stepped joint are chosen per engine from that
inertia for omega_n = 20 rad/s (hand) and 4 rad/s (arm), zeta = 0.4, so the time step is a small
fraction of the period and the effort limit is never reached; zero gravity keeps gravity
compensation out of the measurement.
"""

from __future__ import annotations

import math

import numpy as np

from bgr.objects.spec import ObjectSpec
from bgr.scene import PhysicsSpec, SceneSpec

ZERO_G = PhysicsSpec(gravity=(0.0, 0.0, 0.0))
FAR_SPHERE = ObjectSpec("far_sphere", "sphere", (0.02,), mass=0.05)
FAR_POSE = np.array([0.95, 0.55, 0.02, 1.0, 0.0, 0.0, 0.0])     # a table corner, away from the arm
HAND_JOINT, HAND_OMEGA, HAND_STEP = "finger_r_joint8", 20.0, 0.2    # rad/s, rad
ARM_JOINT, ARM_OMEGA, ARM_STEP = "joint4", 4.0, 0.05
HELD_STIFFER = 10.0   # kp factor of the other arm joints in the elbow's world (kd: its square root)
ZETA = 0.4
DURATION = 1.0      # s: past the arm's first peak (0.86 s) and the hand's (0.17 s)


def second_order_step(omega: float, zeta: float, t: np.ndarray) -> np.ndarray:
    """Unit step response of x'' + 2 zeta omega x' + omega^2 x = omega^2 (underdamped), from rest."""
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    return 1.0 - np.exp(-zeta * omega * t) * (np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta * zeta) * np.sin(wd * t))


def rise_and_overshoot(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """10-90 % rise time (linear interpolation between samples) and overshoot (max y - 1) of a unit step response."""

    def crossing(level: float) -> float:
        k = int(np.argmax(y >= level))
        if y[k] < level:
            return float("nan")
        return float(t[k - 1] + (level - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1]))

    return crossing(0.9) - crossing(0.1), float(y.max() - 1.0)


def test_pd_step_response_matches_second_order(backend_name, make, robot, urdf, has_armature, measure):
    """Rise time and overshoot of a hand and an arm joint within 10 % of the analytic second-order response."""
    names = list(robot.joint_names)
    home = robot.home.astype(float)
    q_home = dict(zip(names, home))
    kp = np.tile(robot.stacked("kp").astype(float), (2, 1))
    kd = np.tile(robot.stacked("kd").astype(float), (2, 1))
    armature, damping, effort = (robot.stacked(k).astype(float) for k in ("armature", "damping", "effort"))
    cases = []   # (world, joint index, step, omega_n, zeta, inertia)
    for world, (joint, omega, step) in enumerate(((HAND_JOINT, HAND_OMEGA, HAND_STEP), (ARM_JOINT, ARM_OMEGA, ARM_STEP))):
        j = names.index(joint)
        if world == 1:
            arm = [k for k in range(robot.arm.dof) if k != j]
            kp[world, arm] *= HELD_STIFFER
            kd[world, arm] *= math.sqrt(HELD_STIFFER)
        inertia = urdf.axis_inertia(joint, q_home) + (armature[j] if has_armature else 0.0)
        kp[world, j] = inertia * omega**2
        kd[world, j] = max(2.0 * ZETA * omega * inertia - damping[j], 0.0)
        zeta = (kd[world, j] + damping[j]) / (2.0 * math.sqrt(kp[world, j] * inertia))
        lo, hi = urdf.joints[joint].lower, urdf.joints[joint].upper
        step = step if home[j] + 1.5 * step < hi else -step
        assert lo < home[j] + 1.5 * step < hi, f"{joint}: home {home[j]} too close to its limits for the step"
        assert kp[world, j] * abs(step) < 0.5 * effort[j], f"{joint}: the step would saturate the effort limit"
        cases.append((world, j, step, omega, zeta, inertia))

    b = make(backend_name, SceneSpec(robot=robot, objects=(FAR_SPHERE,), physics=ZERO_G), 2)
    b.set_gains(np.arange(2), kp, kd)
    b.reset(np.arange(2), np.tile(home, (2, 1)), np.tile(FAR_POSE, (2, 1)))
    cmd = np.tile(home, (2, 1))
    for world, j, step, *_ in cases:
        cmd[world, j] += step
    nstep = int(round(DURATION / b.dt))
    q = np.empty((nstep + 1, 2, b.nq))
    q[0] = b.joint_state()[0]
    for k in range(nstep):
        b.hold(cmd, 1)
        q[k + 1] = b.joint_state()[0]
    assert not b.faults().any(), "a world faulted during the step response"
    t = np.arange(nstep + 1) * b.dt
    fine = np.linspace(0.0, DURATION, 70001)
    for (world, j, step, omega, zeta, inertia), label in zip(cases, ("hand", "arm")):
        y = (q[:, world, j] - home[j]) / step
        rise, over = rise_and_overshoot(t, y)
        rise_a, over_a = rise_and_overshoot(fine, second_order_step(omega, zeta, fine))
        measure(f"PD step {label} ({names[j]}): rise ms / overshoot %",
                f"{rise * 1e3:.1f} vs {rise_a * 1e3:.1f} / {over * 100:.1f} vs {over_a * 100:.1f} (I={inertia:.3g})")
        assert abs(rise - rise_a) < 0.1 * rise_a, \
            f"{label} joint {names[j]}: rise time {rise * 1e3:.2f} ms, analytic {rise_a * 1e3:.2f} ms (I = {inertia:.4g} kg m^2)"
        assert abs(over - over_a) < 0.1 * over_a, \
            f"{label} joint {names[j]}: overshoot {over * 100:.2f} %, analytic {over_a * 100:.2f} % (zeta {zeta:.3f})"
        others = [k for k in range(b.nq) if k != j]
        drift = np.abs(q[:, world, others] - home[others]).max()
        assert drift < 0.1 * abs(step), f"{label} step: other joints moved by {drift:.4f} rad (not held)"

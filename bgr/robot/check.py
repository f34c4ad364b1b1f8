"""`bgr robots check`'s porting report: palm pose at home, gain damping ratios, palm compliance against the
default arm's, self-contacts per engine, arm-link clearance below the palm face; each problem also a
warning line.

Self-contacts come from each installed engine through `bgr.backends` (one world, robot at home, the
engine's own collision filters); everything else is engine-free.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bgr.backends import available_backends, make_backend
from bgr.backends.base import SelfContact
from bgr.robot.clearance import FOLLOW, clearances
from bgr.robot.compliance import matched_kp, palm_compliance
from bgr.robot.dynamics import critical_kd, damping_ratios, mass_matrix
from bgr.robot.home import REFERENCE_ROBOT, palm_pose_at, pose_errors, task_palm_pose
from bgr.robot.loader import load_robot
from bgr.robot.spec import RobotSpec
from bgr.robot.urdf import matrix_to_rpy
from bgr.objects.spec import ObjectSpec
from bgr.scene import SceneSpec

ZETA_RANGE = (0.8, 1.25)        # damping ratios outside this are flagged (near-critical: 1)
# Palm compliance along a palm axis below half or above twice the default arm's is flagged: the UR5 at
# the default's gains (0.41, 0.57, 0.70 of it) grasped 87.5 % against the default's 97.0 %, at matched kp 94 %.
COMPLIANCE_RANGE = (0.5, 2.0)
PALM_TOLERANCE = (0.005, np.radians(2.0))   # m, rad: home palm pose off the task's by more is flagged
PROBE = ObjectSpec("probe", "sphere", (0.01,))
PROBE_POSE = np.array([[1.5, 1.5, 0.01, 1.0, 0.0, 0.0, 0.0]])     # far from any robot near the base


@dataclass
class CheckReport:
    """Lines to print and the warnings among them (also listed at the end)."""

    lines: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def warn(self, text: str) -> None:
        self.warnings.append(text)
        self.lines.append(f"  WARNING: {text}")


def engine_self_contacts(spec: RobotSpec, engine: str) -> tuple[SelfContact, ...]:
    """Self-contacts of the robot at home on one engine (one world, the object far away)."""
    backend = make_backend(engine, SceneSpec(robot=spec, objects=(PROBE,)), 1, num_threads=1)
    try:
        backend.reset(np.array([0]), spec.home[None], PROBE_POSE)
        return backend.self_contacts(0)
    finally:
        backend.close()


def _palm(report: CheckReport, spec: RobotSpec) -> None:
    T, ref = palm_pose_at(spec), task_palm_pose(spec)
    own = spec.workspace is not None and spec.workspace.palm_pos is not None
    where = "the YAML's workspace.palm" if own else "the default robot's at home"
    pos_err, ang_err = pose_errors(T, ref)
    rpy = np.degrees(matrix_to_rpy(T[:3, :3]))
    report.lines += [
        "palm at home (world): pos " + ", ".join(f"{v:.4f}" for v in T[:3, 3]) + " m; rpy "
        + ", ".join(f"{v:.1f}" for v in rpy) + " deg; normal " + ", ".join(f"{v:.3f}" for v in T[:3, 2]),
        f"  task palm pose ({where}): off by {1000 * pos_err:.1f} mm, {np.degrees(ang_err):.2f} deg"]
    if pos_err > PALM_TOLERANCE[0] or ang_err > PALM_TOLERANCE[1]:
        report.warn(f"the palm at home is {1000 * pos_err:.1f} mm, {np.degrees(ang_err):.1f} deg from the task's "
                    f"palm pose; solve a home with `bgr robots home {spec.source}`")


def _gains(report: CheckReport, spec: RobotSpec) -> None:
    M = np.diag(mass_matrix(spec, spec.home))
    report.lines.append(f"gains at home (joint inertia M_ii from the URDF inertials + armature; "
                        f"flagged outside damping ratio {ZETA_RANGE[0]:g}..{ZETA_RANGE[1]:g}):")
    report.lines.append(f"  {'joint':<20} {'M_ii+arm':>10} {'kp':>8} {'kd':>8} {'zeta':>6} {'kd (zeta 1)':>11}")
    for group, sl in ((spec.arm, spec.arm_slice), (spec.hand.group, spec.hand_slice)):
        inertia = M[sl] + group.armature
        zeta = damping_ratios(group.kp, group.kd, inertia)
        kd1 = critical_kd(group.kp, inertia)
        for i, name in enumerate(group.joints):
            report.lines.append(f"  {name:<20} {inertia[i]:>10.4g} {group.kp[i]:>8.4g} {group.kd[i]:>8.4g} "
                                f"{zeta[i]:>6.2f} {kd1[i]:>11.4g}")
            if np.isfinite(zeta[i]) and not ZETA_RANGE[0] <= zeta[i] <= ZETA_RANGE[1]:
                report.warn(f"joint {name!r}: damping ratio {zeta[i]:.2f} at home; near-critical kd is {kd1[i]:.4g}")


def _compliance(report: CheckReport, spec: RobotSpec) -> None:
    ref = load_robot(REFERENCE_ROBOT)
    own, theirs = (np.diag(palm_compliance(r))[:3] for r in (spec, ref))
    ratio = own / theirs
    report.lines += [
        f"palm compliance at home (palm frame x, y, z; J kp^-1 J^T; the shipped hand policies were trained on "
        f"the {ref.name} arm's):",
        "  this arm " + ", ".join(f"{1000 * v:.2f}" for v in own) + " mm/N; " + ref.name + " "
        + ", ".join(f"{1000 * v:.2f}" for v in theirs) + " mm/N; ratio " + ", ".join(f"{v:.2f}" for v in ratio)]
    if np.any(ratio < COMPLIANCE_RANGE[0]) or np.any(ratio > COMPLIANCE_RANGE[1]):
        kp = ", ".join(f"{v:.0f}" for v in matched_kp(spec, ref))
        report.warn(f"the palm is {'stiffer' if ratio.min() < COMPLIANCE_RANGE[0] else 'softer'} than on the "
                    f"{ref.name} arm (ratio " + ", ".join(f"{v:.2f}" for v in ratio) + f"); kp matching its "
                    f"compliance: [{kp}] (then copy the near-critical kd that check prints)")


def _contacts(report: CheckReport, spec: RobotSpec, engines: list[str]) -> None:
    report.lines.append(f"self-contacts at home ({', '.join(engines) or 'no engine'}):")
    for engine in engines:
        try:
            found = engine_self_contacts(spec, engine)
        except Exception as e:     # an engine that cannot build the robot is a finding, not a crash
            report.warn(f"{engine}: could not build the robot ({type(e).__name__}: {e})")
            continue
        if not found:
            report.lines.append(f"  {engine}: none")
        pairs: dict[tuple[str, str], float] = {}
        for c in found:
            key = tuple(sorted((c.link_a, c.link_b)))
            pairs[key] = min(pairs.get(key, 0.0), c.distance)
        for (a, b), depth in sorted(pairs.items()):
            report.warn(f"{engine}: links {a!r} and {b!r} overlap by {1000 * -depth:.2f} mm at home; move the home, "
                        f"or list [{a}, {b}] in collision_exclude if their shapes always overlap")


def _clearance(report: CheckReport, spec: RobotSpec) -> None:
    reach, links = clearances(spec)
    report.lines.append(f"arm links below the palm face at home (the hand at pre-grasp reaches {100 * reach:.1f} cm "
                        f"below it; follow = descent per palm descent, links with follow >= {FOLLOW:g} are checked):")
    for c in links:
        report.lines.append(f"  {c.link:<24} {100 * c.depth:>7.1f} cm below   follow {c.follow:>5.2f}")
        if c.warn:
            report.warn(f"link {c.link!r} reaches {100 * c.depth:.1f} cm below the palm face, "
                        f"{100 * (c.depth - reach):.1f} cm deeper than the hand: it meets the table or the object "
                        f"before the fingers; turn the hand mount about the flange, or solve another home")


def check_robot(spec: RobotSpec, engines: list[str] | None = None) -> CheckReport:
    """The porting report of a loaded robot; `engines` default: every installed one."""
    report = CheckReport()
    _palm(report, spec)
    _gains(report, spec)
    _compliance(report, spec)
    _contacts(report, spec, available_backends() if engines is None else engines)
    _clearance(report, spec)
    return report

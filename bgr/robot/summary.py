"""Human-readable summary of a `RobotSpec`, printed by `bgr robots check FILE`."""

from __future__ import annotations

import numpy as np

from bgr.robot.spec import DescriptionPart, JointGroupSpec, RobotSpec
from bgr.robot.urdf import quat_to_matrix, robot_model, total_mass


def _group_table(title: str, group: JointGroupSpec, posture: np.ndarray, posture_name: str) -> list[str]:
    lines = [f"{title}: {group.dof} joints",
             f"  {'joint':<18} {'lower':>8} {'upper':>8} {posture_name:>8} {'kp':>8} {'kd':>8} "
             f"{'effort':>8} {'armature':>9} {'damping':>8}"]
    for i, name in enumerate(group.joints):
        lines.append(f"  {name:<18} {group.lower[i]:>8.4f} {group.upper[i]:>8.4f} {posture[i]:>8.4f} "
                     f"{group.kp[i]:>8.4g} {group.kd[i]:>8.4g} {group.effort[i]:>8.4g} "
                     f"{group.armature[i]:>9.4g} {group.damping[i]:>8.4g}")
    return lines


def _part(part: DescriptionPart) -> str:
    text = str(part.file) if part.part is None else f"part {part.part.stem} ({part.file})"
    if part.drop:
        text += f" without {', '.join(part.drop)}"
    if part.parent_link is None:
        return text
    return f"{text} on {part.parent_link!r} at pos {list(part.pos)} quat {list(part.quat)}"


def _axis(v: np.ndarray) -> list[float]:
    return [float(x) + 0.0 for x in np.round(v, 4)]


def robot_summary(spec: RobotSpec) -> str:
    """DoF, joint groups with limits and gains, total mass, palm frame and contact links of `spec`."""
    model = robot_model(spec)
    palm = spec.hand.palm
    R = quat_to_matrix(palm.quat)
    lines = [
        f"robot {spec.name!r} from {spec.source}",
        "description: " + "; ".join(_part(p) for p in spec.description),
        f"mount: pos {list(spec.mount_pos)} quat (wxyz) {list(spec.mount_quat)}",
        f"DoF: {spec.nq} (arm {spec.arm.dof} + hand {spec.hand.group.dof}); "
        f"links: {len(model.links)}; total mass: {total_mass(model):.4f} kg",
        f"arm chain: {spec.base_link} -> {spec.flange_link}",
    ]
    lines += _group_table("arm", spec.arm, spec.arm_home, "home")
    lines += _group_table("hand", spec.hand.group, spec.hand.pregrasp, "pregrasp")
    lines += [
        f"hand velocity field: v_max {spec.hand.v_max:g} rad/s, "
        f"slow-down distance {spec.hand.slow_down_distance:g} rad",
        f"palm frame on {palm.link!r}: pos {list(palm.pos)} quat (wxyz) {list(palm.quat)}; "
        f"normal (z) {_axis(R[:, 2])}, toward fingers (x) {_axis(R[:, 0])} in link axes",
        f"contact links ({len(spec.hand.contact_links)}, flag order, coverage weight):",
    ]
    lines += [f"  {i:>2} {link:<24} {w:g}" for i, (link, w) in
              enumerate(zip(spec.hand.contact_links, spec.hand.contact_weights))]
    lines.append(f"synergy: {spec.hand.synergy_file or 'none'}")
    return "\n".join(lines)

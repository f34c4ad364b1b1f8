"""Generator of the project's own robot: Rizon 4 arm + HX5-D20 right hand kinematics, primitive geometry.

Joint origins, axes and limits are the numbers of the Flexiv Rizon 4 and ROBOTIS HX5-D20 (rev2)
URDFs (Apache-2.0), written here as tables; masses, centres of mass and inertia tensors are the
URDFs' values too, so the dynamics match the real robot. Geometry is primitives only (capsules
along each link segment, a box for the palm and the arm base; each distal capsule ends on the
fingertip frame, so its end cap is the fingertip sphere), with identical visual and collision
elements, so MuJoCo, PyBullet and SAPIEN collide the same shapes fast.

Adjacent links overlap at their joints by design; every engine excludes parent-child pairs by
default (MuJoCo filterparent, PhysX articulation, PyBullet without URDF_USE_SELF_COLLISION) and
no other pair of links overlaps at `home` or at the pre-grasp posture (see tests/test_robots.py).
Frame-only links (flange, fingertip frames) get a tiny explicit inertial, because PyBullet gives a
link without <inertial> a mass of 1 kg.

Two packaged parts: the arm (robots/default/bgr_arm.urdf, base_link .. flange) and the hand
(robots/default/bgr_hand.urdf, rooted at hx5_d20_right_base); robots/parts/*.yaml describe them and
robots/default.yaml mounts the hand on the arm's flange. Run `python -m bgr.robots.procedural` to
rewrite both URDFs (deterministic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

PI = math.pi
ARM_OUTPUT = Path(__file__).resolve().parent / "default" / "bgr_arm.urdf"
HAND_OUTPUT = Path(__file__).resolve().parent / "default" / "bgr_hand.urdf"
HAND_EFFORT = 2.0          # N m; the HX5 URDF's 1000 is a placeholder
HAND_VELOCITY = 4.8        # rad/s, HX5 URDF
FRAME_MASS = 1e-5          # kg, frame-only links
FRAME_INERTIA = 1e-10      # kg m^2


@dataclass(frozen=True)
class Joint:
    """One URDF joint: origin in the parent link frame, axis and limits for moving joints."""

    name: str
    type: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] | None = None
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0


@dataclass(frozen=True)
class Inertial:
    """Mass (kg), centre of mass (m, link frame), inertia (ixx, ixy, ixz, iyy, iyz, izz) about the CoM."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class Capsule:
    """Capsule of radius `radius` between points `a` and `b` of the link frame."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Box:
    """Axis-aligned box (link frame) with centre `center` and half extents `half`."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]


# ----------------------------------------------------------------------------- arm (Rizon 4)

X, Y, Z = (1, 0, 0), (0, 1, 0), (0, 0, 1)


def _arm(name, parent, child, xyz, rpy, axis, lower, upper, effort, velocity) -> Joint:
    return Joint(name, "revolute", parent, child, xyz, rpy, axis, lower, upper, effort, velocity)


ARM_JOINTS = (
    _arm("joint1", "base_link", "link1", (0.0, 0.0, 0.155), (0.0, 0.0, -PI), Z, -2.7925, 2.7925, 123, 2.0944),
    _arm("joint2", "link1", "link2", (0.0, 0.03, 0.21), (0.0, 0.0, 0.0), Y, -2.2689, 2.2689, 123, 2.0944),
    _arm("joint3", "link2", "link3", (0.0, 0.035, 0.205), (0.0, 0.0, 0.0), Z, -2.9671, 2.9671, 64, 2.4435),
    _arm("joint4", "link3", "link4", (-0.02, -0.03, 0.19), (0.0, 0.0, -PI), Y, -1.8675, 2.6878, 64, 2.4435),
    _arm("joint5", "link4", "link5", (-0.02, 0.025, 0.195), (0.0, 0.0, -PI), Z, -2.9671, 2.9671, 39, 4.8869),
    _arm("joint6", "link5", "link6", (0.0, 0.03, 0.19), (0.0, 0.0, 0.0), Y, -1.3963, 4.5379, 39, 4.8869),
    _arm("joint7", "link6", "link7", (-0.055, 0.07, 0.11), (0.0, -PI / 2, 0.0), Z, -2.9671, 2.9671, 39, 4.8869),
    Joint("link7_to_flange", "fixed", "link7", "flange", (0.0, 0.0, 0.081), (0.0, 0.0, -PI)),
)

ARM_INERTIALS = {
    "base_link": Inertial(3.7, (0.0, 0.0, 0.09), (0.02, 0.0, 0.0, 0.02, 0.0001, 0.009)),
    "link1": Inertial(3.7, (0.0, 0.01, 0.15), (0.03, 0.0, 0.0, 0.03, 0.002, 0.008)),
    "link2": Inertial(2.7, (0.0, 0.04, 0.1), (0.02, 0.0, 0.0, 0.02, -0.0003, 0.004)),
    "link3": Inertial(2.4, (-0.01, 0.0, 0.13), (0.01, 0.0, -0.001, 0.01, -0.0007, 0.004)),
    "link4": Inertial(2.4, (-0.01, 0.03, 0.1), (0.02, 0.0, -0.002, 0.02, -0.001, 0.003)),
    "link5": Inertial(2.4, (0.0, 0.0, 0.13), (0.01, 0.0, 0.0, 0.01, 0.001, 0.004)),
    "link6": Inertial(2.1, (-0.01, 0.06, 0.07), (0.01, 0.0, -0.001, 0.01, 0.002, 0.004)),
    "link7": Inertial(0.8, (0.0, 0.0, 0.03), (0.001, 0.0, 0.0, 0.001, 0.0, 0.001)),
}

# Capsules follow each link from its joint toward the next joint, sized by the vendor meshes.
# link1's capsule clears the base box by 5 mm: MuJoCo does not filter contacts between a child and
# a parent welded to the world (the fixed root), so these two must not touch.
# link7's capsule stops short of the flange so that it does not touch the palm box (SAPIEN
# collides link7 with the hand base: they are not parent and child, the flange lies between).
ARM_GEOMETRY: dict[str, tuple[Capsule | Box, ...]] = {
    "base_link": (Box((0.0, 0.0, 0.075), (0.075, 0.075, 0.07)),),
    "link1": (Capsule((0.0, 0.0, 0.055), (0.0, 0.0, 0.21), 0.06),),
    "link2": (Capsule((0.0, 0.035, 0.0), (0.0, 0.035, 0.205), 0.06),),
    "link3": (Capsule((0.0, 0.0, 0.0), (-0.02, 0.0, 0.19), 0.055),),
    "link4": (Capsule((0.0, 0.025, 0.0), (-0.02, 0.025, 0.195), 0.055),),
    "link5": (Capsule((0.0, 0.0, 0.0), (0.0, 0.0, 0.19), 0.05),),
    "link6": (Capsule((0.0, 0.035, 0.0), (0.0, 0.07, 0.11), 0.05),),
    "link7": (Capsule((0.0, 0.0, 0.0), (0.0, 0.0, 0.033), 0.045),),
}

# ----------------------------------------------------------------------------- hand (HX5-D20 right)

HAND_BASE = "hx5_d20_right_base"
# The hand's own z axis (finger direction) continues the flange z axis when mounted with an identity pose
# (robots/parts/bgr_hand.yaml on the default arm's flange); palm normal = hand +x.


def _hand(name, parent, child, xyz, axis, lower, upper) -> Joint:
    return Joint(name, "revolute", parent, child, xyz, (0.0, 0.0, 0.0), axis, lower, upper,
                 HAND_EFFORT, HAND_VELOCITY)


THUMB_JOINTS = (
    _hand("finger_r_joint1", HAND_BASE, "finger_r_link1", (-0.0125, 0.03493, 0.04475), X, -1.57, 1.57),
    _hand("finger_r_joint2", "finger_r_link1", "finger_r_link2", (0.039, 0.0, 0.0), Z, -3.14, 0.0),
    _hand("finger_r_joint3", "finger_r_link2", "finger_r_link3", (0.0, 0.028, 0.0), X, 0.0, 1.57),
    _hand("finger_r_joint4", "finger_r_link3", "finger_r_link4", (0.0, 0.0355, 0.0), X, 0.0, 1.57),
    Joint("finger_end_r_joint1", "fixed", "finger_r_link4", "finger_end_r_link1", (0.0, 0.03975, 0.0)),
)

# Abduction joint origins on the hand base: index, middle, ring, little.
FINGER_ROOTS = (
    (-0.0015, 0.03608, 0.10275),
    (-0.0015, 0.00908, 0.11053),
    (-0.0015, -0.01792, 0.10475),
    (-0.0015, -0.04492, 0.08575),
)
FINGER_FLEX_OFFSET = (0.0165, 0.0, 0.0235)     # abduction joint -> first flexion joint
PHALANX = 0.0355                               # flexion joint spacing
TIP = 0.02425                                  # last flexion joint -> fingertip frame
THUMB_TIP = 0.03975


def _finger_joints(k: int) -> tuple[Joint, ...]:
    """Joints of finger k (0 = index ... 3 = little): abduction, three flexions, fingertip frame."""
    n = 5 + 4 * k
    link = [f"finger_r_link{n + i}" for i in range(4)]
    return (
        _hand(f"finger_r_joint{n}", HAND_BASE, link[0], FINGER_ROOTS[k], X, -0.6, 0.6),
        _hand(f"finger_r_joint{n + 1}", link[0], link[1], FINGER_FLEX_OFFSET, Y, 0.0, 2.0),
        _hand(f"finger_r_joint{n + 2}", link[1], link[2], (0.0, 0.0, PHALANX), Y, 0.0, 1.57),
        _hand(f"finger_r_joint{n + 3}", link[2], link[3], (0.0, 0.0, PHALANX), Y, 0.0, 1.57),
        Joint(f"finger_end_r_joint{k + 2}", "fixed", link[3], f"finger_end_r_link{k + 2}", (0.0, 0.0, TIP)),
    )


HAND_JOINTS = THUMB_JOINTS + sum((_finger_joints(k) for k in range(4)), ())

_FINGER_MCP = Inertial(0.038804411, (0.005193401, -1.8163081e-05, 0.021115507),
                       (3.5249932e-06, 1.3641339e-08, -3.7662103e-07, 5.7921575e-06, 1.1534199e-09, 4.7126798e-06))
_FINGER_PIP = Inertial(0.0346897, (4.080555e-06, 0.00010146203, 0.024156485),
                       (5.4029785e-06, 5.4161055e-10, -8.5483833e-10, 5.0370173e-06, 1.1035638e-07, 2.2580703e-06))
_FINGER_DIP = Inertial(0.0346897, (4.080555e-06, 0.00010146203, 0.024156485),
                       (5.4029785e-06, 5.4161055e-10, -8.5483839e-10, 5.0370173e-06, 1.1035638e-07, 2.2580703e-06))
_FINGER_TIP = Inertial(0.013637201, (0.00071025085, 0.00047238408, 0.01809864),
                       (2.2324326e-06, 2.7310138e-09, -1.4362379e-07, 2.0188065e-06, 8.1499876e-08, 1.0786606e-06))

HAND_INERTIALS = {
    HAND_BASE: Inertial(0.30185182, (-0.0025954623, 0.0017926275, 0.062957652),
                        (0.00054241294, 9.2340981e-06, -2.4709097e-06, 0.00038933294, -1.674674e-06, 0.00021011567)),
    "finger_r_link1": Inertial(0.040868482, (0.023807543, 0.0013152378, 0.00046035452),
                               (2.8819304e-06, 1.1855237e-06, 4.4930159e-07, 9.4333399e-06, -9.2023407e-08, 9.6512629e-06)),
    "finger_r_link2": Inertial(0.011760611, (-0.0003566792, 0.013999343, 0.00035920711),
                               (1.3023455e-06, 5.349287e-08, -1.5067505e-09, 1.0556381e-06, 5.3427868e-08, 1.3024709e-06)),
    "finger_r_link3": Inertial(0.0346897, (-0.00010146203, 0.011343515, 4.080555e-06),
                               (5.0370173e-06, 1.1035638e-07, -5.4161055e-10, 2.2580703e-06, 8.5483839e-10, 5.4029785e-06)),
    "finger_r_link4": Inertial(0.043875236, (6.6604979e-05, 0.016824458, 0.00022398502),
                               (1.1160744e-05, -8.5593479e-09, -1.7171147e-09, 2.8079428e-06, -3.0446511e-07, 1.1343106e-05)),
}
for _k in range(4):
    for _i, _inertial in enumerate((_FINGER_MCP, _FINGER_PIP, _FINGER_DIP, _FINGER_TIP)):
        HAND_INERTIALS[f"finger_r_link{5 + 4 * _k + _i}"] = _inertial

FINGER_RADIUS = 0.0095     # HX5 phalanges are 19 mm thick (23 mm wide); 27 mm finger pitch
THUMB_RADIUS = 0.010
# Palm box: back face of the HX5 base unit to 1.5 mm below the thumb's q2 = 0 sweep plane
# (x = 0.0265 - THUMB_RADIUS), from the flange to just below the finger abduction joints.
PALM_BOX = Box((-0.00575, -0.0025, 0.0475), (0.02075, 0.0525, 0.0475))

HAND_GEOMETRY: dict[str, tuple[Capsule | Box, ...]] = {
    HAND_BASE: (PALM_BOX,),
    "finger_r_link1": (Capsule((0.0, 0.0, 0.0), (0.039, 0.0, 0.0), THUMB_RADIUS),),
    "finger_r_link2": (Capsule((0.0, 0.0, 0.0), (0.0, 0.028, 0.0), THUMB_RADIUS),),
    "finger_r_link3": (Capsule((0.0, 0.0, 0.0), (0.0, 0.0355, 0.0), THUMB_RADIUS),),
    "finger_r_link4": (Capsule((0.0, 0.0, 0.0), (0.0, THUMB_TIP, 0.0), THUMB_RADIUS),),
}
for _k in range(4):
    _n = 5 + 4 * _k
    HAND_GEOMETRY[f"finger_r_link{_n}"] = (Capsule((0.0, 0.0, 0.0), FINGER_FLEX_OFFSET, FINGER_RADIUS),)
    HAND_GEOMETRY[f"finger_r_link{_n + 1}"] = (Capsule((0.0, 0.0, 0.0), (0.0, 0.0, PHALANX), FINGER_RADIUS),)
    HAND_GEOMETRY[f"finger_r_link{_n + 2}"] = (Capsule((0.0, 0.0, 0.0), (0.0, 0.0, PHALANX), FINGER_RADIUS),)
    HAND_GEOMETRY[f"finger_r_link{_n + 3}"] = (Capsule((0.0, 0.0, 0.0), (0.0, 0.0, TIP), FINGER_RADIUS),)

MATERIALS = {"bgr_arm": (0.8, 0.8, 0.82, 1.0), "bgr_hand": (0.2, 0.2, 0.22, 1.0)}


# ----------------------------------------------------------------------------- writer


def _f(v: float) -> str:
    """A number as written in the URDF: 12 significant digits, no negative zero (deterministic)."""
    s = f"{float(v):.12g}"
    return "0" if s in ("-0", "0") else s


def _v(values) -> str:
    return " ".join(_f(v) for v in values)


def _capsule_pose(c: Capsule) -> tuple[tuple[float, float, float], tuple[float, float, float], float]:
    """Centre, rpy (z axis along a->b, yaw 0) and length of a capsule's cylinder part."""
    d = [bj - aj for aj, bj in zip(c.a, c.b)]
    length = math.sqrt(sum(x * x for x in d))
    dx, dy, dz = (x / length for x in d)
    # R = Ry(pitch) Rx(roll) maps z to (cos r sin p, -sin r, cos r cos p)
    roll = math.atan2(-dy, math.hypot(dx, dz))
    pitch = math.atan2(dx, dz)
    centre = tuple((aj + bj) / 2 for aj, bj in zip(c.a, c.b))
    return centre, (roll, pitch, 0.0), length


def _geometry_xml(shape: Capsule | Box) -> tuple[str, str]:
    """(origin element, geometry element) of one primitive."""
    if isinstance(shape, Box):
        origin = f'<origin xyz="{_v(shape.center)}" rpy="0 0 0"/>'
        return origin, f'<box size="{_v(2 * h for h in shape.half)}"/>'
    centre, rpy, length = _capsule_pose(shape)
    return (f'<origin xyz="{_v(centre)}" rpy="{_v(rpy)}"/>',
            f'<capsule radius="{_f(shape.radius)}" length="{_f(length)}"/>')


def _link_xml(name: str, inertial: Inertial | None, shapes: tuple, material: str) -> list[str]:
    out = [f'  <link name="{name}">']
    if inertial is None:
        inertial = Inertial(FRAME_MASS, (0.0, 0.0, 0.0), (FRAME_INERTIA, 0.0, 0.0, FRAME_INERTIA, 0.0, FRAME_INERTIA))
    ixx, ixy, ixz, iyy, iyz, izz = inertial.inertia
    out += [
        "    <inertial>",
        f'      <origin xyz="{_v(inertial.com)}" rpy="0 0 0"/>',
        f'      <mass value="{_f(inertial.mass)}"/>',
        f'      <inertia ixx="{_f(ixx)}" ixy="{_f(ixy)}" ixz="{_f(ixz)}" iyy="{_f(iyy)}" iyz="{_f(iyz)}" izz="{_f(izz)}"/>',
        "    </inertial>",
    ]
    for shape in shapes:
        origin, geometry = _geometry_xml(shape)
        out += ["    <visual>", f"      {origin}", f"      <geometry>{geometry}</geometry>",
                f'      <material name="{material}"/>', "    </visual>"]
        out += ["    <collision>", f"      {origin}", f"      <geometry>{geometry}</geometry>", "    </collision>"]
    out.append("  </link>")
    return out


def _joint_xml(j: Joint) -> list[str]:
    out = [f'  <joint name="{j.name}" type="{j.type}">',
           f'    <parent link="{j.parent}"/>',
           f'    <child link="{j.child}"/>',
           f'    <origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>']
    if j.type != "fixed":
        out.append(f'    <axis xyz="{_v(j.axis)}"/>')
        out.append(f'    <limit lower="{_f(j.lower)}" upper="{_f(j.upper)}" '
                   f'effort="{_f(j.effort)}" velocity="{_f(j.velocity)}"/>')
    out.append("  </joint>")
    return out


HEADER = ['<?xml version="1.0"?>',
          "<!-- Generated by `python -m bgr.robots.procedural`; do not edit by hand. -->",
          "<!-- Kinematics and inertials: Flexiv Rizon 4 and ROBOTIS HX5-D20 right hand (Apache-2.0). -->"]


def _part_urdf(robot: str, material: str, links: list[str], joints: tuple[Joint, ...], inertials: dict,
               geometry: dict) -> str:
    """One part's URDF text: its material, its links (in order), then its joints."""
    lines = HEADER + [f'<robot name="{robot}">', f'  <material name="{material}">',
                      f'    <color rgba="{_v(MATERIALS[material])}"/>', "  </material>"]
    for name in links:
        lines += _link_xml(name, inertials.get(name), geometry.get(name, ()), material)
    for j in joints:
        lines += _joint_xml(j)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def generate_arm_urdf() -> str:
    """The default arm part: Rizon 4 kinematics from base_link to the flange, primitive geometry."""
    links = ["base_link"] + [j.child for j in ARM_JOINTS]
    return _part_urdf("bgr_arm", "bgr_arm", links, ARM_JOINTS, ARM_INERTIALS, ARM_GEOMETRY)


def generate_hand_urdf() -> str:
    """The default hand part: HX5-D20 right hand kinematics rooted at its base (mounted on a flange by a YAML)."""
    links = [HAND_BASE] + [j.child for j in HAND_JOINTS]
    return _part_urdf("bgr_hand", "bgr_hand", links, HAND_JOINTS, HAND_INERTIALS, HAND_GEOMETRY)


def write_urdfs(arm: Path = ARM_OUTPUT, hand: Path = HAND_OUTPUT) -> tuple[Path, Path]:
    """Write the arm and hand part URDFs (default: robots/default/bgr_arm.urdf, bgr_hand.urdf)."""
    for path, text in ((arm, generate_arm_urdf()), (hand, generate_hand_urdf())):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return arm, hand


if __name__ == "__main__":
    print("wrote " + ", ".join(str(p) for p in write_urdfs()))

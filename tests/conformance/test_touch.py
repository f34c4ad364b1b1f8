"""Contacts on every engine: a sphere touching one fingertip sets that link's flag only, with the analytic normal.

The sphere is placed, with the robot held at home, on the continuation of the index finger's
distal capsule, 0.2 mm into its end cap, and gravity points along that line, toward the finger, so
the sphere rests on the fingertip (an unstable balance that holds for ~0.15 s; read after 0.044 s).
The suite's own URDF reader checks beforehand that every other hand collision shape and the table are
at least 5 mm away, so the expected flags are exact. Analytic normal: sphere on a sphere (the
capsule's cap), along the line of centres, from the hand into the object; analytic normal force: the
sphere's weight m g (static balance).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bgr.objects.spec import ObjectSpec
from bgr.scene import PhysicsSpec, SceneSpec, TableSpec

G = 9.81
TOUCH_LINK = "finger_r_link8"       # the index finger's distal link (its capsule ends at the fingertip)
RADIUS = 0.02
DEPTH = 2e-4
SETTLE = 11        # physics steps before reading
CLEAR = 5e-3
BALL = ObjectSpec("touch_ball", "sphere", (RADIUS,), mass=0.05)


def _base(robot) -> np.ndarray:
    t = np.eye(4)
    w, x, y, z = robot.mount_quat
    t[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    t[:3, 3] = robot.mount_pos
    return t


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


def shape_clearance(col, pose: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """Gap (m) between a sphere and one URDF collision primitive of a link at world pose `pose` (negative: overlap)."""
    rot = pose[:3, :3] @ col.rot
    c = pose[:3, :3] @ col.pos + pose[:3, 3]
    if col.kind in ("capsule", "cylinder"):     # a cylinder is bounded by the capsule over it: conservative
        a, b = c - rot[:, 2] * col.size[1], c + rot[:, 2] * col.size[1]
        return _segment_distance(centre, a, b) - col.size[0] - radius
    if col.kind == "sphere":
        return float(np.linalg.norm(centre - c)) - col.size[0] - radius
    local = rot.T @ (centre - c)
    outside = np.maximum(np.abs(local) - np.asarray(col.size), 0.0)
    return float(np.linalg.norm(outside)) - radius


def touch_geometry(robot, urdf):
    """Sphere centre (3,), analytic normal (3,) and the smallest gap to any other hand shape, at home."""
    poses = urdf.fk(dict(zip(robot.joint_names, robot.home.astype(float))), base=_base(robot))
    (cap,) = [c for c in urdf.collisions[TOUCH_LINK] if c.kind == "capsule"]
    pose = poses[TOUCH_LINK]
    rot = pose[:3, :3] @ cap.rot
    c = pose[:3, :3] @ cap.pos + pose[:3, 3]
    ends = [c - rot[:, 2] * cap.size[1], c + rot[:, 2] * cap.size[1]]
    # The distal end is the one farther from the link's joint (its frame origin).
    k = int(np.argmax([np.linalg.norm(e - pose[:3, 3]) for e in ends]))
    tip, other = ends[k], ends[1 - k]
    normal = (tip - other) / np.linalg.norm(tip - other)
    centre = tip + normal * (cap.size[0] + RADIUS - DEPTH)
    gaps = {link: min(shape_clearance(col, poses[link], centre, RADIUS) for col in cols)
            for link, cols in urdf.collisions.items() if cols and link != TOUCH_LINK}
    return centre, normal, gaps


def test_fingertip_touch_sets_one_flag_with_the_analytic_normal(backend_name, make, robot, urdf, measure):
    """Only the touched link's flag is set; normals within 10 deg of the line of centres; force = weight (10 %)."""
    assert TOUCH_LINK in robot.hand.contact_links, f"{TOUCH_LINK} is not a hand contact link"
    centre, normal, gaps = touch_geometry(robot, urdf)
    near = {k: round(v * 1e3, 2) for k, v in gaps.items() if v < CLEAR}
    assert not near, f"test geometry: other robot links within {CLEAR * 1e3} mm of the ball (mm): {near}"
    table = TableSpec()
    assert centre[2] - RADIUS - table.top_center[2] > CLEAR, "test geometry: the ball would touch the table"

    physics = PhysicsSpec(gravity=tuple(-G * normal))
    b = make(backend_name, SceneSpec(robot=robot, objects=(BALL,), table=table, physics=physics), 1)
    home = robot.home.astype(float)[None]
    b.reset([0], home, np.concatenate([centre, [1.0, 0.0, 0.0, 0.0]])[None])
    b.hold(home, SETTLE)
    flags = b.contact_flags()
    expect = np.array([link == TOUCH_LINK for link in robot.hand.contact_links])
    assert flags.shape == (1, len(expect)) and flags.dtype == bool
    got = [link for link, f in zip(robot.hand.contact_links, flags[0]) if f]
    assert np.array_equal(flags[0], expect), f"flags set on {got}, expected only {TOUCH_LINK}"

    con = b.contacts(0)
    assert len(con.points) >= 1, "contact flag set but contacts() returned no contact"
    links = {robot.hand.contact_links[int(i)] for i in con.link}
    assert links == {TOUCH_LINK}, f"contacts() on links {links}"
    cos = np.clip(con.normals @ normal, -1.0, 1.0)
    angle = np.degrees(np.arccos(cos))
    expected_point = centre - normal * (RADIUS - DEPTH / 2)
    point_err = np.linalg.norm(con.points - expected_point, axis=1).max()
    weight = BALL.mass * G
    force = float(con.forces @ (con.normals @ normal))      # along the line of centres
    measure("touch: normal angle (deg) / point err (mm) / force vs m g (N)",
            f"{angle.max():.2f} / {point_err * 1e3:.2f} / {force:.3f} vs {weight:.3f}")
    assert np.all(angle < 10.0), f"contact normals {angle.round(2)} deg from the line of centres (hand -> object)"
    assert np.all(con.forces >= 0.0), f"negative normal forces {con.forces}"
    assert abs(force - weight) < 0.1 * weight, f"normal force {force:.4f} N, the resting ball weighs {weight:.4f} N"
    assert point_err < 2e-3, f"contact point {point_err * 1e3:.2f} mm from the analytic touch point"
    assert not b.faults().any()


def test_a_near_miss_sets_no_flag(backend_name, make, robot, urdf):
    """The same ball 1 mm off the fingertip, in zero gravity: no flag, no contact (speculative points do not count)."""
    centre, normal, _ = touch_geometry(robot, urdf)
    gap = 1e-3
    ball = centre + normal * (DEPTH + gap)
    physics = PhysicsSpec(gravity=(0.0, 0.0, 0.0))
    b = make(backend_name, SceneSpec(robot=robot, objects=(BALL,), physics=physics), 1)
    home = robot.home.astype(float)[None]
    b.reset([0], home, np.concatenate([ball, [1.0, 0.0, 0.0, 0.0]])[None])
    b.hold(home, SETTLE)
    flags = b.contact_flags()[0]
    got = [link for link, f in zip(robot.hand.contact_links, flags) if f]
    assert not got, f"flags set on {got} with the ball {gap * 1e3} mm away from the fingertip"
    assert len(b.contacts(0).points) == 0, "contacts() reports a contact across a 1 mm gap"
    moved = np.linalg.norm(b.object_state()[0][0, :3] - ball)
    assert moved < 1e-6, f"the untouched ball moved {moved * 1e3:.4f} mm"

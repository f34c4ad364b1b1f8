"""Compound objects (several convex parts, one density) on every engine, against closed forms written here.

The three test objects are made of boxes and cylinders (a rotated cylinder; a mesh file of a box,
turned and offset, in a scaled compound), so their mass properties follow by hand: part masses
by volume, the centre of mass as the mass-weighted mean, the inertia as the parts' own moments
plus the parallel-axis terms. Nothing here calls bgr.objects.mesh.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bgr.objects.spec import ObjectPart, ObjectSpec
from bgr.scene import PhysicsSpec, SceneSpec, TableSpec
from scene_helpers import drop_and_rest, no_joints, object_poses, tilt_deg

# ----------------------------------------------------------------------------- the objects

# A mug: an upright cylinder (r 4 cm, half height 4.5 cm) and a box handle touching its side.
MUG_R, MUG_H = 0.04, 0.045
HANDLE = (0.01, 0.006, 0.03)            # half extents, centre at x = MUG_R + HANDLE[0]
MUG = ObjectSpec("c_mug", "compound", (1.0,), mass=0.3, friction=0.8, parts=(
    ObjectPart("cylinder", (MUG_R, MUG_H)),
    ObjectPart("box", HANDLE, pos=(MUG_R + HANDLE[0], 0.0, 0.0))))

# A hammer lying on the table: a cylinder handle along x (the part turned 90 deg about y) and a box head
# at its +x end, as high as the handle is thick, so it lies flat on both.
HAM_R, HAM_L = 0.012, 0.08              # handle radius, half length
HEAD = (0.015, 0.03, HAM_R)
Y90 = (math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0)
HAMMER = ObjectSpec("c_hammer", "compound", (1.0,), mass=0.25, parts=(
    ObjectPart("cylinder", (HAM_R, HAM_L), quat=Y90),
    ObjectPart("box", HEAD, pos=(HAM_L + HEAD[0], 0.0, 0.0))))

# A stack, scaled by 1.25: a box given as a mesh file (half extents 2 x 1 x 3 cm), turned 90 deg about x
# (so 2 x 3 x 1 cm) and offset, with a box standing on it.
STACK_SCALE = 1.25
MESH_BOX = (0.02, 0.01, 0.03)           # in the file
MESH_POS = (0.005, 0.0, -0.01)          # its centre in the object frame (scale 1)
X90 = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)
TOP = (0.01, 0.008, 0.015)


@pytest.fixture(scope="module")
def stack(tmp_path_factory) -> ObjectSpec:
    path = tmp_path_factory.mktemp("compound") / "box.obj"
    a, b, c = MESH_BOX
    corners = [(x, y, z) for x in (-a, a) for y in (-b, b) for z in (-c, c)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = [f"v {x} {y} {z}" for x, y, z in corners] + [f"f {i + 1} {j + 1} {m + 1}\nf {j + 1} {k + 1} {m + 1}"
                                                        for i, j, k, m in quads]
    path.write_text("\n".join(lines) + "\n")
    return ObjectSpec("c_stack", "compound", (STACK_SCALE,), mass=0.15, parts=(
        ObjectPart("mesh", (1.0,), pos=MESH_POS, quat=X90, mesh_file=path),
        ObjectPart("box", TOP, pos=(0.0, 0.0, TOP[2]))))


def _box(m, h):
    """Mass, moments about its centre (axes x, y, z) of a solid box with half extents h."""
    a, b, c = h
    return np.array([b * b + c * c, a * a + c * c, a * a + b * b]) * m / 3.0


def _cyl(m, r, h):
    """Moments (x, y, z) of a solid cylinder along z, radius r, half length h."""
    t = m * (3 * r * r + 4 * h * h) / 12.0
    return np.array([t, t, m * r * r / 2.0])


def _combine(parts):
    """(mass, com, principal moments about the com) of parts [(m, centre, own moments about axes x, y, z)].

    Parallel-axis theorem: I = sum(diag(own) + m (|d|^2 E - d d^T)), d = centre - com; the principal
    moments are its eigenvalues (products of inertia appear where d has two nonzero components).
    """
    m = sum(p[0] for p in parts)
    com = sum(p[0] * np.asarray(p[1], dtype=float) for p in parts) / m
    tensor = np.zeros((3, 3))
    for mi, c, own in parts:
        d = np.asarray(c, dtype=float) - com
        tensor += np.diag(own) + mi * ((d @ d) * np.eye(3) - np.outer(d, d))
    return m, com, np.linalg.eigvalsh(tensor)


def expected_mass_properties(name: str) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass (object frame) and principal moments (ascending) by hand."""
    if name == "c_mug":
        vc, vh = math.pi * MUG_R**2 * 2 * MUG_H, 8 * np.prod(HANDLE)
        rho = MUG.mass / (vc + vh)
        return _combine([(rho * vc, (0, 0, 0), _cyl(rho * vc, MUG_R, MUG_H)),
                         (rho * vh, (MUG_R + HANDLE[0], 0, 0), _box(rho * vh, HANDLE))])
    if name == "c_hammer":
        vc, vh = math.pi * HAM_R**2 * 2 * HAM_L, 8 * np.prod(HEAD)
        rho = HAMMER.mass / (vc + vh)
        axis_z = _cyl(rho * vc, HAM_R, HAM_L)
        along_x = np.array([axis_z[2], axis_z[0], axis_z[1]])     # the handle's axis is x
        return _combine([(rho * vc, (0, 0, 0), along_x), (rho * vh, (HAM_L + HEAD[0], 0, 0), _box(rho * vh, HEAD))])
    if name == "c_stack":
        s = STACK_SCALE
        turned = np.array([MESH_BOX[0], MESH_BOX[2], MESH_BOX[1]]) * s     # x90 swaps y and z
        top = np.array(TOP) * s
        vm, vt = 8 * np.prod(turned), 8 * np.prod(top)
        rho = 0.15 / (vm + vt)
        return _combine([(rho * vm, np.array(MESH_POS) * s, _box(rho * vm, turned)),
                         (rho * vt, (0, 0, TOP[2] * s), _box(rho * vt, top))])
    raise KeyError(name)


# Resting as built (z up), the origin sits this high above the table: the lowest part's bottom.
REST_HEIGHT = {"c_mug": MUG_H, "c_hammer": HAM_R, "c_stack": (MESH_BOX[1] - MESH_POS[2]) * STACK_SCALE}


def _qmul(a, b) -> np.ndarray:
    """Hamilton product of wxyz quaternions: the rotation b, then a."""
    aw, av, bw, bv = a[0], np.asarray(a[1:]), b[0], np.asarray(b[1:])
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])


# ----------------------------------------------------------------------------- mass properties


def test_compound_mass_and_inertia_read_back_equal_the_hand_closed_forms(backend_name, make, measure, stack):
    """object_mass / object_inertia of mug, hammer (rotated part) and scaled stack (mesh part) = parallel-axis sums."""
    objs = (MUG, HAMMER, stack)
    b = make(backend_name, SceneSpec(robot=None, objects=objs), 3)
    mass, inertia = b.object_mass(), b.object_inertia()
    errs = []
    for i, o in enumerate(objs):
        m, _, moments = expected_mass_properties(o.name)
        np.testing.assert_allclose(mass[i], m, rtol=1e-5, err_msg=o.name)
        np.testing.assert_allclose(np.sort(inertia[i]), np.sort(moments), rtol=1e-4, err_msg=o.name)
        errs.append(np.abs(np.sort(inertia[i]) - np.sort(moments)).max() / moments.max())
    measure("compound inertia max rel err (3 compounds)", f"{max(errs):.1e}")
    # Rescaling a compound: mass with s^3, inertia with s^5.
    b.set_object([0], [0], scale=[1.2])
    m, _, moments = expected_mass_properties("c_mug")
    np.testing.assert_allclose(b.object_mass()[0], m * 1.2**3, rtol=1e-5)
    np.testing.assert_allclose(np.sort(b.object_inertia()[0]), np.sort(moments) * 1.2**5, rtol=1e-4)


def test_compound_spins_about_its_hand_computed_centre_of_mass(backend_name, make, measure):
    """Zero gravity, the hammer spun about its z principal axis through the closed-form com: the com stays put.

    The kick gives the origin the velocity w x (origin - com), i.e. the com is at rest; a free body
    then turns about that point at constant w (z is the axis of largest inertia: stable). An
    engine with the com elsewhere by d would move the closed-form com by 2 d sin(angle / 2) (1.1 d
    here), principal axes elsewhere would make w wobble. MuJoCo integrates the free joint at the
    body origin, whose circle about the com then widens by r w^2 dt t / 2 (0.26 mm here, linear in dt);
    Bullet and PhysX integrate the com itself.
    """
    _, com, _ = expected_mass_properties("c_hammer")
    b = make(backend_name, SceneSpec(robot=None, objects=(HAMMER,), physics=PhysicsSpec(gravity=(0.0, 0.0, 0.0))), 1)
    start = object_poses([(0.5, 0.0, 0.4)])
    b.reset([0], no_joints(1), start)
    w = np.array([0.0, 0.0, 3.0])
    b.apply_object_velocity([0], np.concatenate([np.cross(w, -com), w])[None])
    b.hold(no_joints(1), 100)                 # 0.4 s: 1.2 rad
    pose, vel = b.object_state()
    wq, x, y, z = pose[0, 3:]
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - wq * z), 2 * (x * z + wq * y)],
                    [2 * (x * y + wq * z), 1 - 2 * (x * x + z * z), 2 * (y * z - wq * x)],
                    [2 * (x * z - wq * y), 2 * (y * z + wq * x), 1 - 2 * (x * x + y * y)]])
    drift = np.linalg.norm(pose[0, :3] + rot @ com - (start[0, :3] + com))
    angle = 2.0 * math.atan2(z, wq)
    t = 100 * b.dt
    bound = np.linalg.norm(com[:2]) * float(w @ w) * b.dt * t / 2 + 2e-4       # MuJoCo's origin-integration drift + 0.2 mm
    measure("compound spin: com drift (mm) / angle (rad, 1.2 expected) / |w - w0|", f"{drift * 1e3:.3f} / {angle:.3f} / "
            f"{np.abs(vel[0, 3:] - w).max():.1e}")
    assert drift < bound, f"the closed-form com moved {drift * 1e3:.3f} mm during a free spin about it"
    assert abs(angle - 1.2) < 0.01, f"turned {angle:.4f} rad in 0.4 s at 3 rad/s"
    np.testing.assert_allclose(vel[0, 3:], w, atol=1e-3)
    assert not b.faults().any()


# ----------------------------------------------------------------------------- resting


def test_dropped_compounds_rest_at_the_height_of_their_lowest_part(backend_name, make, measure, stack):
    """Mug upright, hammer flat on handle and head, stack on its turned mesh box: origin at the hand rest height (2 mm)."""
    objs = (MUG, HAMMER, stack)
    table = TableSpec()
    b = make(backend_name, SceneSpec(robot=None, objects=objs, table=table), 3)
    xy = [(0.4 + 0.15 * i, -0.2 + 0.2 * i) for i in range(3)]
    err, pose, vel = drop_and_rest(b, objs, xy, REST_HEIGHT, table.top_center[2], lift=0.015)   # 1.5 s
    measure("compound rest height err (mm) mug/hammer/stack", " / ".join(f"{v * 1e3:+.2f}" for v in err.values()))
    assert not b.faults().any()
    for i, o in enumerate(objs):
        assert abs(err[o.name]) < 2e-3, f"{o.name}: rests {err[o.name] * 1e3:+.2f} mm from the hand rest height"
        assert np.linalg.norm(vel[i, :3]) < 5e-3, f"{o.name}: still moving at {vel[i, :3]} m/s"
        assert tilt_deg(pose[i, 3:]) < 1.0, f"{o.name}: tilted, quat {pose[i, 3:]}"


# PhysX's TGS solver lets a multi-shape body whose shapes carry unequal loads creep (it yaws and slides
# down an incline below atan(mu); PGS holds it): docs/engines.md, "Compound objects". Measured, not asserted.
HOLDS_UNEVEN_PATCHES = {"mujoco": True, "pybullet": True, "sapien": False, "mujoco_warp": True}


def _incline(make, backend_name: str, offset_deg: float, mu: float, across: bool) -> tuple[float, float, float]:
    """(m slid downhill in 1 s after a 0.2 s settle, fitted acceleration, pitch) of the hammer on a pitched table.

    Handle along the slope (head downhill), or across it (turned 90 deg about the table normal).
    """
    pitch = math.atan(mu) + math.radians(offset_deg)
    table = TableSpec(pitch=pitch)
    b = make(backend_name, SceneSpec(robot=None, objects=(HAMMER,), table=table), 1)
    b.set_object_friction([0], [mu])
    n = np.array([math.sin(pitch), 0.0, math.cos(pitch)])
    down = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    q = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    if across:
        q = _qmul(q, np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]))
    pos = np.asarray(table.top_center) - 0.2 * down + (HAM_R + 1e-4) * n
    b.reset([0], no_joints(1), object_poses([pos], q))
    b.hold(no_joints(1), 50)
    s = [float(b.object_state()[0][0, :3] @ down)]
    for _ in range(25):
        b.hold(no_joints(1), 10)
        s.append(float(b.object_state()[0][0, :3] @ down))
    assert not b.faults().any()
    t = np.arange(len(s)) * 10 * b.dt
    return s[-1] - s[0], 2.0 * float(np.polyfit(t, s, 2)[0]), pitch


def test_friction_acts_on_every_part(backend_name, make, measure):
    """The hammer (both parts on the table) holds at atan(mu) - 3 deg and slides at + 3 deg with g (sin - mu cos).

    The friction is set at run time (set_object_friction); a part keeping another friction would
    change the onset or the sliding acceleration. Lying across the slope (the parts' loads then differ
    along the slope's level line) it must hold as well.
    """
    mu = 0.4
    held = _incline(make, backend_name, -3.0, mu, across=False)[0]
    slid, acc, pitch = _incline(make, backend_name, 3.0, mu, across=False)
    across = _incline(make, backend_name, -3.0, mu, across=True)[0]
    coulomb = 9.81 * (math.sin(pitch) - mu * math.cos(pitch))
    measure("compound incline mu=0.4: mm slid at -3 deg along / across the slope; accel at +3 deg (Coulomb)",
            f"{held * 1e3:.2f} / {across * 1e3:.2f}; {acc:.3f} ({coulomb:.3f}) m/s^2")
    assert held < 1e-3, f"slid {held * 1e3:.2f} mm at atan(mu) - 3 deg"
    assert slid > 5e-3 and abs(acc - coulomb) < 0.05 * coulomb, f"accelerates at {acc:.3f}, Coulomb {coulomb:.3f}"
    if HOLDS_UNEVEN_PATCHES[backend_name]:
        assert across < 1e-3, f"lying across the slope it slid {across * 1e3:.2f} mm at atan(mu) - 3 deg"


# ----------------------------------------------------------------------------- contacts


def test_touch_on_the_secondary_part_sets_the_right_flag_and_normal(backend_name, make, robot, urdf, measure):
    """A two-sphere compound whose second part rests on the index fingertip: that link's flag only, analytic normal.

    Same geometry as test_touch (gravity along the line of centres, toward the finger), with the
    object's first part, a 1.5 cm sphere, 6 cm further out on that line (the com stays on it, so
    the balance holds as long as the single ball's); the normal force is the whole object's weight.
    """
    from test_touch import CLEAR, DEPTH, RADIUS, SETTLE, TOUCH_LINK, _base, shape_clearance, touch_geometry

    centre, normal, gaps = touch_geometry(robot, urdf)     # gaps of the touching part to every other link
    far = centre + 0.06 * normal
    poses = urdf.fk(dict(zip(robot.joint_names, robot.home.astype(float))), base=_base(robot))
    far_gap = min(shape_clearance(c, poses[link], far, 0.015) for link, cols in urdf.collisions.items() for c in cols)
    near = {k: v for k, v in gaps.items() if v < CLEAR}
    assert not near and far_gap > CLEAR, f"test geometry: parts too close to other links ({near}, far part {far_gap})"
    table = TableSpec()
    assert min(centre[2] - RADIUS, far[2] - 0.015) - table.top_center[2] > CLEAR, "test geometry: would touch the table"

    obj = ObjectSpec("c_dumbbell", "compound", (1.0,), mass=0.05, parts=(
        ObjectPart("sphere", (0.015,), pos=tuple(0.06 * normal)),
        ObjectPart("sphere", (RADIUS,))))
    physics = PhysicsSpec(gravity=tuple(-9.81 * normal))
    b = make(backend_name, SceneSpec(robot=robot, objects=(obj,), table=table, physics=physics), 1)
    home = robot.home.astype(float)[None]
    b.reset([0], home, np.concatenate([centre, [1.0, 0.0, 0.0, 0.0]])[None])
    b.hold(home, SETTLE)
    flags = b.contact_flags()[0]
    got = [link for link, f in zip(robot.hand.contact_links, flags) if f]
    assert got == [TOUCH_LINK], f"flags set on {got}, expected only {TOUCH_LINK}"
    con = b.contacts(0)
    assert len(con.points) >= 1 and {robot.hand.contact_links[int(i)] for i in con.link} == {TOUCH_LINK}
    angle = np.degrees(np.arccos(np.clip(con.normals @ normal, -1.0, 1.0)))
    point_err = np.linalg.norm(con.points - (centre - normal * (RADIUS - DEPTH / 2)), axis=1).max()
    force = float(con.forces @ (con.normals @ normal))
    weight = obj.mass * 9.81
    measure("compound touch (2nd part): normal deg / point mm / force vs m g (N)",
            f"{angle.max():.2f} / {point_err * 1e3:.2f} / {force:.3f} vs {weight:.3f}")
    assert np.all(angle < 10.0), f"contact normals {angle.round(2)} deg from the line of centres"
    assert point_err < 2e-3, f"contact point {point_err * 1e3:.2f} mm from the touch point on the second part"
    assert abs(force - weight) < 0.1 * weight, f"normal force {force:.4f} N, the object weighs {weight:.4f} N"
    assert not b.faults().any()

"""Hand-object contacts and robot self-contacts read from one world's MjModel and MjData (after a forward pass).

Shared by the MuJoCo backend and the MuJoCo Warp backend (which copies a world's data into an MjData).
"""

from __future__ import annotations

import mujoco
import numpy as np

from bgr.backends.base import Contacts, SelfContact
from bgr.backends.mujoco.scene import SceneLayout


def hand_object_contacts(m: mujoco.MjModel, d: mujoco.MjData, layout: SceneLayout) -> Contacts:
    """Every contact between a hand contact link and the object: point, normal (hand -> object), normal force."""
    link_of_body = {int(b): k for k, b in enumerate(layout.contact_bodies)}
    pts, nrm, frc, lnk = [], [], [], []
    f6 = np.zeros(6)
    for c in range(d.ncon):
        con = d.contact[c]
        b1, b2 = int(m.geom_bodyid[con.geom1]), int(m.geom_bodyid[con.geom2])
        if b2 == layout.object_body and b1 in link_of_body:
            sign, link = 1.0, link_of_body[b1]
        elif b1 == layout.object_body and b2 in link_of_body:
            sign, link = -1.0, link_of_body[b2]
        else:
            continue
        mujoco.mj_contactForce(m, d, c, f6)
        pts.append(np.array(con.pos))
        nrm.append(sign * np.array(con.frame[:3]))   # frame row 0: normal from geom1 to geom2
        frc.append(max(f6[0], 0.0))
        lnk.append(link)
    if not pts:
        return Contacts(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64))
    return Contacts(np.array(pts), np.array(nrm), np.array(frc), np.array(lnk, dtype=np.int64))


def robot_self_contacts(m: mujoco.MjModel, d: mujoco.MjData, layout: SceneLayout) -> tuple[SelfContact, ...]:
    """Penetrating contacts (dist < 0) between two robot links."""
    robot = set(layout.robot_bodies.tolist())
    out = []
    for c in range(d.ncon):
        con = d.contact[c]
        b1, b2 = int(m.geom_bodyid[con.geom1]), int(m.geom_bodyid[con.geom2])
        if b1 in robot and b2 in robot and con.dist < 0:
            out.append(SelfContact(m.body(b1).name, m.body(b2).name, float(con.dist)))
    return tuple(out)

"""Palm compliance of a robot at home (J Kp^-1 J^T, palm frame) and the arm kp that matches another robot's.

The shipped hand policies were trained on the default arm: when the fingers push on the table or the
object, the palm yields by this compliance, and a policy expects the yield it was trained with. A
stiffer arm (the UR5 at the default's gains: half the default's compliance across the palm) keeps the
palm where the default's would have slid toward the object. `matched_kp` chooses per-joint kp whose
palm compliance is closest to the reference robot's (non-negative least squares over the joint
compliances 1/kp, rotational rows scaled by ROTATION_LEVER); a joint it would make rigid keeps its kp.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from bgr.kinematics import palm_chain
from bgr.robot.spec import RobotSpec

ROTATION_LEVER = 0.1     # m: a rotational compliance (rad/N m) is weighed as this lever's translation
KP_BOUNDS = (10.0, 2000.0)   # N m/rad: suggested kp are clipped to this range


def palm_jacobian(spec: RobotSpec) -> np.ndarray:
    """(6, n) Jacobian of the palm frame at home, linear rows then angular, in the palm frame."""
    T, J = palm_chain(spec).fk_and_jacobian(spec.arm_home[None])
    R = T[0, :3, :3]
    return np.vstack([R.T @ J[0, :3], R.T @ J[0, 3:]])


def palm_compliance(spec: RobotSpec, kp=None) -> np.ndarray:
    """(6, 6) palm compliance at home J diag(1/kp) J^T in the palm frame (m/N, rad/N m); kp default: the YAML's."""
    J = palm_jacobian(spec)
    kp = np.asarray(spec.arm.kp if kp is None else kp, dtype=float)
    return J @ np.diag(1.0 / kp) @ J.T


def matched_kp(spec: RobotSpec, reference: RobotSpec) -> np.ndarray:
    """Arm kp of `spec` whose palm compliance at home is closest to `reference`'s (clipped to KP_BOUNDS)."""
    W = np.diag([1.0, 1.0, 1.0, ROTATION_LEVER, ROTATION_LEVER, ROTATION_LEVER])
    iu = np.triu_indices(6)
    J = W @ palm_jacobian(spec)
    A = np.stack([np.outer(J[:, i], J[:, i])[iu] for i in range(J.shape[1])], axis=1)
    b = (W @ palm_compliance(reference) @ W)[iu]
    x, _ = nnls(A, b)
    own = np.asarray(spec.arm.kp, dtype=float)
    with np.errstate(divide="ignore"):          # a joint the fit wants rigid (x = 0) keeps its own kp
        return np.clip(np.where(x > 0, 1.0 / np.where(x > 0, x, 1.0), own), *KP_BOUNDS)

"""Pure controllers of the paper: velocity field (Eq. 4), bounded twist, DLS IK, PD (Eq. 5), synergy (Eq. 1)."""

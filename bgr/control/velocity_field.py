"""The hand's velocity-field command (paper Eq. 4), integrated from the previous command.

The command advances toward the target at v_max and slows down linearly within distance d.
It is integrated from the previous COMMAND, never the measured position, so a finger stopped by
contact keeps a tracking error that the PD servo turns into grip force.
numpy arrays or torch tensors in, the same kind out (bgr.arrays.namespace).
"""

from __future__ import annotations

import numpy as np

from bgr.arrays import namespace
from bgr.control._shapes import as_batch, per_world


def command_rate(q_tgt, q_cmd, v_max, d) -> np.ndarray:
    """Eq. 4: qd_cmd = v_max (q_tgt - q_cmd) / d if |q_tgt - q_cmd| <= d, else v_max sgn(q_tgt - q_cmd).

    q_tgt, q_cmd: (N, n). v_max >= 0 and d > 0: scalar, (N,) per world, or (N, n) / (1, n).
    """
    q_tgt = as_batch(q_tgt, "command_rate(q_tgt)")
    q_cmd = as_batch(q_cmd, "command_rate(q_cmd)")
    if q_tgt.shape != q_cmd.shape:
        raise ValueError(f"command_rate: q_tgt {q_tgt.shape} and q_cmd {q_cmd.shape} differ")
    xp = namespace(q_tgt, q_cmd)
    N, n = q_tgt.shape
    v_max = per_world(v_max, N, n, "command_rate(v_max)", like=q_cmd)
    d = per_world(d, N, n, "command_rate(d)", like=q_cmd)
    if xp.any(v_max < 0):
        raise ValueError("command_rate(v_max): must be >= 0")
    if xp.any(d <= 0):
        raise ValueError("command_rate(d): slow-down distance must be > 0")
    # clip(delta / d, -1, 1) is exactly the two cases of Eq. 4.
    return v_max * xp.clip((q_tgt - q_cmd) / d, -1.0, 1.0)


def integrate_command(q_cmd0, q_tgt, v_max, d, dt: float, nstep: int) -> tuple[np.ndarray, np.ndarray]:
    """Command sequence for nstep physics steps: q_cmd_{k+1} = q_cmd_k + qd_cmd_k dt (Euler, as in the paper).

    Returns (q_cmd_seq, qd_cmd_seq), both (N, nstep, n): element k is the command applied during
    physics step k, i.e. q_cmd after k+1 updates, and the rate qd_cmd_k that produced it.
    q_cmd_seq[:, -1] is the previous command of the next policy step.
    One step never passes the target: if v_max dt > d, Euler would overshoot in the linear zone,
    so the step is limited to the remaining distance (identical to Eq. 4 whenever v_max dt <= d).
    """
    q_cmd = as_batch(q_cmd0, "integrate_command(q_cmd0)")
    q_tgt = as_batch(q_tgt, "integrate_command(q_tgt)")
    xp = namespace(q_cmd, q_tgt)
    if not (dt > 0):
        raise ValueError(f"integrate_command(dt): must be > 0, got {dt}")
    if int(nstep) != nstep or nstep < 1:
        raise ValueError(f"integrate_command(nstep): must be a positive integer, got {nstep}")
    N, n = q_cmd.shape
    command_rate(q_tgt, q_cmd, v_max, d)                 # validates shapes and parameters once
    v_max = per_world(v_max, N, n, "integrate_command(v_max)", like=q_cmd)
    d = per_world(d, N, n, "integrate_command(d)", like=q_cmd)
    # Time-major rows (each step's row contiguous) and maximum/minimum, which are clip's arithmetic
    # without its per-call overhead: the same numbers, at about half the cost.
    q_seq, steps = [], []
    for _ in range(int(nstep)):
        delta = q_tgt - q_cmd
        rate = v_max * xp.minimum(xp.maximum(delta / d, -1.0), 1.0)      # Eq. 4, as in command_rate
        remaining = xp.abs(delta)
        steps.append(xp.minimum(xp.maximum(rate * dt, -remaining), remaining))
        q_cmd = q_cmd + steps[-1]
        q_seq.append(q_cmd)
    return xp.permute_dims(xp.stack(q_seq), (1, 0, 2)), xp.permute_dims(xp.stack(steps) / dt, (1, 0, 2))

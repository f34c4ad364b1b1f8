"""The env's tensor path against its numpy path: the same pure functions, run on torch tensors (bgr.arrays).

Two kinds of check. (1) Per function, numpy arrays against CPU tensors of the same float64 inputs: functions
made of elementwise arithmetic, comparisons, clips and selections are equal bit for bit with torch's own
kernels; those that go through a BLAS product, the LAPACK solve or a libm function (sin, cos, atan2, sqrt)
differ by a few ulp, because the two libraries' CPU builds round those differently (numpy: OpenBLAS with
FMA and glibc; torch: MKL / its own loops and SLEEF vector code), so they are bounded by the measured
difference and are equal bit for bit under `bgr.arrays.numpy_kernels`. (2) Rollouts of the env with the
MuJoCo backend handing out tensors (tests/_support/tensor_backend.py) under `numpy_kernels`: observations,
rewards, done flags and every command sent to the physics equal the numpy path's bit for bit, resets
included. Without pinning those kernels a rollout cannot be compared exactly: a 2e-16 difference in the
arm command grows through the contact dynamics to a different contact set within ~20 policy steps
(docs/architecture.md, "Arrays and devices").
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import step_mdp

from bgr import geometry as geo
from bgr.arrays import namespace, numpy_kernels
from bgr.control import ik, twist, velocity_field
from bgr.control.lowlevel import ARM_QD_MAX
from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.hand import targets
from bgr.hand.history import JointHistory
from bgr.kinematics import palm_chain
from bgr.robot.loader import load_robot
from bgr.tasks.grasp_lift import rewards, terminations
from bgr.tasks.perturbations import Perturbation
from _support.tensor_backend import TensorBackend

N = 8
EPS = np.finfo(np.float64).eps
ROBOT = load_robot("default")
CHAIN = palm_chain(ROBOT)


def _t(x):
    return torch.from_numpy(np.array(x))


def _np(x):
    if isinstance(x, tuple):
        return tuple(_np(v) for v in x)
    assert isinstance(x, torch.Tensor), f"the tensor path returned {type(x).__name__}, not a tensor"
    return x.numpy()


def _inputs(seed=0):
    rng = np.random.default_rng(seed)
    q_arm = ROBOT.arm_home[None] + 0.3 * rng.normal(size=(N, CHAIN.dof))
    T, J = CHAIN.fk_and_jacobian(q_arm)
    palm = geo.mat_to_pose(T)
    target = palm + np.concatenate([0.05 * rng.normal(size=(N, 3)), 0.1 * rng.normal(size=(N, 4))], axis=1)
    target[:, 3:] = geo.quat_normalize(target[:, 3:])
    hand = ROBOT.hand
    return dict(rng=rng, q_arm=q_arm, J=J, palm=palm, target=target, hand=hand,
                quat=rng.normal(size=(N, 4)), vec=rng.normal(size=(N, 3)),
                raw=rng.uniform(-1.2, 1.2, size=(N, hand.group.dof)), engage=rng.random(N) > 0.4,
                h0=rng.uniform(hand.group.lower, hand.group.upper, size=(N, hand.group.dof)),
                vmax=rng.uniform(1.0, 3.0, size=N))


def _elementwise(d):
    """Functions of elementwise arithmetic only: (name, numpy call, tensor call)."""
    lo, hi = ROBOT.arm.lower, ROBOT.arm.upper
    qd = d["rng"].normal(size=(N, CHAIN.dof))
    hand = d["hand"]
    cases = {
        "quat_conj": lambda x: geo.quat_conj(x(d["quat"])),
        "quat_mul": lambda x: geo.quat_mul(x(d["quat"]), x(d["quat"][::-1])),
        "clip_velocity": lambda x: ik.clip_velocity(x(qd), ARM_QD_MAX),
        "arm_command_sequence": lambda x: ik.arm_command_sequence(x(d["q_arm"]), x(qd), 0.004, 21, lo, hi, ARM_QD_MAX),
        "command_rate (Eq. 4)": lambda x: velocity_field.command_rate(x(d["raw"]), x(d["h0"]), x(d["vmax"]), 0.1),
        "integrate_command (Eq. 4)": lambda x: velocity_field.integrate_command(x(d["h0"]), x(d["raw"]), x(d["vmax"]),
                                                                               hand.slow_down_distance, 0.004, 21),
        "split + score": lambda x: targets.score_from_action(targets.split_action(x(d["raw"]), hand.group.dof - 1)[1]),
        "hand_targets (no synergy)": lambda x: targets.hand_targets(x(d["raw"]), x(d["engage"]), hand.group.lower,
                                                                    hand.group.upper, hand.pregrasp, None, 0.5),
        "height": lambda x: rewards.height(x(d["vec"][:, 2]), x(d["vec"][:, 1]), 0.1),
        "fell": lambda x: terminations.fell(x(d["vec"][:, 2]), 0.3, -0.1),
        "total": lambda x: rewards.total({"a": x(d["vec"][:, 0]), "b": x(d["vec"][:, 1])}, {"a": 0.5, "b": 2.0}, 0.084,
                                         x(d["engage"])),
    }
    return cases


def _kernel_dependent(d):
    """Functions that go through a BLAS product, the LAPACK solve or a libm function: (name -> call)."""
    hand = d["hand"]
    cases = {
        "quat_to_mat (sqrt)": lambda x: geo.quat_to_mat(x(d["quat"])),
        "quat_to_rotvec (atan2)": lambda x: geo.quat_to_rotvec(x(d["quat"])),
        "rotvec_exp (sin, cos)": lambda x: geo.rotvec_exp(x(d["vec"])),
        "quat_apply (einsum)": lambda x: geo.quat_apply(x(d["quat"]), x(d["vec"])),
        "fk (matmul)": lambda x: CHAIN.fk(x(d["q_arm"])),
        "fk_and_jacobian": lambda x: CHAIN.fk_and_jacobian(x(d["q_arm"])),
        "mat_to_pose": lambda x: geo.mat_to_pose(CHAIN.fk(x(d["q_arm"]))),
        "pose_error + bounded_twist": lambda x: twist.bounded_twist(twist.pose_error(x(d["palm"]), x(d["target"])),
                                                                    0.3, 1.0, 0.05, 0.3),
        "dls_ik (solve)": lambda x: ik.dls_ik(x(d["J"]), x(d["target"][:, :6] - d["palm"][:, :6]), 0.05),
        "hand_targets (Eq. 1, synergy)": lambda x: targets.hand_targets(x(d["raw"]), x(d["engage"]), hand.group.lower,
                                                                        hand.group.upper, hand.pregrasp, hand.synergy,
                                                                        0.5),
        "coverage (dot)": lambda x: rewards.coverage(x(d["raw"][:, :5] > 0), np.linspace(0.5, 1.5, 5)),
        "hold (norm)": lambda x: rewards.hold(x(d["vec"]), x(d["vec"][::-1]), 1.5),
    }
    return cases


def _equal(a, b):
    a, b = (a, b) if isinstance(a, tuple) else ((a,), (b,))
    return all(np.array_equal(u, v) for u, v in zip(a, b))


def _max_rel(a, b):
    a, b = (a, b) if isinstance(a, tuple) else ((a,), (b,))
    return max(float(np.max(np.abs(u - v) / np.maximum(np.abs(u), 1.0))) if u.size else 0.0 for u, v in zip(a, b))


@pytest.mark.parametrize("seed", [0, 1])
def test_elementwise_functions_are_bit_identical_on_tensors(seed):
    d = _inputs(seed)
    for name, call in _elementwise(d).items():
        assert _equal(call(np.asarray), _np(call(_t))), name


@pytest.mark.parametrize("seed", [0, 1])
def test_kernel_dependent_functions_agree_to_a_few_ulp_and_exactly_on_numpy_kernels(seed):
    d = _inputs(seed)
    worst = {}
    for name, call in _kernel_dependent(d).items():
        ref = call(np.asarray)
        native = _np(call(_t))
        worst[name] = _max_rel(ref, native)
        # Measured over seeds 0-9 on this CPU: <= 2 eps relative, and 16 eps for the DLS solve, whose rounding
        # error scales with cond(J J^T + lambda^2 I) (up to ~1 / lambda^2 = 400 here); 4x that leaves room for
        # other builds of the same libraries.
        bound = 64 * EPS if name.startswith("dls_ik") else 8 * EPS
        assert worst[name] <= bound, (name, worst[name] / EPS)
        with numpy_kernels():
            assert _equal(ref, _np(call(_t))), name


def test_history_push_and_readout_are_bit_identical_on_tensors():
    rng = np.random.default_rng(3)
    a, b = JointHistory(N, 5, 4), JointHistory(N, 5, 4, tensor_device="cpu")
    for h, x in ((a, np.asarray), (b, _t)):
        h.reset(np.arange(N), rng.normal(size=(N, 4)) * 0 + 1.0, np.zeros((N, 4)))
    for _ in range(7):
        q, dq = rng.normal(size=(N, 4)), rng.normal(size=(N, 4))
        a.push(q, dq)
        b.push(_t(q), _t(dq))
    b.reset(np.array([1, 4]), np.ones((2, 4)), np.zeros((2, 4)))
    a.reset(np.array([1, 4]), np.ones((2, 4)), np.zeros((2, 4)))
    assert np.array_equal(a.observation(), _np(b.observation()))


def test_backends_declare_a_cpu_device_and_the_env_picks_its_path_from_the_arrays():
    env = GraspLiftEnv("mujoco", num_envs=2, seed=0, num_threads=1)
    assert env.backend.device == "cpu" and env.tensor_device is None
    assert isinstance(env.controller.q_cmd, np.ndarray)
    tensor_env = GraspLiftEnv(TensorBackend(env.backend), num_envs=2, seed=0)
    assert tensor_env.tensor_device == "cpu"
    assert isinstance(tensor_env.controller.q_cmd, torch.Tensor)
    assert isinstance(tensor_env.history.q, torch.Tensor)
    with pytest.raises(ValueError, match="tensor path"):
        GraspLiftEnv(TensorBackend(env.backend), num_envs=2, seed=0, perturbation=Perturbation(latency_steps=2))
    env.close()


KEYS = ("observation", "critic_observation", "student_observation", "reward", "done", "terminated", "truncated",
        "grasp_score", "engage", "lifting", "physics_fault", "goal_position")


def _rollout(device, steps, resets):
    """`steps` policy steps of seeded random actions; worlds 0..3 are reset at the steps in `resets`, and any
    world whose episode ended. Returns the per-step outputs and the commands sent to the physics."""
    be = TensorBackend(GraspLiftEnv("mujoco", num_envs=N, seed=5, num_threads=1).backend, device=device)
    env = GraspLiftEnv(be, num_envs=N, seed=5)
    gen = torch.Generator().manual_seed(11)
    td, out = env.reset(), []
    for t in range(steps):
        td["action"] = torch.rand((N, env.n_hand + 1), generator=gen) * 2.2 - 1.1
        td = env.step(td)
        nxt = td["next"]
        out.append({**{k: nxt[k].clone() for k in KEYS},
                    **{f"reward_terms.{k}": nxt["reward_terms", k].clone() for k in env.task.rewards}})
        td = step_mdp(td)
        mask = nxt["done"].reshape(-1).clone()
        if t in resets:
            mask[:4] = True
        if mask.any():
            td["_reset"] = mask.reshape(N, 1)
            td = env.reset(td)
            out[-1]["reset_observation"] = td["observation"].clone()
    sent = be.sent
    env.close()
    return out, sent


def _compare_rollouts(steps, resets):
    ref, ref_sent = _rollout(None, steps, resets)
    with numpy_kernels():
        got, got_sent = _rollout("cpu", steps, resets)
    assert len(ref_sent) == len(got_sent) == steps
    for t, (a, b) in enumerate(zip(ref, got)):
        assert a.keys() == b.keys(), t
        for k in a:
            assert torch.equal(a[k], b[k]), (t, k, float((a[k].double() - b[k].double()).abs().max()))
    for t, ((qa, qda), (qb, qdb)) in enumerate(zip(ref_sent, got_sent)):
        assert np.array_equal(qa, qb) and np.array_equal(qda, qdb), t
    return ref


def test_a_short_rollout_with_a_reset_is_bit_identical_on_the_tensor_path():
    _compare_rollouts(12, resets={5})


@pytest.mark.slow
def test_a_100_step_8_world_rollout_with_resets_is_bit_identical_on_the_tensor_path():
    ref = _compare_rollouts(100, resets={24, 49, 74})
    assert sum("reset_observation" in o for o in ref) >= 3


def test_the_tensor_path_keeps_the_step_on_tensors():
    """The commands the env hands the physics, and the state it keeps, are tensors on the backend's device."""
    inner = GraspLiftEnv("mujoco", num_envs=2, seed=0, num_threads=1).backend
    calls = []

    class Spy(TensorBackend):
        def step(self, q_cmd, qd_cmd):
            calls.append((type(q_cmd), type(qd_cmd), q_cmd.dtype))
            super().step(q_cmd, qd_cmd)

    env = GraspLiftEnv(Spy(inner), num_envs=2, seed=0)
    td = env.reset()
    td["action"] = torch.zeros((2, env.n_hand + 1))
    env.step(td)
    assert calls == [(torch.Tensor, torch.Tensor, torch.float64)]
    assert namespace(env.last_arm_commands) is not np
    env.close()

"""The abstract physics backend: N worlds of one scene, stepped in lock-step, numpy in and out.

Every task, controller and metric in bgr is written once against this contract. Arrays have a
leading world axis. Joint arrays follow `RobotSpec.joint_names` (arm then hand), whatever order
the engine uses internally; contact arrays follow `HandSpec.contact_links`. Poses are
(x, y, z, qw, qx, qy, qz) in the world frame, velocities (vx, vy, vz, wx, wy, wz) in the world frame.

Semantics every implementation must give (checked by tests/conformance):
- joints are driven by tau = kp (q_cmd - q) + kd (qd_cmd - qd) + tau_g(q), clipped to the
  spec's effort limits, with kp/kd in SI units and tau_g the robot's own gravity torque;
- passive joint damping and armature (where the engine has it) come from the spec;
- contact flags are True where a hand contact link touches the object;
- contact normals point from the hand into the object; normal forces are in newtons.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from bgr.errors import UsageError
from bgr.scene import SceneSpec


class PhysicsFault(RuntimeError):
    """A world's simulation became invalid (NaN, divergence, solver error)."""


@dataclass(frozen=True)
class Contacts:
    """Hand-object contacts of one world: M contacts, each on hand contact link `link[m]`."""

    points: np.ndarray      # (M, 3) world frame, m
    normals: np.ndarray     # (M, 3) unit, from the hand into the object
    forces: np.ndarray      # (M,) normal force, N (>= 0)
    link: np.ndarray        # (M,) index into HandSpec.contact_links


@dataclass(frozen=True)
class SelfContact:
    """Two robot links touching or overlapping: `distance` < 0 is the penetration depth (m)."""

    link_a: str
    link_b: str
    distance: float


class Backend(ABC):
    """N independent worlds of `scene`, stepped together."""

    name: ClassVar[str]
    # Where the arrays this backend hands out and takes live: "cpu" for numpy arrays; a GPU engine that keeps
    # its state in torch tensors names their device ("cuda:0"), and the env then runs its step on them.
    device: str = "cpu"

    def __init__(self, scene: SceneSpec, num_envs: int, *, num_threads: int = 0, seed: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs: expected a positive integer, got {num_envs}")
        self.scene = scene
        self.num_envs = int(num_envs)
        self.num_threads = int(num_threads)
        self.seed = int(seed)
        robot = scene.robot
        self.joint_names: tuple[str, ...] = robot.joint_names if robot else ()
        self.contact_link_names: tuple[str, ...] = robot.hand.contact_links if robot else ()
        self.nq = len(self.joint_names)
        if (scene.obstacles or scene.socket is not None) and not self.supports_scene_extras:
            raise UsageError(f"the {self.name} backend does not build scene obstacles or a socket yet "
                             "(SceneSpec.obstacles / socket: --scene obstacles or bulb); use --backend mujoco")

    # ----------------------------------------------------------------- time
    @property
    def dt(self) -> float:
        """Physics time step, s."""
        return self.scene.physics.dt

    # ---------------------------------------------------------------- state
    @abstractmethod
    def reset(
        self,
        env_ids: np.ndarray,
        q: np.ndarray,
        object_pose: np.ndarray,
        qd: np.ndarray | None = None,
        object_velocity: np.ndarray | None = None,
    ) -> None:
        """Put worlds `env_ids` into a state: joints (n, nq), object pose (n, 7), velocities zero unless given.

        Clears their physics-fault flags. Joint commands of those worlds are set to hold `q`.
        """

    @abstractmethod
    def set_gains(self, env_ids: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> None:
        """Per-world joint PD gains (n, nq) in N m/rad and N m s/rad."""

    @abstractmethod
    def step(self, q_cmd: np.ndarray, qd_cmd: np.ndarray) -> None:
        """Advance every world by T physics steps; before step k joints track q_cmd[:, k], qd_cmd[:, k].

        q_cmd, qd_cmd: (num_envs, T, nq). Worlds with a physics fault stop advancing and are
        reported by `faults()` until they are reset.
        """

    def hold(self, q_cmd: np.ndarray, nstep: int) -> None:
        """Track a constant joint command (num_envs, nq) at zero velocity for `nstep` physics steps."""
        seq = np.repeat(np.asarray(q_cmd, dtype=np.float64)[:, None, :], nstep, axis=1)
        self.step(seq, np.zeros_like(seq))

    @abstractmethod
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities, (num_envs, nq) each."""

    @abstractmethod
    def object_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Object pose (num_envs, 7) and velocity (num_envs, 6)."""

    @abstractmethod
    def link_pose(self, link: str) -> np.ndarray:
        """World pose (num_envs, 7) of a robot link's frame (the URDF link frame)."""

    @abstractmethod
    def contact_flags(self) -> np.ndarray:
        """(num_envs, L) bool: hand contact link l touches the object."""

    @abstractmethod
    def contacts(self, env_id: int) -> Contacts:
        """Every hand-object contact of one world, for grasp-quality metrics."""

    def self_contacts(self, env_id: int) -> tuple[SelfContact, ...]:
        """Contacts between two robot links of world `env_id` at its current state, as the engine's own
        collision detection finds them with the robot's filters (welds, parent-child, collision_exclude)."""
        raise NotImplementedError(f"the {self.name} backend does not report self-contacts")

    @abstractmethod
    def faults(self) -> np.ndarray:
        """(num_envs,) bool: the world had a physics fault since its last reset."""

    # ------------------------------------------------------------- objects
    @abstractmethod
    def fault_reason(self, env_id: int) -> str:
        """Why world `env_id` is faulted, in words ('' if it is not): reported per episode, never averaged in."""

    @abstractmethod
    def apply_object_velocity(self, env_ids: np.ndarray, delta: np.ndarray) -> None:
        """Add a velocity (n, 6) to the objects of `env_ids` (a disturbance)."""

    @abstractmethod
    def set_object_pose(self, env_ids: np.ndarray, pose: np.ndarray) -> None:
        """Teleport the objects of `env_ids` to world poses (n, 7) (pos, quat wxyz) at rest (zero velocity).

        The robot is left as it is (the dynamic protocol moves an object while the hand works).
        """

    @abstractmethod
    def set_object(self, env_ids: np.ndarray, object_index: np.ndarray, scale: np.ndarray | None = None) -> None:
        """Make `scene.objects[object_index[i]]`, uniformly scaled, the object of world env_ids[i].

        Mass scales with volume; the new object's pose is set at the next `reset`.
        """

    @abstractmethod
    def set_object_mass(self, env_ids: np.ndarray, mass: np.ndarray) -> None:
        """Object mass (n,), kg; inertia scales with it."""

    @abstractmethod
    def set_object_friction(self, env_ids: np.ndarray, friction: np.ndarray) -> None:
        """Object sliding friction coefficient (n,)."""

    @abstractmethod
    def object_mass(self) -> np.ndarray:
        """(num_envs,) current object masses, kg."""

    @abstractmethod
    def object_friction(self) -> np.ndarray:
        """(num_envs,) object sliding friction coefficients as the worlds hold them (bgr's convention)."""

    @abstractmethod
    def object_inertia(self) -> np.ndarray:
        """(num_envs, 3) principal moments of inertia of the objects about their centre of mass, kg m^2."""

    @abstractmethod
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint limits (nq,) as the engine holds them, in `joint_names` order."""

    # ----------------------------------------------------------- obstacles
    supports_scene_extras: ClassVar[bool] = False    # builds SceneSpec.obstacles and SceneSpec.socket

    def set_obstacle_poses(self, env_ids: np.ndarray, poses: np.ndarray) -> None:
        """Move the scene's K obstacles in worlds `env_ids` to world poses (n, K, 7) (pos, quat wxyz)."""
        raise NotImplementedError(f"the {self.name} backend has no scene obstacles")

    def obstacle_contact_flags(self) -> np.ndarray:
        """(num_envs, K) bool: some robot link (arm or hand) touches obstacle k."""
        if not self.scene.obstacles:
            return np.zeros((self.num_envs, 0), dtype=bool)
        raise NotImplementedError(f"the {self.name} backend has no scene obstacles")

    # ----------------------------------------------------------- benchmark
    @abstractmethod
    def raw_step_rate(self, nstep: int) -> float:
        """Physics steps/s of the engine's own plain loop, `nstep` steps of world 0's model, in this process.

        The reference for wrapper-overhead ratios (`bgr bench`): the same model, the same per-step
        work an engine user would write by hand (PD torques where the engine needs them), no bgr
        code in the loop, one thread.
        """

    # ------------------------------------------------------ exact resume
    supports_state: ClassVar[bool] = False

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything that determines the worlds' future (physics state, per-world parameters), as arrays.

        With `set_state` it makes training resume exactly; engines that cannot capture their solver
        state set `supports_state = False` and resumed runs start fresh episodes instead.
        """
        raise NotImplementedError(f"the {self.name} backend cannot capture its state (supports_state = False)")

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a `get_state` snapshot of a backend built for the same scene and num_envs."""
        raise NotImplementedError(f"the {self.name} backend cannot restore a state (supports_state = False)")

    def close(self) -> None:
        """Release engine resources (worker processes, clients)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

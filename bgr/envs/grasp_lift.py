"""The grasp-and-lift task as a batched TorchRL environment over any registered backend.

Per policy step (84 ms): the hand module splits the policy's action (n hand targets + 1 score, all
in [-1, 1]); the arm module turns the score into a palm target and engage; the hand module makes
q_tgt (Eq. 1 and the engage override); the low-level controller expands both into 21 physics-step
commands (Eq. 4, DLS IK); the backend steps; the task's terms (bgr.tasks.registry: observations,
rewards, terminations, pure functions of one Frame) are evaluated on what the backend reads back.
The env itself only owns what an env must: the worlds' episode state, resets, seeding and specs.

An evaluation-time `Perturbation` (bgr.tasks.perturbations) changes servo gains, the Eq. 4 speed
bound, object friction and mass, delays actions, corrupts the hand readings the policy sees, or
changes the policy rate; `Perturbation()` leaves every number of the nominal task untouched.

Arrays: a backend whose arrays are numpy (every CPU engine) gets the numpy step; one that hands out
torch tensors on `Backend.device` gets the same pure functions run on tensors there (bgr.arrays), so
the step's data stays on the device (docs/architecture.md, "Arrays and devices").
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from bgr.arm.fsm import Phase, TrainingArm
from bgr.arm.timer import TimerArm
from bgr.arm.interface import ArmInput, ArmModule
from bgr.arrays import assign, is_numpy, namespace, on_device, to_numpy
from bgr.backends import make_backend
from bgr.backends.base import Backend
from bgr.control.lowlevel import ARM_QD_MAX, LowLevelConfig, LowLevelController
from bgr.envs.deployment import Deployment, obstacle_primitives
from bgr.control.synergy import SynergyBasis
from bgr.geometry import mat_to_pose
from bgr.hand.module import HandModule
from bgr.kinematics import palm_chain
from bgr.objects.library import ObjectMixture, default_objects, materialize
from bgr.objects.spec import ObjectSpec
from bgr.robot.loader import load_robot
from bgr.robot.spec import RobotSpec
from bgr.scene import SceneSpec
from bgr.tasks.grasp_lift import EpisodeDraw, Frame, GraspLiftConfig, ObjectDeck, draw_episodes, terminations
from bgr.tasks.grasp_lift.placement import place_objects
from bgr.tasks.grasp_lift.randomization import draw_disturbances, object_physics, servo_gains
from bgr.tasks.grasp_lift.rewards import total
from bgr.tasks.perturbations import Perturbation, delay_actions, draw_encoder_error
from bgr.tasks.registry import Task, get_task

OBS_KEYS = ("observation", "critic_observation", "student_observation")
ENCODER_STREAM = 0x656E63   # spawn key of the encoder-noise random stream ("enc"), apart from the episode draws


def encoder_rng(seed: int | None) -> np.random.Generator:
    """The encoder-noise generator of an env seeded with `seed`: its own stream of the same seed.

    Kept apart from the env's episode RNG so that a noisy evaluation draws the same objects, poses
    and randomisation as the nominal one with the same seed (paired comparisons).
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ENCODER_STREAM,)))


def _arrays_of(obj) -> dict[str, np.ndarray]:
    """numpy copies of the array attributes of obj (numpy or tensors: the mutable per-world state of controllers
    and modules)."""
    return {k: to_numpy(v).copy() for k, v in vars(obj).items() if isinstance(v, (np.ndarray, torch.Tensor))}


# Arrays added to a module after snapshots existed: a snapshot without them keeps the module's values
# (the arm's stall detection starts afresh, as after a reset).
ADDED_STATE = {"arm": {"prev_palm", "prev_time", "stopped_since"}}


def _load_arrays(obj, state: dict, name: str) -> None:
    """Write arrays back onto obj's attributes, checking that names and shapes match."""
    current = _arrays_of(obj)
    if set(state) != set(current) and set(state) != set(current) - ADDED_STATE.get(name, set()):
        raise ValueError(f"set_state({name}): expected arrays {sorted(current)}, got {sorted(state)}")
    for k, v in state.items():
        v = np.asarray(v, dtype=current[k].dtype)
        if v.shape != current[k].shape:
            raise ValueError(f"set_state({name}.{k}): expected shape {current[k].shape}, got {v.shape}")
        was = getattr(obj, k)     # the state goes back where it lived (numpy, or a tensor on its device)
        setattr(obj, k, torch.as_tensor(v.copy(), device=was.device) if isinstance(was, torch.Tensor) else v.copy())


@dataclass
class EpisodeState:
    """Per-world quantities fixed at reset: the object estimate, the lift goal, the rest height."""

    object_estimate: np.ndarray   # (N, 3) estimated top centre of the object
    goal: np.ndarray              # (N, 3) object position to hold (p_goal)
    z_rest: np.ndarray            # (N,) settled object height
    steps: np.ndarray             # (N,) policy steps since reset


@dataclass(frozen=True)
class Reading:
    """The backend quantities of every world after a step or reset, each read once."""

    q: np.ndarray           # (N, nq) joint positions
    object_pose: np.ndarray  # (N, 7)
    object_vel: np.ndarray   # (N, 6)
    flags: np.ndarray       # (N, L) bool hand-object contact flags
    faults: np.ndarray      # (N,) bool


class GraspLiftEnv(EnvBase):
    """Batched grasp-and-lift environment, batch_size [num_envs].

    Observation keys: "observation" (teacher: contact flags, object in palm frame, hand q),
    "critic_observation" (teacher + object world position and velocity), "student_observation"
    (H frames of hand q and, per `config.student_obs`, of q - q_cmd, q - q_tgt or nothing), plus
    "grasp_score", "engage", "lifting", "physics_fault", "object_index" and "object_scale" (the
    episode's object, for per-object statistics) and the reward terms under "reward_terms".
    `objects` may be an ObjectMixture: training draws then deal its sets by weight (ObjectDeck).
    Action: n hand targets then the score, in [-1, 1].

    `perturbation` (evaluation only) is applied as follows. kp/kd factors multiply the hand servo
    gains on top of the per-episode gain draw; the v_max factor multiplies the Eq. 4 speed bound on
    top of its draw; friction and mass factors multiply the drawn object friction (what
    `object_friction` holds) and mass. Latency k: the action given at policy step t acts at step
    t + k (a FIFO per world, refilled at reset); the first k steps of an episode act with the hold
    action: score 0 (so the arm never lifts on a score the policy did not give) and hand targets at
    the current hand command (an engaged hand holds still; an unengaged one gets the pre-grasp
    posture as always), which is what a servo does before its first command arrives. Encoder error
    (offset + Gaussian noise, fresh every policy step from its own stream of the env seed) is added
    to the hand joint readings that enter the policy observations: the teacher's hand q (and so the
    critic's copy) and the student's history (q and q - q_cmd / q - q_tgt frames). The servo PD
    loops, the Eq. 4 field (integrated from the previous command, never from readings), the arm
    module and the rewards keep the true state: the perturbation models the readings the policy
    receives, not the physics, so the robot under it is the same robot. policy_rate_hz: each
    policy step spans round(1 / (rate dt)) physics steps (10 Hz: 25 of 4 ms); the episode keeps its
    length in seconds, so it has round(episode_s / policy_dt) policy steps.
    """

    batch_locked = True

    def __init__(
        self,
        backend: str | Backend = "mujoco",
        robot: str | RobotSpec = "default",
        objects: tuple[ObjectSpec, ...] | ObjectMixture | None = None,
        num_envs: int = 16,
        config: GraspLiftConfig = GraspLiftConfig(),
        arm: ArmModule | str = "training",
        lift_delay: float = 5.0,
        synergy: SynergyBasis | str | None = "robot",
        seed: int = 0,
        num_threads: int = 0,
        asset_dir=None,
        object_sequence: np.ndarray | None = None,
        device: str | torch.device = "cpu",
        perturbation: Perturbation = Perturbation(),
        deployment: Deployment = Deployment(),
        task: str | Task = "grasp_lift",
    ):
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.task = task if isinstance(task, Task) else get_task(task)   # its observation, reward, termination terms
        mixture = objects if isinstance(objects, ObjectMixture) else None
        if mixture is not None:
            objects = mixture.objects
        if isinstance(backend, Backend):
            self.backend = backend
            if backend.num_envs != num_envs:
                raise ValueError(f"num_envs={num_envs} but the given backend has {backend.num_envs} worlds")
            self.scene = backend.scene
        else:
            spec = robot if isinstance(robot, RobotSpec) else load_robot(robot, asset_dir=asset_dir)
            # Lazily generated meshes (the procedural sets) are written for the objects used here.
            self.scene = SceneSpec(robot=spec, objects=materialize(objects or default_objects()),
                                   obstacles=deployment.obstacles, socket=deployment.socket)
            self.backend = make_backend(backend, self.scene, num_envs, num_threads=num_threads, seed=seed)
        if self.scene.robot is None:
            raise ValueError("GraspLiftEnv needs a scene with a robot")
        self.robot = self.scene.robot
        # The step's arrays: numpy for a numpy backend, else torch tensors on the backend's device.
        probe = self.backend.joint_state()[0]
        self.tensor_device = None if is_numpy(namespace(probe)) else str(self.backend.device)
        if not isinstance(perturbation, Perturbation):
            raise TypeError(f"perturbation: expected a bgr.tasks.perturbations.Perturbation, "
                            f"got {type(perturbation).__name__}")
        self.perturbation = perturbation
        if self.tensor_device is not None and (perturbation.latency_steps or perturbation.encoder_error
                                               or deployment.arm_controller != "dls"):
            raise ValueError(f"GraspLiftEnv: the tensor path (backend on {self.tensor_device}) runs the nominal "
                             "sensing and the DLS arm; latency, encoder error and the QP arm run on numpy backends")
        if perturbation.policy_rate_hz is not None:     # the task as run: its policy step follows the rate
            config = replace(config, physics_steps_per_policy=perturbation.physics_steps_per_policy(
                self.scene.physics.dt, config.physics_steps_per_policy))
        self.cfg = config
        self.num_envs = num_envs
        self.object_sequence = None if object_sequence is None else np.asarray(object_sequence, dtype=np.int64)
        self._episodes_started = 0
        self._planned: dict[int, EpisodeDraw] | None = None   # see plan_episodes
        # Training draws: each set of the mixture (one set: all objects) dealt over its objects and scales.
        groups, weights = ((mixture.group, mixture.weights) if mixture is not None
                           else (np.zeros(len(self.scene.objects), dtype=np.int64), (1.0,)))
        self.deck = ObjectDeck(groups, weights, config.randomization.object_scales)
        hand = self.robot.hand
        self.n_hand = hand.group.dof
        if isinstance(synergy, str) and synergy != "robot":
            raise ValueError(f"synergy: expected a SynergyBasis, 'robot' (the robot YAML's hand.synergy) or None, got {synergy!r}")
        basis = hand.synergy if isinstance(synergy, str) else synergy   # None: no Eq. 1 prior
        self.policy_dt = config.policy_dt(self.scene)
        self.max_steps = config.max_policy_steps(self.scene)
        self.table_z = float(self.scene.table.top_center[2])

        self.chain = palm_chain(self.robot)
        self._palm_cache: tuple[np.ndarray, np.ndarray] | None = None   # (arm q, palm poses) of the last FK
        home_palm = mat_to_pose(self.chain.fk(self.robot.arm_home[None]))[0]
        self.palm_quat = np.asarray(config.palm_quat if config.palm_quat is not None else home_palm[3:])
        self.arm = self._make_arm(arm, lift_delay)
        self.deployment = deployment
        ll_config = LowLevelConfig(dt=self.scene.physics.dt, nstep=config.physics_steps_per_policy,
                                   arm_controller=deployment.arm_controller)
        self.controller = LowLevelController(
            self.chain, num_envs, self.n_hand, self.robot.arm.lower, self.robot.arm.upper,
            arm_qd_max=ARM_QD_MAX, hand_v_max=hand.v_max, hand_d=hand.slow_down_distance,
            config=ll_config, qp_arm=deployment.qp_arm(self.robot, self.chain, num_envs, ll_config, ARM_QD_MAX,
                                                       self.table_z, self.scene.obstacles),
            smoother=deployment.smoother(self.robot, num_envs, ll_config.dt), tensor_device=self.tensor_device)
        self.last_arm_commands = np.zeros((num_envs, 0, self.chain.dof))   # the last step's arm command sequence
        # The reflex: joint history, action split, Eq. 1 targets and score (the same code a robot runs).
        self.hand = HandModule.for_robot(self.robot, num_envs, synergy=basis, beta=config.beta,
                                         history=config.history, student_obs=config.student_obs,
                                         tensor_device=self.tensor_device)
        self.kp0, self.kd0 = self.robot.stacked("kp"), self.robot.stacked("kd")
        self.object_index = np.zeros(num_envs, dtype=np.int64)   # index into scene.objects, per world
        self.object_scale = np.ones(num_envs)                     # its scale in the current episode
        # the episode got a non-finite policy action (where the step's arrays live)
        self.action_fault = on_device(np.zeros(num_envs, dtype=bool), self.tensor_device, bool)
        self.object_friction = np.ones(num_envs)   # friction coefficient of each world's object (grasp metrics)
        self.episode = EpisodeState(np.zeros((num_envs, 3)), np.zeros((num_envs, 3)), np.zeros(num_envs),
                                    np.zeros(num_envs, dtype=np.int64))
        self._on_device = self._device_constants()   # goal, z_rest, contact weights where the terms read them
        self.last = {"score": np.zeros(num_envs), "engage": np.zeros(num_envs, bool)}
        self._rng = np.random.default_rng(seed)
        self._noise_rng = encoder_rng(seed)
        # Encoder error of the current hand reading the policy sees, per world (offset + noise).
        self.encoder_error = np.zeros((num_envs, self.n_hand))
        k, A = perturbation.latency_steps, self.n_hand + 1
        self.pending_actions = np.zeros((num_envs, k, A))   # latency FIFO, oldest first
        self.pending_valid = np.zeros((num_envs, k), bool)  # False: the hold action (episode start)
        self.obstacle_poses = np.tile(np.array([[*o.center, *o.quat] for o in self.scene.obstacles]).reshape(1, -1, 7),
                                      (num_envs, 1, 1))
        self._make_specs()

    def _device_constants(self) -> dict:
        """The episode's goal and rest height and the contact weights as the terms read them: the numpy arrays
        themselves, or tensor copies on the backend's device (refreshed whenever an episode changes them)."""
        if self.tensor_device is None:
            return {"goal": self.episode.goal, "z_rest": self.episode.z_rest,
                    "contact_weights": self.robot.hand.contact_weights}
        return {"goal": on_device(self.episode.goal, self.tensor_device),
                "z_rest": on_device(self.episode.z_rest, self.tensor_device),
                "contact_weights": on_device(self.robot.hand.contact_weights, self.tensor_device)}

    def _make_arm(self, arm, lift_delay: float) -> ArmModule:
        """An arm module instance, one of the built-ins ("training": score FSM, "timer"), or a factory
        (num_envs, TrainingArmConfig of this task's reach/lift geometry) -> ArmModule."""
        if callable(arm) and not isinstance(arm, ArmModule):
            arm = arm(self.num_envs, self.cfg.arm_config(self.table_z, self.palm_quat))
        if isinstance(arm, ArmModule):
            if arm.num_envs != self.num_envs:
                raise ValueError(f"arm module has {arm.num_envs} worlds, env {self.num_envs}")
            return arm
        if arm == "training":
            return TrainingArm(self.num_envs, self.cfg.arm_config(self.table_z, self.palm_quat))
        if arm == "timer":
            return TimerArm(self.num_envs, self.cfg.arm_config(self.table_z, self.palm_quat, lift_delay=lift_delay))
        raise ValueError(f"arm: expected an ArmModule, a factory, 'training' or 'timer', got {arm!r}")

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        n, b = self.n_hand, (self.num_envs,)
        width = {k: len(offset) for k, (offset, _) in self._scales().items()}
        self.observation_spec = Composite(
            **{k: Unbounded(shape=(*b, width[k]), dtype=torch.float32) for k in self.task.observations},
            student_observation=Unbounded(shape=(*b, self.student_obs_dim), dtype=torch.float32),
            grasp_score=Bounded(low=0.0, high=1.0, shape=(*b, 1), dtype=torch.float32),
            engage=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            lifting=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            physics_fault=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            object_position=Unbounded(shape=(*b, 3), dtype=torch.float32),
            goal_position=Unbounded(shape=(*b, 3), dtype=torch.float32),
            object_index=Unbounded(shape=(*b, 1), dtype=torch.int64),
            object_scale=Unbounded(shape=(*b, 1), dtype=torch.float32),
            reward_terms=Composite(**{k: Unbounded(shape=(*b, 1), dtype=torch.float32) for k in self.task.rewards},
                                   shape=b),
            shape=b,
        )
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(*b, n + 1), dtype=torch.float32)
        self.reward_spec = Unbounded(shape=(*b, 1), dtype=torch.float32)
        self.full_done_spec = Composite(
            done=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            terminated=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            truncated=Binary(n=1, shape=(*b, 1), dtype=torch.bool),
            shape=b,
        )

    @property
    def student_obs_dim(self) -> int:
        """Width of "student_observation": H frames of q, plus H frames of the error unless the mode is "q"."""
        return self.hand.obs_dim

    @property
    def history(self):
        """The hand module's joint history (the student's observation frames)."""
        return self.hand.history

    @property
    def synergy(self):
        """The Eq. 1 prior the hand module projects targets onto (None: joint space only)."""
        return self.hand.synergy

    @synergy.setter
    def synergy(self, basis) -> None:
        self.hand.synergy = basis

    def _scales(self) -> dict:
        return self.task.observation_scales(self.robot, self.cfg, self.table_z)

    def observation_scale(self, key: str) -> tuple[torch.Tensor, torch.Tensor]:
        """(offset, scale) that map observation `key` to roughly [-1, 1]: the task's nominal ranges, not statistics."""
        parts = self._scales()
        if key not in parts:
            raise KeyError(f"observation_scale: unknown key {key!r}; expected one of {sorted(parts)}")
        return tuple(torch.as_tensor(a, dtype=torch.float32) for a in parts[key])

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)
        self.deck.restart()
        self._noise_rng = encoder_rng(seed)

    # ------------------------------------------------------------------ perturbed sensing
    def _draw_encoder_error(self, ids: np.ndarray) -> None:
        """New encoder errors (offset + N(0, std^2) per joint) for the readings of worlds `ids`."""
        if self.perturbation.encoder_error:
            self.encoder_error[ids] = draw_encoder_error(self.perturbation, len(ids), self.n_hand, self._noise_rng)

    def _hand_reading(self, hq: np.ndarray) -> np.ndarray:
        """The hand joint readings (N, n) the policy sees: the true ones plus the current encoder error."""
        return hq + self.encoder_error if self.perturbation.encoder_error else hq

    # ------------------------------------------------------------------ reset
    def plan_episodes(self, ids, draws: list[EpisodeDraw]) -> None:
        """Fix the episodes that the next reset of worlds `ids` starts (one single-episode EpisodeDraw each).

        Evaluation gives every episode its own seeded draw this way. Once an env has a plan, resetting
        a world without one is an error: an evaluation episode must never fall back to a random draw.
        """
        if self._planned is None:
            self._planned = {}
        for i, d in zip(np.asarray(ids).tolist(), draws):
            self._planned[int(i)] = d

    def _draw(self, ids: np.ndarray) -> EpisodeDraw:
        if self._planned is not None:
            missing = [int(i) for i in ids if int(i) not in self._planned]
            if missing:
                raise RuntimeError(f"GraspLiftEnv: worlds {missing} were reset without a planned episode "
                                   "(plan_episodes)")
            rows = [self._planned.pop(int(i)) for i in ids]
            self._episodes_started += len(ids)
            return EpisodeDraw(**{f.name: np.concatenate([getattr(r, f.name) for r in rows])
                                  for f in fields(EpisodeDraw)})
        fixed = None
        if self.object_sequence is not None:
            k = self._episodes_started + np.arange(len(ids))
            fixed = self.object_sequence[k % len(self.object_sequence)]
        self._episodes_started += len(ids)
        return draw_episodes(self._rng, len(ids), len(self.scene.objects), self.cfg, fixed, deck=self.deck)

    def reset_worlds(self, ids: np.ndarray) -> None:
        """Start new episodes in worlds `ids`: new object, pose and randomisation, robot at home."""
        be, spec, n = self.backend, self.robot, len(ids)
        draw = self._draw(ids)
        be.set_object(ids, draw.object_index, draw.object_scale)
        self.object_index[ids] = draw.object_index
        self.object_scale[ids] = draw.object_scale
        objs = [self.scene.objects[i].scaled(s) for i, s in zip(draw.object_index, draw.object_scale)]
        pert = self.perturbation
        mass, friction = object_physics(objs, draw, pert.mass_factor, pert.friction_factor)
        be.set_object_mass(ids, mass)
        be.set_object_friction(ids, friction)
        self.object_friction[ids] = friction
        place = place_objects(objs, draw.object_xy, draw.object_yaw, draw.palm_offset, self.table_z,
                              self.palm_quat, self.cfg)
        pose, z_rest = place.pose, place.z_rest
        q0 = np.tile(spec.home, (n, 1))
        be.reset(ids, q0, pose)
        hand = spec.hand_slice
        be.set_gains(ids, *servo_gains(self.kp0, self.kd0, hand, draw.gain_factor, pert.kp_factor, pert.kd_factor))
        self.controller.reset(ids, q0)
        v_max = spec.hand.v_max * draw.v_max_factor * pert.v_max_factor
        self.controller.set_hand_speed(ids, v_max, spec.hand.slow_down_distance)
        self.episode.object_estimate[ids] = place.estimate
        offset = place.reach_offset
        self.episode.goal[ids] = place.goal
        self.episode.z_rest[ids] = z_rest
        self.episode.steps[ids] = 0
        if hasattr(self.arm, "set_reach_offset"):
            self.arm.set_reach_offset(ids, offset)
        self.arm.reset(ids, self._arm_input(self._palm_pose(be.joint_state()[0]), np.zeros(self.num_envs)))
        hq = q0[:, hand]
        self._draw_encoder_error(ids)
        read = hq + self.encoder_error[ids] if pert.encoder_error else hq
        self.hand.reset(ids, read, hq)         # at reset the command is q0 (= hq)
        self.pending_valid[ids] = False
        self.pending_actions[ids] = 0.0
        assign(self.action_fault, ids, False)
        assign(self.last["score"], ids, 0.0)
        assign(self.last["engage"], ids, False)
        self._on_device = self._device_constants()

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if tensordict is not None and "_reset" in tensordict.keys():
            ids = np.flatnonzero(tensordict["_reset"].reshape(self.num_envs).cpu().numpy())
        else:
            ids = np.arange(self.num_envs)
        if len(ids):
            self.reset_worlds(ids)
        out = self._observe(self._frame(self._read()))
        del out["reward"]
        return out

    def set_obstacle_poses(self, ids: np.ndarray, poses: np.ndarray) -> None:
        """Move the scene's obstacles in worlds `ids` (poses (n, K, 7)), in the backend and in the QP arm's rows."""
        ids = np.asarray(ids, dtype=np.int64)
        self.backend.set_obstacle_poses(ids, poses)
        self.obstacle_poses[ids] = poses
        qp = self.controller.qp_arm
        if qp is not None and self.scene.obstacles:
            qp.set_obstacles(obstacle_primitives(self.scene.obstacles, self.obstacle_poses, self.table_z))

    def move_objects(self, ids: np.ndarray, xy: np.ndarray) -> None:
        """Teleport the objects of worlds `ids` to table positions `xy` (n, 2) at rest, mid-episode.

        The object keeps its orientation and rest height; its estimate and lift goal follow it, so
        the arm module reaches for the new spot (the paper's dynamic protocol).
        """
        ids = np.asarray(ids, dtype=np.int64)
        xy = np.asarray(xy, dtype=np.float64).reshape(len(ids), 2)
        pose = to_numpy(self.backend.object_state()[0])
        new = pose[ids].copy()
        new[:, :2] = xy
        self.backend.set_object_pose(ids, new)
        shift = xy - pose[ids, :2]
        self.episode.object_estimate[ids, :2] += shift
        self.episode.goal[ids, :2] += shift
        self._on_device = self._device_constants()

    # ------------------------------------------------------------------ step
    def _palm_pose(self, q: np.ndarray) -> np.ndarray:
        """Palm poses (N, 7) at joint positions q by FK; reused while the arm's q is unchanged.

        A step's palm pose is the one observed after the previous step (no physics in between), so
        each policy step pays for one palm FK instead of two.
        """
        q_arm = q[:, self.robot.arm_slice]
        xp, cached = namespace(q_arm), self._palm_cache
        if xp is np:
            if cached is None or not np.array_equal(cached[0], q_arm):
                cached = self._palm_cache = (q_arm.copy(), mat_to_pose(self.chain.fk(q_arm)))
            return cached[1].copy()
        if cached is None or not bool(xp.all(cached[0] == q_arm)):
            cached = self._palm_cache = (xp.asarray(q_arm, copy=True), mat_to_pose(self.chain.fk(q_arm)))
        return xp.asarray(cached[1], copy=True)

    def _arm_input(self, palm_pose: np.ndarray, score: np.ndarray) -> ArmInput:
        """The arm module's input (numpy: the arm modules run on the host; a tensor path copies palm and score here)."""
        return ArmInput(palm_pose=to_numpy(palm_pose), object_estimate=self.episode.object_estimate.copy(),
                        score=to_numpy(score), time=self.episode.steps * self.policy_dt)

    def _delay(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latency FIFO: push this step's action, return the one given k steps ago and whether it exists."""
        applied, given, self.pending_actions, self.pending_valid = delay_actions(self.pending_actions,
                                                                                 self.pending_valid, action)
        return applied, given

    def fault_reason(self, env_id: int) -> str:
        """Why world `env_id` is faulted ('' if it is not): a non-finite policy action, or the engine's reason."""
        i = int(env_id)
        return "non-finite policy action" if self.action_fault[i] else self.backend.fault_reason(i)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.tensor_device is None:
            action = tensordict["action"].detach().cpu().numpy().astype(np.float64)
        else:
            action = tensordict["action"].detach().to(device=self.tensor_device, dtype=torch.float64)
        xp = namespace(action)
        bad = ~xp.all(xp.isfinite(action), axis=1)
        if bad.any():        # a NaN never reaches the physics: the world faults (its episode ends) ...
            self.action_fault |= bad
            action = xp.where(bad[:, None], 0.0, action)
        action, given = self._delay(action) if xp is np else (action, ~bad)   # (tensor path: no latency)
        given = given & ~bad  # ... and acts this step with the hold action
        raw, score = self.hand.split(action)
        spec, be = self.robot, self.backend
        hand = spec.hand_slice
        if not given.all():                    # the hold action: score 0 (see the class docstring)
            score = xp.where(given, score, 0.0)
        q, _ = be.joint_state()
        command = self.arm.act(self._arm_input(self._palm_pose(q), score))
        q_tgt = self.hand.targets(raw, command.engage)
        if not given.all():                    # ... and the engaged hand holds its current command
            engage = command.engage if xp is np else xp.asarray(command.engage, device=action.device)
            q_tgt = xp.where((engage & ~given)[:, None], self.controller.q_cmd[:, hand], q_tgt)
        let_go = self.last["engage"] & ~command.engage
        if self.deployment.relax_on_release and let_go.any():   # the hand lets go from where it is (Deployment)
            self.controller.relax_hand(let_go, q[let_go, hand])
        q_seq, qd_seq = self.controller.step(command, q_tgt, q[:, spec.arm_slice])
        self.last_arm_commands = q_seq[:, :, spec.arm_slice]
        be.step(q_seq, qd_seq)
        self.episode.steps += 1
        self._disturb(command.engage)
        self.last["score"], self.last["engage"] = score, command.engage
        reading = self._read()
        self._draw_encoder_error(np.arange(self.num_envs))      # (no-op without an encoder perturbation)
        frame = self._frame(reading)
        self.hand.record(frame.hand_q, self.controller.q_cmd[:, hand], q_tgt)
        out = self._observe(frame)
        terminated = out["terminated"].reshape(-1)
        if self.tensor_device is None:
            truncated = torch.as_tensor(terminations.truncated(self.episode.steps, self.max_steps, terminated.numpy()))
        else:
            truncated = terminations.truncated(torch.as_tensor(self.episode.steps, device=terminated.device),
                                               self.max_steps, terminated)
        out["truncated"] = truncated.reshape(-1, 1)
        out["done"] = out["terminated"] | out["truncated"]
        return out

    def _disturb(self, engaged: np.ndarray) -> None:
        """Random object velocity kicks (domain randomisation) in engaged worlds."""
        ids, kicks = draw_disturbances(self._rng, engaged, self.cfg.randomization)
        if len(ids):
            self.backend.apply_object_velocity(ids, kicks)

    def _read(self) -> Reading:
        """Joint state, object state, contact flags and faults of every world, one backend call each."""
        be = self.backend
        pose, vel = be.object_state()
        return Reading(q=be.joint_state()[0], object_pose=pose, object_vel=vel, flags=be.contact_flags(),
                       faults=be.faults() | self.action_fault)

    def _frame(self, reading: Reading) -> Frame:
        """The snapshot the task's terms read: the reading, the palm pose, the hand q the policy sees, the episode."""
        c = self._on_device
        return Frame(flags=reading.flags, object_pose=reading.object_pose, object_vel=reading.object_vel,
                     palm_pose=self._palm_pose(reading.q), hand_q=self._hand_reading(reading.q[:, self.robot.hand_slice]),
                     faults=reading.faults, goal=c["goal"], z_rest=c["z_rest"], table_z=self.table_z,
                     contact_weights=c["contact_weights"])

    def _observe(self, frame: Frame) -> TensorDict:
        """Observations, reward and termination of every world from the task's terms (truncation: the caller's)."""
        task, cfg, N = self.task, self.cfg, self.num_envs
        obs = task.observe(frame, cfg)
        terms = task.reward_terms(frame, cfg)
        reward = total(terms, task.reward_weights(cfg), self.policy_dt, frame.faults)
        terminated = terminations.any_of(task.termination_terms(frame, cfg))
        lifting = getattr(self.arm, "lifting", None)
        if lifting is None:
            lifting = getattr(self.arm, "phase", np.zeros(N, int)) == int(Phase.LIFT)
        f32 = lambda x: self._tensor(x, np.float32, torch.float32)  # noqa: E731
        col = lambda x: f32(x).reshape(N, 1)  # noqa: E731
        bcol = lambda x: self._tensor(x, bool, torch.bool).reshape(N, 1)  # noqa: E731
        return TensorDict(
            {
                **{k: f32(v) for k, v in obs.items()},
                "student_observation": f32(self.hand.observation()),
                "grasp_score": col(self.last["score"]),
                "engage": bcol(self.last["engage"]),
                "lifting": bcol(lifting),
                "physics_fault": bcol(frame.faults),
                "object_position": f32(frame.object_pose[:, :3]),
                "goal_position": f32(self.episode.goal),
                "object_index": torch.as_tensor(self.object_index, device=self.device).reshape(N, 1),
                "object_scale": col(self.object_scale),
                "reward_terms": TensorDict({k: col(v) for k, v in terms.items()}, batch_size=[N]),
                "reward": col(reward),
                "done": bcol(terminated),
                "terminated": bcol(terminated),
                "truncated": torch.zeros((N, 1), dtype=torch.bool, device=self.device),
            },
            batch_size=[N],
            device=self.device,
        )

    def _tensor(self, x, np_dtype, dtype) -> torch.Tensor:
        """x (numpy, or a tensor of the tensor path) as a tensor of `dtype` on the env's device (one cast, rounding
        to nearest either way)."""
        if isinstance(x, torch.Tensor):
            return x.to(device=self.device, dtype=dtype)
        return torch.as_tensor(np.asarray(x, dtype=np_dtype), device=self.device)

    # ------------------------------------------------------------------ exact resume
    @property
    def supports_state(self) -> bool:
        """Whether `get_state` can capture the worlds (the backend's physics state) for an exact resume."""
        return self.backend.supports_state

    def get_state(self) -> dict:
        """Everything that determines the env's future: backend, controller, arm, history, episode, RNGs,
        and the perturbation's state (latency FIFO, current encoder errors)."""
        return {"backend": self.backend.get_state(), "controller": _arrays_of(self.controller),
                "arm": _arrays_of(self.arm), "history": _arrays_of(self.history),
                "episode": _arrays_of(self.episode), "last": {k: to_numpy(v).copy() for k, v in self.last.items()},
                "object_index": self.object_index.copy(), "object_scale": self.object_scale.copy(),
                "object_friction": self.object_friction.copy(), "deck": self.deck.state_dict(),
                "action_fault": to_numpy(self.action_fault).copy(),
                "rng": self._rng.bit_generator.state, "episodes_started": self._episodes_started,
                "perturbation": {"name": self.perturbation.name, "pending_actions": self.pending_actions.copy(),
                                 "pending_valid": self.pending_valid.copy(),
                                 "encoder_error": self.encoder_error.copy(),
                                 "noise_rng": self._noise_rng.bit_generator.state}}

    def set_state(self, state: dict) -> None:
        """Restore a `get_state` snapshot taken from an env of the same robot, objects and num_envs."""
        self.backend.set_state(state["backend"])
        for name in ("controller", "arm", "history", "episode"):
            _load_arrays(getattr(self, name), state[name], name)
        self.object_index[:] = np.asarray(state["object_index"], dtype=np.int64)
        self.action_fault = on_device(state.get("action_fault", np.zeros(self.num_envs)), self.tensor_device, bool)
        if "deck" in state:     # (snapshots from before the stratified draws have neither)
            self.deck.load_state_dict(state["deck"])
            self.object_scale[:] = np.asarray(state["object_scale"], dtype=np.float64)
        friction = state.get("object_friction", state["backend"].get("object_friction"))
        if friction is None:
            raise ValueError("set_state: the snapshot has no 'object_friction' (neither the env's nor the backend's)")
        self.object_friction[:] = np.asarray(friction, dtype=np.float64)
        for k in self.last:
            self.last[k] = np.asarray(state["last"][k], dtype=to_numpy(self.last[k]).dtype).copy()
        self._on_device = self._device_constants()
        self._rng.bit_generator.state = state["rng"]
        self._episodes_started = int(state["episodes_started"])
        p = state.get("perturbation")
        if p is None:      # a snapshot from before perturbations existed: only a nominal-sensing env fits it
            if self.perturbation.latency_steps or self.perturbation.encoder_error:
                raise ValueError("set_state: the snapshot has no perturbation state (latency FIFO, encoder errors); "
                                 f"this env's perturbation {self.perturbation.name!r} needs one")
            return
        for k, cur in (("pending_actions", self.pending_actions), ("pending_valid", self.pending_valid),
                       ("encoder_error", self.encoder_error)):
            v = np.asarray(p[k], dtype=cur.dtype)
            if v.shape != cur.shape:
                raise ValueError(f"set_state(perturbation.{k}): expected shape {cur.shape}, got {v.shape} "
                                 f"(a snapshot of an env with another latency or hand?)")
            setattr(self, k, v.copy())
        self._noise_rng.bit_generator.state = p["noise_rng"]

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.backend.close()
        super().close(raise_if_closed=raise_if_closed)

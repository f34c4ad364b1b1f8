"""Throughput of the SAPIEN backend against a plain SAPIEN loop on the same world (for `bgr bench`)."""

from __future__ import annotations

import time

import numpy as np

from bgr.backends.sapien.world import SapienWorld


def clone_world(world: SapienWorld) -> SapienWorld:
    """A fresh world with `world`'s scene, PD mode, object, mass, friction, gains and current state."""
    twin = SapienWorld(world.spec, world.obj_spec, world.robot_urdf, world.pd_mode)
    twin.set_object_mass(world.object_mass())
    twin.set_object_friction(world.obj_friction)
    if world.art is not None:
        twin.set_gains(*world.gains())
    q, qd = world.joint_state()
    pose, vel = world.object_state()
    twin.reset(q, pose, qd, vel)
    return twin


def raw_step_rate(world: SapienWorld, nstep: int) -> float:
    """Steps/s of the loop a SAPIEN user writes by hand around scene.step, on a clone of `world`.

    It holds the clone's current joint positions with the same per-step work as the backend,
    written inline: gravity torques from compute_passive_force, then either drive targets for every
    joint plus tau_g as joint force ("drive" mode, unsaturated servos) or clipped PD torques via set_qf.
    """
    twin = clone_world(world)
    scene, art = twin.scene, twin.art
    if art is None:
        t0 = time.perf_counter()
        for _ in range(nstep):
            scene.step()
        return nstep / (time.perf_counter() - t0)
    target = art.get_qpos().astype(np.float64)
    kp, kd, effort, joints = twin.kp, twin.kd, twin.effort, twin.active
    if twin.pd_mode == "drive":
        for j, k, d in zip(joints, kp.tolist(), (kd + twin.damping).tolist()):
            j.set_drive_properties(k, d, 3.4e38, "force")
        targets = target.tolist()
        t0 = time.perf_counter()
        for _ in range(nstep):
            art.get_qpos(), art.get_qvel()                 # the backend reads them for its servo and fault checks
            for j, x in zip(joints, targets):
                j.set_drive_target(x)
                j.set_drive_velocity_target(0.0)
            art.set_qf(art.compute_passive_force(True, False))
            scene.step()
        return nstep / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(nstep):
        q, qd = art.get_qpos(), art.get_qvel()
        tau = kp * (target - q) - kd * qd + art.compute_passive_force(True, False)
        art.set_qf(np.clip(tau, -effort, effort).astype(np.float32))
        scene.step()
    return nstep / (time.perf_counter() - t0)


def backend_step_rate(backend, nstep: int, control_period: int = 21) -> float:
    """Aggregate physics steps/s (all worlds) of `backend.step` holding the current joint positions."""
    q, _ = backend.joint_state()
    calls = max(1, nstep // control_period)
    seq = np.repeat(q[:, None, :], control_period, axis=1)
    zero = np.zeros_like(seq)
    backend.step(seq, zero)    # warm-up
    t0 = time.perf_counter()
    for _ in range(calls):
        backend.step(seq, zero)
    return backend.num_envs * calls * control_period / (time.perf_counter() - t0)

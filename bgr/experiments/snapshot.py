"""`bgr render`: a contact sheet of one scripted grasp on MuJoCo, to see what the numbers describe."""

from __future__ import annotations


import numpy as np

from bgr.envs.grasp_lift import GraspLiftEnv
from bgr.evaluate import SCRIPTED_LIFT_DELAY_S, evaluation_config, scripted_policy
from bgr.objects.library import default_objects
from bgr.tasks.grasp_lift.evaluation import EvalProtocol


def grasp_contact_sheet(robot="default", object_index: int = 0, times_s=(0.0, 1.5, 3.0, 4.5, 6.0, 8.0),
                        seed: int = 0, asset_dir=None, width: int = 400, height: int = 300) -> np.ndarray:
    """Frames of one scripted episode at `times_s`, tiled three per row, (H, W, 3) uint8."""
    from bgr.backends.mujoco.render import WorldRenderer   # needs an OpenGL (EGL) context: loaded only to render

    objects = default_objects()
    if not 0 <= object_index < len(objects):
        raise ValueError(f"object_index: expected 0..{len(objects) - 1}, got {object_index}")
    env = GraspLiftEnv("mujoco", robot, objects, num_envs=1, config=evaluation_config(EvalProtocol()),
                       arm="timer", lift_delay=SCRIPTED_LIFT_DELAY_S, synergy=None, seed=seed, num_threads=1,
                       asset_dir=asset_dir, object_sequence=np.array([object_index]))
    renderer = WorldRenderer(env.backend, 0, width, height)
    try:
        policy = scripted_policy(env)
        td = env.reset()
        lookat = env.episode.object_estimate[0] + np.array([0.0, 0.0, 0.08])
        steps = sorted({int(round(t / env.policy_dt)) for t in times_s})
        frames = []
        for k in range(steps[-1] + 1):
            if k in steps:
                frames.append(renderer.render(lookat))
            td = env.step(policy(td))["next"]
    finally:
        renderer.close()
        env.close()
    while len(frames) % 3:
        frames.append(np.zeros_like(frames[0]))
    rows = [np.concatenate(frames[i:i + 3], axis=1) for i in range(0, len(frames), 3)]
    return np.concatenate(rows, axis=0)

"""The grasp-and-lift task (the paper's Sec. III) as small pure terms, registered as "grasp_lift".

config: timing, spawn box, reach geometry, reward weights; randomization: the domain randomisation
ranges and episode draws; placement: where an object lies and what the arm aims at; observations,
rewards, terminations: the per-step terms over a Frame; evaluation and protocols: the paper's
success rule and its static, dynamic and workspace protocols.
"""

from bgr.hand.module import STUDENT_OBS
from bgr.tasks.grasp_lift import observations, rewards, terminations
from bgr.tasks.grasp_lift.config import GraspLiftConfig, evaluation_config, parse_spawn, with_workspace
from bgr.tasks.grasp_lift.frame import Frame
from bgr.tasks.grasp_lift.randomization import (EpisodeDraw, ObjectDeck, Randomization, draw_episodes,
                                                parse_randomization)
from bgr.tasks.registry import Task, register_task

TASK = register_task(Task(
    name="grasp_lift",
    summary="reach a table-top object, grasp it blind and lift it to a goal above the table",
    config=GraspLiftConfig,
    observations=observations.TERMS,
    rewards=rewards.TERMS,
    reward_weights=rewards.weights,
    terminations=terminations.TERMS,
    observation_scales=observations.scales,
))

__all__ = ["STUDENT_OBS", "TASK", "EpisodeDraw", "Frame", "GraspLiftConfig", "ObjectDeck", "Randomization",
           "draw_episodes", "evaluation_config", "parse_randomization", "parse_spawn", "with_workspace"]

"""Tasks by name: each task is a package of bgr.tasks that registers its terms here (or any module that calls
`register_task`), so a second task is a new module, not an edit.

A task is its configuration dataclass and three sets of pure terms, each `(frame, config) -> (N, ...)`
over the task's per-step snapshot: observations by key, rewards by name (weighted by the config),
terminations by name (an episode ends when any holds). The env composes them.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from bgr.errors import BgrError

Term = Callable[[Any, Any], np.ndarray]


class UnknownTaskError(BgrError, KeyError):
    """A task name that no module registered."""

    def __str__(self) -> str:          # KeyError would quote the message
        return str(self.args[0])


@dataclass(frozen=True)
class Task:
    """One task: its config class (a default instance is the training task) and its terms."""

    name: str
    summary: str
    config: type
    observations: Mapping[str, Term]
    rewards: Mapping[str, Term]
    reward_weights: Callable[[Any], Mapping[str, float]]     # config -> weight of each reward term
    terminations: Mapping[str, Term]
    # (robot, config, table_z) -> (offset, scale) of every observation key and of "student_observation"
    observation_scales: Callable[..., Mapping[str, tuple[np.ndarray, np.ndarray]]]

    def observe(self, frame, cfg) -> dict[str, np.ndarray]:
        return {k: term(frame, cfg) for k, term in self.observations.items()}

    def reward_terms(self, frame, cfg) -> dict[str, np.ndarray]:
        return {k: term(frame, cfg) for k, term in self.rewards.items()}

    def termination_terms(self, frame, cfg) -> dict[str, np.ndarray]:
        return {k: term(frame, cfg) for k, term in self.terminations.items()}


_TASKS: dict[str, Task] = {}


def register_task(task: Task) -> Task:
    """Add `task` under its name (a second task of the same name is an error: names must stay unambiguous)."""
    if not isinstance(task, Task):
        raise TypeError(f"register_task: expected a bgr.tasks.registry.Task, got {type(task).__name__}")
    old = _TASKS.get(task.name)
    if old is not None and old is not task:
        raise ValueError(f"register_task: a task named {task.name!r} is already registered ({old.summary})")
    _TASKS[task.name] = task
    return task


def _discover() -> None:
    """Import every package of bgr.tasks, so that the tasks shipped with bgr have registered themselves."""
    package = importlib.import_module("bgr.tasks")
    for info in pkgutil.iter_modules(package.__path__):
        if info.ispkg:
            importlib.import_module(f"bgr.tasks.{info.name}")


def task_names() -> tuple[str, ...]:
    """The registered task names, sorted."""
    _discover()
    return tuple(sorted(_TASKS))


def get_task(name: str) -> Task:
    """The task registered as `name`; an unknown name is a UnknownTaskError naming the known ones."""
    known = task_names()
    if name not in _TASKS:
        raise UnknownTaskError(f"unknown task {name!r}; expected one of: {', '.join(known)}")
    return _TASKS[name]

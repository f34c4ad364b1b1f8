"""Run one cell of the transfer suite (an `evaluate` call) and reduce it to the figures the report needs."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

import bgr.evaluate as evaluation
from bgr.tasks.grasp_lift.evaluation import EvalProtocol
from bgr.transfer.stats import wilson_interval
from bgr.transfer.sweep import Cell, perturbation_params


def cell_figures(summary: dict) -> dict:
    """Success with its 95 % Wilson interval, time to hold and faults from an `evaluate` summary."""
    outcomes = summary["outcomes"]
    valid = [o for o in outcomes if not o["physics_fault"]]
    successes = sum(bool(o["success"]) for o in valid)
    low, high = wilson_interval(successes, len(valid))
    holds = [o["time_to_hold_s"] for o in valid if o["success"]]
    return {
        "episodes": len(outcomes),
        "valid_episodes": len(valid),
        "successes": successes,
        "success": successes / len(valid) if valid else 0.0,
        "ci_low": low,
        "ci_high": high,
        "time_to_hold_s": float(np.mean(holds)) if holds else None,
        "physics_faults": len(outcomes) - len(valid),
        "fault_rate": (len(outcomes) - len(valid)) / len(outcomes) if outcomes else 0.0,
        "per_attempt_success": summary.get("per_attempt_success"),
        "wall_time_s": summary.get("wall_time_s"),
    }


def cell_key(cell: Cell, *, checkpoint_sha256: str, robot_yaml_sha256: str, objects: str, seed: int,
             protocol: EvalProtocol) -> dict:
    """Everything a cell's result depends on; a stored result is reused only when its key is equal."""
    return {"engine": cell.engine, "perturbation": cell.name,
            "perturbation_params": perturbation_params(cell.perturbation),
            "episodes": cell.episodes, "checkpoint_sha256": checkpoint_sha256, "robot_yaml_sha256": robot_yaml_sha256,
            "objects": objects, "seed": seed, "protocol": asdict(protocol)}


def run_cell(cell: Cell, spec, checkpoint: str, *, objects, seed: int, protocol: EvalProtocol,
             threads: int = 0, evaluate=None, progress: bool = False) -> dict:
    """Evaluate the checkpoint on the cell's engine under its perturbation; figures plus the outcomes.

    progress: the evaluation's own progress line (episodes done, ETA) on stderr, for long cells.
    """
    summary = (evaluate or evaluation.evaluate)(cell.engine, spec, checkpoint, episodes=cell.episodes, seed=seed, threads=threads,
                       protocol=protocol, objects=objects, perturbation=cell.perturbation,
                       **({"progress": True} if progress else {}))
    if summary.get("perturbation") not in (None, asdict(cell.perturbation), perturbation_params(cell.perturbation)):
        raise RuntimeError(f"evaluate reported perturbation {summary.get('perturbation')!r} for cell "
                           f"{cell.engine}/{cell.name}, expected {asdict(cell.perturbation)!r}")
    outcomes = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in o.items()}   # valid JSON
                for o in summary["outcomes"]]
    return {**cell_figures(summary), "outcomes": outcomes,
            "bgr_version": summary.get("bgr_version")}

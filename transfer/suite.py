"""`run_transfer`: the engine matrix and the perturbation sweeps of one checkpoint, resumable, with its report."""

from __future__ import annotations

import datetime as _dt
import sys
import time
from pathlib import Path

from bgr.evaluate import resolve_objects
from bgr.learn.checkpoint import robot_fingerprint
from bgr.provenance import report_path
from bgr.robot.loader import load_robot
from bgr.robot.spec import RobotSpec
from bgr.tasks.grasp_lift.evaluation import EvalProtocol
from bgr.transfer.cellrun import cell_key, run_cell
from bgr.transfer.cellstore import TransferError, cell_path, load_cell, save_cell
from bgr.transfer.certificate import write_certificate
from bgr.transfer.estimate import cell_seconds, plan_seconds
from bgr.transfer.provenance import subject, training_engine_of, versions
from bgr.transfer.report import write_report
from bgr.transfer.rules import judge
from bgr.transfer.stats import mcnemar_exact
from bgr.transfer.sweep import Cell, perturbation_params, plan_cells
from bgr.transfer.thresholds import Thresholds, load_thresholds

ENGINES = ("mujoco", "pybullet", "sapien")
REPORT_FORMAT = "bgr-transfer-report/1"


def _log(progress: bool, msg: str) -> None:
    if progress:
        print(msg, file=sys.stderr, flush=True)


def _minutes(s: float) -> str:
    return f"{s / 60:.1f} min" if s >= 90 else f"{s:.0f} s"


def default_out(checkpoint_sha256: str, quick: bool) -> Path:
    """runs/transfer-<sha256[:12]>-quick|full: a rerun of the same command resumes in the same folder."""
    return Path("runs") / f"transfer-{checkpoint_sha256[:12]}-{'quick' if quick else 'full'}"


def run_transfer(checkpoint: str | Path, robot: str | Path | RobotSpec = "default", objects: str = "ycb-proxy",
                 engines: tuple[str, ...] = ENGINES, quick: bool = False, episodes: int | None = None,
                 seed: int = 0, out: str | Path | None = None, *, nominal_episodes: int | None = None,
                 perturbations: tuple[str, ...] | None = None, thresholds: Thresholds | str | Path | None = None,
                 training_engine: str | None = None, protocol: EvalProtocol = EvalProtocol(), threads: int = 0,
                 asset_dir=None, progress: bool = True, evaluate=None) -> dict:
    """Run the cells not yet in `out`, then write transfer.json, transfer.md, heat maps and certificate.json.

    `out` defaults to `default_out(...)`. Every cell uses the same seed, and episode e draws its
    object (e mod K) and pose from its own seeded generator, with no training randomisation: each
    engine and perturbation sees the same draws, the nominal cells form the deterministic engine
    matrix and every drop is a paired comparison. `evaluate` replaces bgr.evaluate.evaluate (tests).
    """

    engines = tuple(dict.fromkeys(engines))
    if not engines:
        raise ValueError("engines: expected at least one engine")
    spec = robot if isinstance(robot, RobotSpec) else load_robot(robot, asset_dir=asset_dir)
    subj = subject(checkpoint, spec)
    out = Path(out) if out is not None else default_out(subj.checkpoint_sha256, quick)
    t = thresholds if isinstance(thresholds, Thresholds) else load_thresholds(thresholds)
    if training_engine is None:
        found, source = training_engine_of(subj.checkpoint)
        training_engine, how = (found, source) if found else ("mujoco", f"default ({source})")
    else:
        how = "given"
    if not isinstance(objects, (str, Path)):
        raise TypeError(f"objects: expected an object set name or folder, got {type(objects).__name__}")
    objects = str(objects)

    resolve_objects(objects)     # an unknown set or a bad folder fails now, not after the first cells
    cells = plan_cells(engines, training_engine, quick, episodes, nominal_episodes, perturbations)
    keyed = {"checkpoint_sha256": subj.checkpoint_sha256, "robot_yaml_sha256": subj.robot_yaml_sha256,
             "objects": objects, "seed": seed, "protocol": protocol}
    todo = [c for c in cells if load_cell(cell_path(out, c), cell_key(c, **keyed)) is None]
    _log(progress, f"transfer: {len(cells)} cells ({len(cells) - len(todo)} already in {out}), "
                   f"estimated {_minutes(plan_seconds(todo, protocol.window_s))} on an idle 2-core machine")
    results: list[tuple[Cell, dict]] = []
    left, spent, expected = plan_seconds(todo, protocol.window_s), 0.0, 0.0
    for i, cell in enumerate(cells):
        path, key = cell_path(out, cell), cell_key(cell, **keyed)
        result = load_cell(path, key)
        if result is None:
            start = time.perf_counter()
            result = run_cell(cell, spec, str(subj.checkpoint), objects=objects, seed=seed, protocol=protocol,
                              threads=threads, evaluate=evaluate, progress=progress and evaluate is None)
            save_cell(path, key, result)
            took, estimate = time.perf_counter() - start, cell_seconds(cell, protocol.window_s)
            spent, expected, left = spent + took, expected + estimate, left - estimate
            # The ETA scales the remaining estimate by how this machine has kept to it so far.
            _log(progress, f"[{i + 1}/{len(cells)}] {cell.engine} / {cell.name}: "
                           f"{result['successes']}/{result['valid_episodes']} "
                           f"[{result['ci_low']:.2f}, {result['ci_high']:.2f}] in {took:.0f} s "
                           f"(estimate {estimate:.0f} s); about {_minutes(max(left, 0.0) * spent / expected)} left")
        results.append((cell, result))
    report = build_report(results, subj=subj, spec=spec, objects=objects, training_engine=training_engine,
                          training_engine_source=how, engines=engines, quick=quick, seed=seed, protocol=protocol,
                          thresholds=t)
    write_report(report, out)
    write_certificate(report, t, out / "certificate.json")
    report["out"] = str(out)
    _log(progress, f"transfer: {'PASS' if report['verdict']['passed'] else 'FAIL'}; wrote {out / 'transfer.json'}, "
                   f"{out / 'transfer.md'}, heat maps and {out / 'certificate.json'}")
    return report


def paired_baseline(reference: dict, episodes: int) -> float:
    """The training engine's nominal success over episodes 0..episodes-1 (the draws a cell of that size saw).

    Episode e has the same object and pose draw in every cell (its own seeded generator), so a
    64-episode cell is compared with the nominal outcome of exactly those 64 draws, not with all
    200: a drop is a paired difference, free of which objects the shorter cell happened to see.
    """
    outcomes = reference.get("outcomes") or []
    if not outcomes or "episode" not in outcomes[0] or episodes >= reference["episodes"]:
        return reference["success"]
    same = [o for o in outcomes if o["episode"] < episodes and not o["physics_fault"]]
    return sum(bool(o["success"]) for o in same) / len(same) if same else reference["success"]


def paired_counts(reference: dict, cell: dict) -> dict | None:
    """{lost, gained, p_value}: episodes of `cell` paired by index with the reference's same draws.

    lost = the reference held the object and the cell did not, gained = the reverse (episodes with a
    physics fault on either side left out); p_value: exact McNemar test of "no change". None when
    the results carry no per-episode outcomes.
    """
    ref = {o["episode"]: o for o in reference.get("outcomes") or [] if "episode" in o and not o["physics_fault"]}
    mine = [o for o in cell.get("outcomes") or [] if "episode" in o and not o["physics_fault"]]
    if not ref or not mine:
        return None
    pairs = [(bool(ref[o["episode"]]["success"]), bool(o["success"])) for o in mine if o["episode"] in ref]
    lost = sum(r and not c for r, c in pairs)
    gained = sum(c and not r for r, c in pairs)
    return {"lost": lost, "gained": gained, "p_value": mcnemar_exact(lost, gained)}


def build_report(results: list[tuple[Cell, dict]], *, subj, spec: RobotSpec, objects: str, training_engine: str,
                 training_engine_source: str, engines: tuple[str, ...], quick: bool, seed: int,
                 protocol: EvalProtocol, thresholds: Thresholds) -> dict:
    """transfer.json's content: provenance, the nominal matrix, every cell with its drop, the verdict."""
    from dataclasses import asdict


    nominal = {c.engine: r["success"] for c, r in results if c.is_nominal}
    if training_engine not in nominal:
        raise TransferError(f"no nominal cell on the training engine {training_engine!r}")
    reference = next(r for c, r in results if c.is_nominal and c.engine == training_engine)
    cells = []
    for c, r in results:
        base = paired_baseline(reference, r["episodes"])
        retained = r["success"] / base if base > 0 else None
        cells.append({"engine": c.engine, "perturbation": c.name, "params": perturbation_params(c.perturbation),
                      **{k: v for k, v in r.items() if k != "outcomes"}, "baseline": base,
                      "retained": retained, "drop": None if retained is None else 1.0 - retained,
                      "paired": paired_counts(reference, r)})
    return {
        "format": REPORT_FORMAT,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "checkpoint": report_path(subj.checkpoint), "checkpoint_sha256": subj.checkpoint_sha256,
        "robot": spec.name, "robot_yaml": report_path(subj.robot_yaml), "robot_yaml_sha256": subj.robot_yaml_sha256,
        "robot_fingerprint": robot_fingerprint(spec),
        "objects": objects, "engines": list(engines), "quick": quick,
        "training_engine": training_engine, "training_engine_source": training_engine_source,
        "seed": seed,
        "seeds": {"evaluation": seed, "note": "every cell uses this seed: identical object draws on every engine "
                                              "and under every perturbation; no training randomisation"},
        "protocol": asdict(protocol),
        "versions": versions(engines),
        "nominal": nominal,
        "cells": cells,
        "cells_wall_time_s": sum(r.get("wall_time_s") or 0.0 for _, r in results),
        "thresholds": thresholds.to_dict(),
        "verdict": judge(nominal, cells, training_engine, thresholds),
    }

"""The paper's Table II: each method (a row) through each protocol (a column), as Markdown and JSON.

Rows: scripted closure; the learned policy with the timer arm (lift 5 s after engaging: the paper's
"without grasp-score feedback"); the learned policy with its score-driven arm (ours); optionally
the shipped teacher. Columns: static objects grasped per object set, per-attempt success, time to
hold and re-grasps per episode (first set), dynamic success, workspace success outside the
training box (cells weigh equally). Every run also writes its own report folder.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import bgr
from bgr.evaluate import evaluate
from bgr.io import atomic_write_json, atomic_write_text
from bgr.report import jsonable, write_report
from bgr.tasks.grasp_lift.evaluation import EvalProtocol
from bgr.tasks.grasp_lift.protocols import DynamicProtocol, WorkspaceGrid


@dataclass(frozen=True)
class Row:
    """One method of the table: a label, the policy and the arm (None: the method's own)."""

    label: str
    policy: str
    arm: str | None = None


def table2_rows(policy: str = "student", with_teacher: bool = False) -> tuple[Row, ...]:
    rows = (Row("scripted closure", "scripted"), Row(f"{policy} + timer arm (no grasp score)", policy, "timer"),
            Row(f"{policy} (ours)", policy))
    return rows + ((Row("teacher (privileged)", "teacher"),) if with_teacher else ())


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def row_figures(runs: dict, sets: list[str]) -> dict:
    """The table cells of one row from its run summaries (keys 'static:SET', 'dynamic', 'workspace')."""
    first = runs[f"static:{sets[0]}"]
    return {
        "objects_grasped": {s: runs[f"static:{s}"]["objects_grasped"] for s in sets},
        "per_attempt_success": {s: runs[f"static:{s}"]["per_attempt_success"] for s in sets},
        "time_to_hold_s": {s: runs[f"static:{s}"]["time_to_hold_s"] for s in sets},
        "regrasps_mean": first.get("regrasps_mean"),
        "successes_after_regrasp": first.get("successes_after_regrasp"),
        "static_episodes": {s: runs[f"static:{s}"]["valid_episodes"] for s in sets},
        "dynamic_success": runs["dynamic"]["objects_grasped"] if "dynamic" in runs else None,
        "workspace_outside_box": runs["workspace"]["workspace"]["success_outside_box"] if "workspace" in runs else None,
        "workspace_inside_box": runs["workspace"]["workspace"]["success_inside_box"] if "workspace" in runs else None,
    }


def table2_markdown(table: dict) -> str:
    """The table in the paper's layout (one row per method, one column per protocol)."""
    sets = table["object_sets"]
    head = ([f"objects grasped ({s})" for s in sets] + [f"per-attempt ({s})" for s in sets]
            + [f"time to hold ({s})" for s in sets] + ["re-grasps / episode", "dynamic success",
                                                       "workspace (outside box)", "workspace (inside box)"])
    lines = [f"# {table['title']}", "", "| method | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for row in table["rows"]:
        f = row["figures"]
        tth = [("n/a" if f["time_to_hold_s"][s] is None else f"{f['time_to_hold_s'][s]:.2f} s") for s in sets]
        cells = ([_pct(f["objects_grasped"][s]) for s in sets] + [_pct(f["per_attempt_success"][s]) for s in sets]
                 + tth + ["n/a" if f["regrasps_mean"] is None else f"{f['regrasps_mean']:.2f}",
                          _pct(f["dynamic_success"]), _pct(f["workspace_outside_box"]), _pct(f["workspace_inside_box"])])
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    lines += ["", "Episodes: " + ", ".join(f"{k} {v}" for k, v in table["episodes"].items()) + ".",
              f"Command: `{table.get('command', '(Python API)')}`; bgr {table['bgr_version']}; backend "
              f"{table['backend']}; seed {table['seed']}.", ""]
    for row in table["rows"]:
        for key, run in row["runs"].items():
            sha = run.get("checkpoint_sha256")
            lines.append(f"- {row['label']} / {key}: `{row['folders'][key]}/report.md`"
                         + (f" (checkpoint sha256 `{sha[:16]}...`)" if sha else ""))
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Table2Request:
    """What `bgr eval --table2` asks for: the policy, its object sets and each protocol's episode count."""

    backend: str = "mujoco"
    robot: str = "default"
    asset_dir: Path | None = None
    policy: str = "student"
    object_sets: tuple[str, ...] = ("default",)
    episodes: int = 200
    dynamic_episodes: int = 100
    cell_episodes: int = 10
    grid: WorkspaceGrid = WorkspaceGrid()
    seed: int = 0
    num_envs: int = 0
    threads: int = 0
    protocol: EvalProtocol = EvalProtocol()
    dynamic: DynamicProtocol = DynamicProtocol()
    with_teacher: bool = False


def table2(req: Table2Request, out: str | Path | None = None, progress: bool = True, command: str | None = None) -> dict:
    """Run every row through every protocol; write each run's report under `out` (if given) and return the table."""
    sets = [str(s) for s in req.object_sets]
    if not sets:
        raise ValueError("table2: object_sets is empty")
    common = dict(seed=req.seed, num_envs=req.num_envs, threads=req.threads, asset_dir=req.asset_dir,
                  protocol=req.protocol, progress=progress)
    rows = []
    for row in table2_rows(req.policy, req.with_teacher):
        jobs = [(f"static:{s}", dict(task="static", objects=s, episodes=req.episodes)) for s in sets]
        jobs += [("dynamic", dict(task="dynamic", objects=sets[0], episodes=req.dynamic_episodes, dynamic=req.dynamic)),
                 ("workspace", dict(task="workspace", objects=sets[0], episodes=req.cell_episodes, grid=req.grid))]
        runs, folders = {}, {}
        for key, kw in jobs:
            s = evaluate(req.backend, req.robot, row.policy, arm=row.arm, **common, **kw)
            if command:
                s["command"] = f"{command}  [row {row.label!r}, {key}]"
            runs[key] = s
            folders[key] = f"{slug(row.label)}/{slug(key)}"
            if out is not None:
                write_report(Path(out) / folders[key], s)
        rows.append({"label": row.label, "policy": row.policy, "arm": row.arm or "own",
                     "figures": row_figures(runs, sets), "folders": folders,
                     "runs": {k: {kk: vv for kk, vv in v.items() if kk != "outcomes"} for k, v in runs.items()}})
    first = rows[0]["runs"][f"static:{sets[0]}"]
    grid = req.grid
    table = {"title": f"Table II: methods x protocols on {req.backend} / {first['robot']}", "backend": req.backend,
             "robot": first["robot"], "policy": req.policy, "object_sets": sets, "seed": req.seed,
             "episodes": {"static (per set)": req.episodes, "dynamic": req.dynamic_episodes,
                          f"workspace (per cell, {grid.nx} x {grid.ny} grid)": req.cell_episodes},
             "grid": {"nx": grid.nx, "ny": grid.ny, "x_range": list(grid.x_range), "y_range": list(grid.y_range)},
             "bgr_version": bgr.__version__, "command": command, "rows": rows}
    if out is not None:
        atomic_write_json(Path(out) / "table2.json", jsonable(table))
        atomic_write_text(Path(out) / "table2.md", table2_markdown(table))
    return table

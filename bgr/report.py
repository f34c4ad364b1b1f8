"""Evaluation reports: results.json (stable keys, atomic), report.md with provenance, and the figures as PNG.

Every number in a report can be traced to the command, package version, checkpoint hash, backend,
object set and seeds that made it; those are written next to it.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from bgr.io import atomic_write_bytes, atomic_write_json, atomic_write_text
from bgr.tasks.grasp_lift.evaluation import FAILURE_MODES, arm_rows, fault_breakdown, grasped_label

FIGSIZE = (6.4, 4.8)     # inches; at DPI the PNGs are 640 x 480 pixels
DPI = 100
MAX_BARS = 80            # more objects than this: bars per shape family (name without its trailing number)
BOX_COLOUR = "tab:orange"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)    # no bbox_inches="tight": the size stays FIGSIZE * DPI
    _pyplot().close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def family(name: str) -> str:
    """The shape family of an object name: its tokens without digits ("rnd0_0042_hull" -> "hull", "sq_7" -> "sq")."""
    tokens = [t for t in re.split(r"[_\-]", name) if t and not any(c.isdigit() for c in t)]
    return "_".join(tokens) or name


def per_object_rates(per_object: dict) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(labels, success rates, episodes) per object, or per family when there are more than MAX_BARS objects."""
    groups: dict[str, list[int]] = {}
    many = len(per_object) > MAX_BARS
    for name, e in per_object.items():
        g = groups.setdefault(family(name) if many else name, [0, 0])
        g[0] += e["grasped"]
        g[1] += e["episodes"]
    labels = sorted(groups, key=lambda k: (-groups[k][0] / max(groups[k][1], 1), k))
    n = np.array([groups[k][1] for k in labels])
    return labels, np.array([groups[k][0] for k in labels]) / np.maximum(n, 1), n


def per_object_chart(path: str | Path, per_object: dict, title: str) -> Path:
    """Horizontal bars of objects grasped per object (or per shape family for large sets)."""
    plt = _pyplot()
    labels, rate, n = per_object_rates(per_object)
    # Up to 25 bars fit FIGSIZE; more grow the figure by 0.15 in (15 px) per bar so labels stay legible.
    fig, ax = plt.subplots(figsize=(FIGSIZE[0], max(FIGSIZE[1], 0.15 * len(labels) + 1.0)))
    y = np.arange(len(labels))
    ax.barh(y, 100 * rate, color="tab:blue")
    ax.set_yticks(y, [f"{k} ({c})" for k, c in zip(labels, n)], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlim(0, 100)
    ax.set_xlabel("objects grasped (%)  [label: object (episodes)]")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, Path(path))


def workspace_heatmap(path: str | Path, figures: dict, title: str) -> Path:
    """Grasp success over the table (x, y in metres from the robot base), training box outlined."""
    plt = _pyplot()
    from matplotlib.patches import Rectangle

    g, box = figures["grid"], figures["training_box"]
    nx, ny = g["nx"], g["ny"]
    rate = np.array([np.nan if v is None else v for v in figures["cell_success"]], float).reshape(ny, nx)
    (x0, x1), (y0, y1) = g["x_range"], g["y_range"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    im = ax.imshow(100 * rate, origin="lower", extent=(x0, x1, y0, y1), vmin=0, vmax=100, cmap="viridis",
                   aspect="equal", interpolation="nearest")
    fig.colorbar(im, ax=ax, label="grasp success (%)")
    centres = np.asarray(figures["cell_centres"]).reshape(ny, nx, 2)
    for iy in range(ny):
        for ix in range(nx):
            v = rate[iy, ix]
            ax.text(*centres[iy, ix], "-" if np.isnan(v) else f"{100 * v:.0f}", ha="center", va="center",
                    fontsize=7, color="white" if np.isnan(v) or v < 0.6 else "black")
    ax.add_patch(Rectangle((box["x"][0], box["y"][0]), box["x"][1] - box["x"][0], box["y"][1] - box["y"][0],
                           fill=False, edgecolor=BOX_COLOUR, linewidth=2.0, label="training spawn box"))
    ax.set_xlabel("x (m, from the robot base)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, Path(path))


def provenance_rows(s: dict) -> list[tuple[str, str]]:
    """The rows of the report's provenance table."""
    rows = [("command", f"`{s.get('command', '(Python API)')}`"), ("bgr version", s.get("bgr_version", "?")),
            ("backend", s["backend"]), ("robot", s["robot"]), ("policy", s["policy"]),
            ("arm", s.get("arm", "own")), ("task", s.get("task", "static")),
            ("object set", f"{s.get('objects', 'default')} ({s.get('object_count', '?')} objects)"),
            ("seed", f"{s['seed']} ({s.get('seeding', '')})"), ("perturbation", str(s.get("perturbation", {}).get("name", "nominal")))]
    if "checkpoint_sha256" in s:
        rows += [("checkpoint", f"`{s['checkpoint']}`"), ("checkpoint sha256", f"`{s['checkpoint_sha256']}`")]
    p = s.get("protocol", {})
    rows += [("protocol", ", ".join(f"{k} {v}" for k, v in p.items())),
             ("episodes", f"{s['episodes']} ({s['valid_episodes']} without a physics fault)"),
             ("wall time", f"{s['wall_time_s']:.0f} s with {s.get('num_envs', '?')} worlds")]
    return rows


def failure_lines(s: dict) -> list[str]:
    """report.md's "Failures" section: where the failed episodes stopped, in total and per object (most failed first)."""
    modes = s.get("failure_modes") or {}
    if not modes:
        return []
    lines = ["", "## Failures", "", "| where the failed episodes stopped | episodes |", "|---|---|"]
    lines += [f"| {FAILURE_MODES.get(k, k)} (`{k}`) | {v} |" for k, v in modes.items()]
    failed = [(k, e) for k, e in s["per_object"].items() if e.get("failures")]
    failed.sort(key=lambda ke: (-(ke[1]["episodes"] - ke[1]["grasped"]), ke[0]))
    lines += ["", "| object | size (cm) | mass (kg) | failed / episodes | where they stopped |", "|---|---|---|---|---|"]
    for name, e in failed:
        size = " x ".join(f"{v:g}" for v in e.get("size_cm", [])) or "?"
        where = ", ".join(f"{k} {v}" for k, v in sorted(e["failures"].items(), key=lambda kv: (-kv[1], kv[0])))
        lines.append(f"| {name} | {size} | {e.get('mass_kg', '?')} | {e['episodes'] - e['grasped']} / {e['episodes']} "
                     f"| {where} |")
    return lines


def report_markdown(s: dict, figures: list[str]) -> str:
    """report.md of one evaluation."""
    tth = s["time_to_hold_s"]
    lines = [f"# Evaluation: {s['policy']} ({s.get('task', 'static')}) on {s['backend']}", "",
             "| figure | value |", "|---|---|",
             f"| {grasped_label(s)} | {_pct(s['objects_grasped'])} |",
             f"| per-attempt success | {_pct(s['per_attempt_success'])} ({s['attempts']} attempts) |",
             f"| mean time to hold | {'n/a' if tth is None else f'{tth:.2f} s'} |",
             f"| re-grasps per episode | {s.get('regrasps_mean', 0.0):.2f} "
             f"({s.get('successes_after_regrasp', 0)} successes after a re-grasp) |",
             f"| physics faults | {s['physics_faults']}{fault_breakdown(s)} |"]
    lines += [f"| {k} | {v} |" for k, v in arm_rows(s)]
    if "dynamic" in s:
        d = s["dynamic"]
        lines += [f"| dynamic: moved at | {d['move_at_s']} s, mean {100 * d['mean_move_m']:.1f} cm "
                  f"(min {100 * d['min_move']:.0f} cm); {d['engaged_before_move']} engaged before the move |",
                  f"| dynamic: objects | {', '.join(d['objects'])} |"]
    if "workspace" in s:
        w = s["workspace"]
        lines += [f"| workspace: inside the training box | {_pct(w['success_inside_box'])} |",
                  f"| workspace: outside the training box | {_pct(w['success_outside_box'])} |"]
    if "rho" in s:
        r = s["rho"]
        lines += ["| Spearman rho (score vs epsilon) | " + ", ".join(
            f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()) + " |"]
    lines += failure_lines(s)
    lines += ["", "## Provenance", "", "| | |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in provenance_rows(s)]
    if figures:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def jsonable(obj):
    """`obj` with numpy scalars and arrays as Python values and NaN/inf as None (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def write_report(out: str | Path, summary: dict) -> list[Path]:
    """Write results.json, the figures and report.md into folder `out`; returns the written paths."""
    out = Path(out)
    written = [atomic_write_json(out / "results.json", jsonable(summary))]
    figures = []
    title = f"{summary['policy']} ({summary.get('task', 'static')}), {summary['backend']}, objects {summary.get('objects')}"
    if summary.get("task") == "workspace":
        w = summary["workspace"]
        per_cell = max(w["cell_episodes"]) if w["cell_episodes"] else 0
        written.append(workspace_heatmap(out / "workspace.png", w, f"{title}, {per_cell} episodes per cell"))
    else:
        written.append(per_object_chart(out / "per_object.png", summary["per_object"], title))
    figures.append(written[-1].name)
    written.append(atomic_write_text(out / "report.md", report_markdown(summary, figures)))
    return written

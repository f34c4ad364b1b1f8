"""`bgr curves`: learning curves of run folders (bgr.learn.curves)."""

from __future__ import annotations

from pathlib import Path

from bgr.cli.flags import output_file, positive_int
from bgr.learn.curves import plot_curves


def register(sub) -> None:
    p = sub.add_parser("curves", help="learning curves (success vs wall-clock and env frames) of run folders")
    p.add_argument("runs", nargs="+", help="run folders, optionally labelled: teacher=runs/teacher-1")
    p.add_argument("--window", type=positive_int, default=10, help="moving-average window (iterations)")
    p.add_argument("--success-only", action="store_true", help="leave out the reached-lift fraction")
    p.add_argument("--out", type=Path, default=Path("curves.png"), help="PNG file to write")
    p.set_defaults(execute=run)


def labelled_runs(items: list[str]) -> dict[str, Path]:
    """{label: run folder} of `LABEL=RUN` or `RUN` items (the folder's name is the label)."""
    runs = {}
    for item in items:
        label, _, path = item.rpartition("=")
        runs[label or Path(path).name] = Path(path)
    return runs


def run(ns) -> int:
    out = output_file(ns.out)
    print(f"wrote {plot_curves(labelled_runs(ns.runs), out, window=ns.window, lifted=not ns.success_only)}")
    return 0

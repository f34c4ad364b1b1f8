"""`bgr compare-backends`: the same evaluation (seeds, objects, robot) on several engines, one table."""

from __future__ import annotations

from pathlib import Path

from bgr.backends import available_backends
from bgr.evaluate import evaluate
from bgr.io import atomic_write_json, atomic_write_text
from bgr.tasks.perturbations import Perturbation

ROWS = (
    ("objects grasped", lambda s: f"{100 * s['objects_grasped']:.1f} %"),
    ("per-attempt success", lambda s: f"{100 * s['per_attempt_success']:.1f} %"),
    ("mean time to hold", lambda s: "n/a" if s["time_to_hold_s"] is None else f"{s['time_to_hold_s']:.2f} s"),
    ("re-grasps per episode", lambda s: f"{s.get('regrasps_mean', 0.0):.2f}"),
    ("physics faults", lambda s: str(s["physics_faults"])),
    ("episodes", lambda s: str(s["episodes"])),
    ("wall time", lambda s: f"{s['wall_time_s']:.0f} s"),
)


def comparison_markdown(results: dict[str, dict], title: str) -> str:
    """A Markdown table with one column per engine."""
    names = list(results)
    lines = [f"# {title}", "", "| | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for label, fmt in ROWS:
        lines.append(f"| {label} | " + " | ".join(fmt(results[n]) for n in names) + " |")
    return "\n".join(lines) + "\n"


def comparison_table(results: dict[str, dict]) -> str:
    """The same table as fixed-width text for the terminal."""
    names = list(results)
    width = max(len(label) for label, _ in ROWS)
    cells = [[fmt(results[n]) for n in names] for _, fmt in ROWS]
    col = [max(len(n), *(len(row[i]) for row in cells)) for i, n in enumerate(names)]
    head = " " * width + "  " + "  ".join(f"{n:>{col[i]}}" for i, n in enumerate(names))
    body = [f"{label:<{width}}  " + "  ".join(f"{row[i]:>{col[i]}}" for i in range(len(names)))
            for (label, _), row in zip(ROWS, cells)]
    return "\n".join([head, "-" * len(head), *body])


def compare_backends(backends: list[str], robot="default", policy: str = "scripted", episodes: int = 50,
                     seed: int = 0, threads: int = 0, asset_dir=None, *, objects="default", arm: str | None = None,
                     task: str = "static", perturbation: Perturbation = Perturbation()) -> dict[str, dict]:
    """evaluate() on every engine with the same robot, policy, objects, protocol, perturbation and seeds."""
    return {b: evaluate(b, robot, policy, episodes, seed, threads=threads, asset_dir=asset_dir, progress=True,
                        objects=objects, arm=arm, task=task, perturbation=perturbation)
            for b in backends}


def run_compare_cli(args) -> int:
    from bgr.cli import perturbation_of
    from bgr.evaluate import command_line

    backends = args.backends.split(",") if args.backends else available_backends()
    arm = None if args.arm == "own" else args.arm
    perturbation = perturbation_of(args)
    results = compare_backends(backends, args.robot, args.policy, args.episodes, args.seed, args.threads,
                               args.asset_dir, objects=args.objects, arm=arm, task=args.task, perturbation=perturbation)
    first = next(iter(results.values()))
    perturbed = "" if perturbation == Perturbation() else f", perturbation {perturbation.name}"
    title = (f"{args.policy}{'' if arm is None else ' + timer arm'} on {first['robot']}, {args.task} protocol, "
             f"objects {args.objects}{perturbed}, {args.episodes} episodes, seed {args.seed}, "
             f"bgr {first['bgr_version']}")
    for r in results.values():
        r["command"] = command_line(args, "compare-backends")
    print(title)
    print(comparison_table(results))
    if args.out is not None:
        out = Path(args.out)
        atomic_write_json(out / "compare.json", results)
        atomic_write_text(out / "compare.md", comparison_markdown(results, title))
        print(f"wrote {out / 'compare.json'} and {out / 'compare.md'}")
    return 0

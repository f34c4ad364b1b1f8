"""`bgr eval`: one evaluation protocol for a policy (bgr.evaluate), or with --table2 the paper's Table II."""

from __future__ import annotations

from pathlib import Path

from bgr.arm_eval import ARM_MODULES, ArmEval
from bgr.cli.flags import (backend_flag, check_backends, command_line, evaluation_flags, non_negative_float,
                           output_folder, perturb_flag, perturbation_of, positive_float, positive_int, robot_flags)
from bgr.errors import UsageError
from bgr.evaluate import EvalRequest, eval_title, evaluate_request
from bgr.experiments.table2 import Table2Request, table2, table2_markdown
from bgr.report import write_report
from bgr.tasks.grasp_lift.evaluation import EvalProtocol, format_table
from bgr.tasks.grasp_lift.protocols import DynamicProtocol, WorkspaceGrid
from bgr.tasks.scenes import SCENES


def register(sub) -> None:
    ev = sub.add_parser("eval", help="evaluate a policy with the paper's protocol")
    backend_flag(ev)
    robot_flags(ev)
    evaluation_flags(ev, policy="student", objects="default", episodes=50,
                     policy_help="student or teacher (the shipped policies), scripted (baseline), or a checkpoint "
                                 "file (RUN/policy.pt)",
                     objects_help="object set name (see docs/evaluation.md) or a folder of imported objects; with "
                                  "--table2 a comma-separated list, one static column each",
                     episodes_help="episodes (workspace: per grid cell; --table2: per static cell)")
    ev.add_argument("--arm", choices=("own", *ARM_MODULES), default="own",
                    help="own: the method's arm (scripted: timer 1.5 s, learned: grasp-score FSM); timer: lift 5 s "
                         "after engaging (the 'no grasp score' baseline); fsm, pick-place, track, lightbulb: that arm "
                         "module, with task success, arm jerk and obstacle contacts recorded (docs/arm_modules.md)")
    ev.add_argument("--arm-controller", choices=("dls", "qp"), default="dls",
                    help="palm twist to joint velocities: damped least squares (as in training) or the QP arm with "
                         "joint, velocity and collision constraints; default: %(default)s")
    ev.add_argument("--scene", choices=SCENES, default="table",
                    help="table (training), obstacles (boxes by the arm's path), bulb (a bulb in its socket, for "
                         "--arm lightbulb); MuJoCo only except table; default: %(default)s")
    ev.add_argument("--smooth-arm", action="store_true",
                    help="Ruckig-smooth the arm commands of --arm own/fsm/timer (the deployment modules always are)")
    ev.add_argument("--task", choices=("static", "dynamic", "workspace"), default="static",
                    help="evaluation protocol; default: %(default)s")
    ev.add_argument("--grid", default=None, help="workspace grid NX,NY (default 7,7)")
    ev.add_argument("--extent", default=None,
                    help="workspace extent XMIN,XMAX,YMIN,YMAX in metres from the robot base (default 0.30,0.75,-0.30,0.30)")
    ev.add_argument("--window", type=positive_float, default=30.0, help="seconds per episode; default: %(default)s")
    ev.add_argument("--move-at", type=non_negative_float, default=None,
                    help="dynamic: seconds after the start at which the object moves (default 0.5)")
    ev.add_argument("--quality", action="store_true",
                    help="record grasp score and Ferrari-Canny epsilon every step and report their correlation")
    ev.add_argument("--table2", action="store_true",
                    help="the paper's Table II: scripted, POLICY with the timer arm, POLICY; static, dynamic and "
                         "workspace columns")
    ev.add_argument("--teacher-row", action="store_true", help="--table2: add a row for the shipped teacher")
    ev.add_argument("--dynamic-episodes", type=positive_int, default=None,
                    help="--table2: dynamic episodes per row (default 100)")
    ev.add_argument("--cell-episodes", type=positive_int, default=None,
                    help="--table2: workspace episodes per grid cell (default 10)")
    perturb_flag(ev)
    ev.add_argument("--out", type=Path, default=None,
                    help="write DIR/results.json, DIR/report.md and figures (PNG)")
    ev.set_defaults(execute=run)


def check_mode_flags(ns) -> None:
    """Refuse options that the chosen mode would ignore (UsageError naming them)."""
    given = lambda name: getattr(ns, name, None) not in (None, False)  # noqa: E731
    if ns.table2:
        bad = [f"--{n}" for n, default in (("task", "static"), ("arm", "own")) if getattr(ns, n) != default]
        bad += ["--quality"] if ns.quality else []
        bad += ["--perturb"] if ns.perturb else []
        bad += [f"--{n.replace('_', '-')}" for n, default in (("arm_controller", "dls"), ("scene", "table"))
                if getattr(ns, n) != default] + (["--smooth-arm"] if ns.smooth_arm else [])
    else:
        bad = [f"--{n.replace('_', '-')}" for n in ("teacher_row", "dynamic_episodes", "cell_episodes") if given(n)]
        if ns.task != "workspace":
            bad += [f"--{n}" for n in ("grid", "extent") if given(n)]
        if ns.task != "dynamic" and given("move_at"):
            bad.append("--move-at")
    if bad:
        mode = "--table2" if ns.table2 else f"--task {ns.task}"
        verb = "does" if len(bad) == 1 else "do"
        raise UsageError(f"{', '.join(bad)} {verb} not apply with {mode}")


def workspace_grid(grid: str | None, extent: str | None):
    """WorkspaceGrid of `--grid NX,NY` and `--extent XMIN,XMAX,YMIN,YMAX` (defaults where None)."""
    g = WorkspaceGrid()
    try:
        nx, ny = (g.nx, g.ny) if grid is None else (int(v) for v in grid.split(","))
        x0, x1, y0, y1 = (*g.x_range, *g.y_range) if extent is None else (float(v) for v in extent.split(","))
        return WorkspaceGrid(nx, ny, (x0, x1), (y0, y1))
    except ValueError:
        raise UsageError(f"--grid NX,NY / --extent XMIN,XMAX,YMIN,YMAX: could not parse {grid!r} / {extent!r}") from None


def dynamic_protocol(move_at: float | None):
    return DynamicProtocol(move_at_s=0.5 if move_at is None else move_at)


def eval_request(ns):
    """The EvalRequest of `bgr eval` flags."""
    return EvalRequest(backend=ns.backend, robot=ns.robot, asset_dir=ns.asset_dir, policy=ns.policy,
                       objects=ns.objects, episodes=ns.episodes, seed=ns.seed, num_envs=ns.num_envs,
                       threads=ns.threads, arm=None if ns.arm == "own" else ns.arm, task=ns.task,
                       protocol=EvalProtocol(window_s=ns.window), dynamic=dynamic_protocol(ns.move_at),
                       grid=workspace_grid(ns.grid, ns.extent), record_quality=ns.quality,
                       perturbation=perturbation_of(ns.perturb), arm_controller=ns.arm_controller, scene=ns.scene,
                       smooth_arm=True if ns.smooth_arm else None)


def table2_request(ns):
    """The Table2Request of `bgr eval --table2` flags."""
    return Table2Request(backend=ns.backend, robot=ns.robot, asset_dir=ns.asset_dir, policy=ns.policy,
                         object_sets=tuple(s for s in str(ns.objects).split(",") if s), episodes=ns.episodes,
                         dynamic_episodes=100 if ns.dynamic_episodes is None else ns.dynamic_episodes,
                         cell_episodes=10 if ns.cell_episodes is None else ns.cell_episodes,
                         grid=workspace_grid(ns.grid, ns.extent), seed=ns.seed, num_envs=ns.num_envs,
                         threads=ns.threads, protocol=EvalProtocol(window_s=ns.window),
                         dynamic=dynamic_protocol(ns.move_at), with_teacher=ns.teacher_row)


def check_arm_flags(ns) -> None:
    """Refuse a mix of --arm, --arm-controller, --scene and --smooth-arm that no arm module runs."""
    if (ns.arm, ns.arm_controller, ns.scene, ns.smooth_arm) == ("own", "dls", "table", False):
        return
    try:
        ArmEval("fsm" if ns.arm == "own" else ns.arm, ns.arm_controller, ns.scene, True if ns.smooth_arm else None)
    except ValueError as err:
        raise UsageError(f"--arm {ns.arm} --arm-controller {ns.arm_controller} --scene {ns.scene}: {err}") from None


def run(ns) -> int:
    check_mode_flags(ns)
    check_arm_flags(ns)
    check_backends(ns.backend)
    out = output_folder(ns.out)
    if ns.table2:
        return run_table2(ns, out)

    summary = evaluate_request(eval_request(ns), progress=True)
    summary["command"] = command_line(ns, "eval")
    print(format_table(summary, eval_title(summary)))
    if summary["task"] == "workspace":
        w = summary["workspace"]
        fmt = lambda v: "n/a" if v is None else f"{100 * v:.1f} %"  # noqa: E731
        print(f"workspace: inside the training box {fmt(w['success_inside_box'])}, "
              f"outside {fmt(w['success_outside_box'])}")
    if out is not None:
        for path in write_report(out, summary):
            print(f"wrote {path}")
    return 0


def run_table2(ns, out: Path | None) -> int:
    t = table2(table2_request(ns), out=out, command=command_line(ns, "eval"))
    print(table2_markdown(t))
    if out is not None:
        print(f"wrote {out / 'table2.md'} and {out / 'table2.json'}")
    return 0

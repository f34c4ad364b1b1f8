"""`bgr ablate` (Table III): layout, cell reuse, the `bgr train --beta` flag, and the controller block end to end."""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path

import pytest

from bgr.experiments.ablate import AblationSettings, BLOCKS, format_table3, plan, run_ablation
from bgr.tasks.perturbations import Perturbation

# The paper's Table III, transcribed: row label -> (success, time to hold, rho).
PAPER = {"beta-0": (0.91, 3.8, 0.72), "beta-0.5": (0.96, 3.9, 0.77), "beta-1": (0.28, 3.9, 0.70),
         "obs-q": (0.91, 4.1, 0.74), "obs-q_tgt": (0.60, 4.3, 0.74), "obs-q_cmd": (0.96, 3.9, 0.77),
         "kp-x2": (0.95, 4.0, 0.72), "kp-x0.5": (0.93, 3.8, 0.74), "v_max-x2": (0.95, 3.2, 0.62),
         "v_max-x0.5": (0.76, 9.1, 0.60)}

PAPER_MARKDOWN = r"""| | Success | Time to hold (s) | $\bar\rho$ |
|:---|:---:|:---:|:---:|
| *Action space (PCA)* | | | |
| $\beta = 0$ | 91% | 3.8 | 0.72 |
| $\beta = 0.5$ | **96%** | **3.9** | **0.77** |
| $\beta = 1$ | 28% | 3.9 | 0.70 |
| *Student observation* | | | |
| $q$ | 91% | 4.1 | 0.74 |
| $q - q^{\mathrm{tgt}}$ | 60% | 4.3 | 0.74 |
| $q - q^{\mathrm{cmd}}$ | **96%** | **3.9** | **0.77** |
| *Controller parameters* | | | |
| $k_p \times 2$ | 95% | 4.0 | 0.72 |
| $k_p \times 0.5$ | 93% | 3.8 | 0.74 |
| $v_{\max} \times 2$ | 95% | 3.2 | 0.62 |
| $v_{\max} \times 0.5$ | 76% | 9.1 | 0.60 |
"""


def test_table3_markdown_reproduces_the_papers_layout():
    """Blocks, rows, their order and the bold method rows exactly as in the paper's Table III."""
    rows, _ = plan(BLOCKS, "student", 0.5, "q_cmd")
    figures = {k: {"success": s, "time_to_hold_s": t, "rho": r} for k, (s, t, r) in PAPER.items()}
    assert format_table3(rows, figures) == PAPER_MARKDOWN
    # Missing numbers are said, not invented; a pending row says so.
    figures["kp-x2"] = {"success": 0.0, "time_to_hold_s": None, "rho": None}
    del figures["beta-1"]
    text = format_table3(rows, figures)
    assert "| $k_p \\times 2$ | 0% | n/a | n/a |" in text and "| $\\beta = 1$ | pending | pending | pending |" in text


def test_plan_variants_and_shared_method_cell():
    """beta rows need a teacher then a student each; the method's own rows share one nominal cell."""
    rows, variants = plan(("controller", "pca"), "student", 0.5, "q_cmd", kd_rule="fixed")
    assert [r.key for r in rows] == ["beta-0", "beta-0.5", "beta-1", "kp-x2", "kp-x0.5", "v_max-x2", "v_max-x0.5"]
    assert [(v.name, v.kind, v.beta, v.teacher_variant) for v in variants] == [
        ("teacher-beta-0", "teacher", 0.0, None), ("student-beta-0", "student", 0.0, "teacher-beta-0"),
        ("teacher-beta-1", "teacher", 1.0, None), ("student-beta-1", "student", 1.0, "teacher-beta-1")]
    assert {r.key: r.cell for r in rows}["beta-0.5"] == "method"
    kp2 = next(r for r in rows if r.key == "kp-x2").perturbation
    assert (kp2.kp_factor, kp2.kd_factor, kp2.v_max_factor) == (2.0, 1.0, 1.0)
    rows, variants = plan(("obs",), "student", 0.5, "q_cmd", retrain_choice=True)
    assert [v.student_obs for v in variants] == ["q", "q_tgt", "q_cmd"] and not any(r.cell == "method" for r in rows)
    # Default kd rule: the damping ratio kd / (2 sqrt(kp I)) stays the same.
    rows, _ = plan(("controller",), "student", 0.5, "q_cmd")
    for r in rows:
        p = r.perturbation
        assert math.isclose(p.kd_factor / math.sqrt(p.kp_factor), 1.0)
    with pytest.raises(ValueError, match="student"):
        plan(("obs",), "teacher", 0.5, None)
    with pytest.raises(ValueError, match="--blocks"):
        plan(("pca", "latency"), "student", 0.5, "q_cmd")


def _fake_evaluate(calls):
    """A stand-in for bgr.evaluate.evaluate whose numbers encode the perturbation it was given."""

    def evaluate(backend, robot="default", policy="scripted", episodes=50, seed=0, num_envs=0, threads=0,
                 asset_dir=None, protocol=None, progress=False, *, objects="default", arm=None,
                 perturbation=None, task="static", record_quality=False):
        calls.append(perturbation)
        assert record_quality
        f = perturbation.kp_factor * perturbation.v_max_factor
        return {"objects_grasped": f / 4, "time_to_hold_s": 2.0 * f, "rho": {"rho_all": 0.1 * f},
                "valid_episodes": episodes, "physics_faults": 0, "perturbation": perturbation.__dict__}

    return evaluate


def test_cells_are_reused_on_rerun(tmp_path, monkeypatch):
    """A cell already on disk is read, not recomputed; a stale one (other settings) is refused."""
    import bgr.evaluate

    calls: list = []
    monkeypatch.setattr(bgr.evaluate, "evaluate", _fake_evaluate(calls))
    settings = AblationSettings(out=str(tmp_path / "abl"), blocks=("controller",), episodes=3, objects="default")
    # Pre-write the kp x2 cell with numbers the fake would never give: it must be used as is.
    rows, _ = plan(("controller",), "student", 0.5, "q_cmd")
    from bgr.experiments.ablate import cell_spec
    from bgr.learn.policies import resolve_policy
    from bgr.robot.loader import load_robot

    robot = load_robot("default")
    sha = hashlib.sha256(Path(resolve_policy("student", robot).source).read_bytes()).hexdigest()
    spec = cell_spec(rows[0], settings, "student", sha, robot.name)
    (tmp_path / "abl" / "cells").mkdir(parents=True)
    (tmp_path / "abl" / "cells" / "kp-x2.json").write_text(json.dumps(
        {"spec": spec, "figures": {"success": 0.123, "time_to_hold_s": 7.77, "rho": 0.55}, "summary": {}}))

    result = run_ablation(settings)
    assert [p.name for p in calls] == ["kp x0.5", "v_max x2", "v_max x0.5"]
    table = (tmp_path / "abl" / "table3.md").read_text()
    assert "| $k_p \\times 2$ | 12% | 7.8 | 0.55 |" in table
    assert "| $v_{\\max} \\times 0.5$ | 12% | 1.0 | 0.05 |" in table        # f = 0.5: 0.125, 1.0 s, 0.05
    assert result["complete"] and all(r["checkpoint_sha256"] == sha for r in result["rows"])
    assert json.loads((tmp_path / "abl" / "table3.json").read_text())["rows"][1]["success"] == 0.125

    run_ablation(settings)                      # everything on disk: nothing is evaluated again
    assert len(calls) == 3
    with pytest.raises(ValueError, match="episodes"):
        run_ablation(AblationSettings(out=settings.out, blocks=("controller",), episodes=4, objects="default"))
    assert len(calls) == 3


@pytest.mark.slow
def test_bgr_train_beta_zero_is_recorded_and_used(tmp_path, capsys):
    """`bgr train --beta 0` writes beta 0 into config.json and the policy; resume and evaluation keep it."""
    from bgr.tasks.grasp_lift import GraspLiftConfig

    from bgr.cli import main
    from bgr.learn.policies import resolve_policy
    from bgr.learn.run import read_config
    from bgr.learn.train import TeacherRunConfig, build_trainer
    from bgr.robot.loader import load_robot

    run = tmp_path / "run"
    tiny = ["--num-envs", "2", "--steps-per-env", "4", "--threads", "1"]
    assert main(["train", "--beta", "0", "--budget", "8", "--out", str(run), *tiny]) == 0
    assert read_config(run)["task"]["beta"] == 0.0
    trainer = build_trainer(TeacherRunConfig.from_dict(read_config(run)))     # what --resume rebuilds
    try:
        assert trainer.base_env.cfg.beta == 0.0
    finally:
        trainer.base_env.close()
    policy = resolve_policy(run / "policy.pt", load_robot("default"))
    assert policy.beta == 0.0 and policy.task_config(GraspLiftConfig()).beta == 0.0   # what evaluate runs with
    assert main(["train", "--resume", str(run), "--budget", "16"]) == 0
    assert read_config(run)["task"]["beta"] == 0.0
    assert main(["train", "--resume", str(run), "--beta", "1"]) == 2
    assert re.search("--beta cannot change", capsys.readouterr().err)
    assert main(["train", "--beta", "1.5", "--out", str(tmp_path / "bad"), *tiny]) == 2
    assert re.search(r"must be in \[0, 1\]", capsys.readouterr().err)
    assert not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_controller_block_end_to_end_on_mujoco(tmp_path, monkeypatch):
    """`--blocks controller` on MuJoCo, 2 episodes per cell in a 4 s window: no training, four cells, one table."""
    import functools

    from bgr.tasks.grasp_lift.evaluation import EvalProtocol

    import bgr.evaluate

    real = bgr.evaluate.evaluate
    short = functools.partial(real, protocol=EvalProtocol(window_s=4.0))
    calls = []
    monkeypatch.setattr(bgr.evaluate, "evaluate", lambda *a, **k: calls.append(k["perturbation"]) or short(*a, **k))
    settings = AblationSettings(out=str(tmp_path / "abl"), blocks=("controller",), episodes=2, objects="default",
                                threads=1)
    result = run_ablation(settings)
    assert [p.name for p in calls] == ["kp x2", "kp x0.5", "v_max x2", "v_max x0.5"]
    assert not (tmp_path / "abl" / "train").exists()                       # nothing was trained
    assert result["method"]["file"] == "bgr/policies/bgr-default/student.pt"   # its place in the package
    import bgr.policies
    sha = hashlib.sha256((Path(bgr.policies.__path__[0]) / "bgr-default" / "student.pt").read_bytes()).hexdigest()
    table = (tmp_path / "abl" / "table3.md").read_text()
    for row in result["rows"]:
        cell = json.loads((tmp_path / "abl" / "cells" / f"{row['cell']}.json").read_text())
        summary = cell["summary"]
        assert row["checkpoint_sha256"] == sha == summary["checkpoint_sha256"]
        assert summary["perturbation"] == row["perturbation"] and summary["episodes"] == 2
        assert -1.0 <= summary["rho"]["rho_all"] <= 1.0 or math.isnan(summary["rho"]["rho_all"])
        tth = summary["time_to_hold_s"]
        expected = (f"| {row['label']} | {100 * summary['objects_grasped']:.0f}% | "
                    f"{'n/a' if tth is None else f'{tth:.1f}'} |")
        assert expected in table
    # The kp x2 cell is what evaluate gives for that perturbation directly (same seed: the same episodes).
    kp2 = json.loads((tmp_path / "abl" / "cells" / "kp-x2.json").read_text())["summary"]
    direct = short("mujoco", "default", "student", 2, 0, 0, 1, objects="default", record_quality=True,
                   perturbation=Perturbation(name="kp x2", kp_factor=2.0, kd_factor=math.sqrt(2.0)))
    assert direct["outcomes"] == kp2["outcomes"]
    run_ablation(settings)
    assert len(calls) == 4                                                 # the rerun reuses every cell


@pytest.mark.slow
def test_variant_runs_are_reused_resumed_or_refused(tmp_path, monkeypatch):
    """A finished variant is reused without training, an unfinished one resumed, another run's folder refused."""
    import dataclasses

    import bgr.learn.train as train
    from bgr.experiments.ablate import Variant, ensure_variant
    from bgr.learn.ppo import PPOConfig

    cfg = train.TeacherRunConfig(num_envs=2, threads=1, budget="8",
                                 ppo=dataclasses.replace(PPOConfig(), steps_per_env=4))
    cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, beta=0.0))
    v, folder = Variant("teacher-beta-0", "teacher", 0.0, None, None), tmp_path / "teacher-beta-0"
    calls = []
    real = train.train_teacher
    monkeypatch.setattr(train, "train_teacher", lambda *a, **k: calls.append(k) or real(*a, **k))
    first = ensure_variant(v, cfg, folder)
    assert calls == [{"out": folder, "resume": None}] and first["frames"] >= 8
    assert first["policy_sha256"] == hashlib.sha256((folder / "policy.pt").read_bytes()).hexdigest()
    assert ensure_variant(v, cfg, folder) == first and len(calls) == 1           # finished: reused
    (folder / "finished.json").unlink()                                           # as if killed after a checkpoint
    again = ensure_variant(v, cfg, folder)
    assert calls[1] == {"out": None, "resume": folder} and again["frames"] == first["frames"]
    with pytest.raises(ValueError, match="budget"):
        ensure_variant(v, dataclasses.replace(cfg, budget="16"), folder)
    assert len(calls) == 2


def test_variant_folder_check_reads_older_runs_with_defaults_and_refuses_other_runs(tmp_path):
    """A variant run made before a config field existed still matches; a different run is refused by field."""
    from dataclasses import asdict, replace

    from bgr.experiments.ablate import _check_same, _jsonable
    from bgr.learn.distill import StudentRunConfig
    from bgr.learn.run import write_config

    cfg = StudentRunConfig(teacher="/t/policy.pt", teacher_sha256="ab" * 32, budget="0.5M", student_obs="q")
    older = _jsonable(asdict(cfg))
    del older["randomization"]                      # written by a bgr from before `--randomize`
    write_config(tmp_path, older)
    _check_same(tmp_path, cfg)
    with pytest.raises(ValueError, match="budget: '0.5M' there, '1M' asked"):
        _check_same(tmp_path, replace(cfg, budget="1M"))

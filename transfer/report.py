"""The transfer report files: transfer.json, transfer.md and the heat maps, written into one folder."""

from __future__ import annotations

from pathlib import Path

from bgr.io import atomic_write_json, atomic_write_text
from bgr.transfer.heatmap import write_heatmaps


def _pct(x: float | None, digits: int = 1) -> str:
    return "n/a" if x is None else f"{100 * x:.{digits}f} %"


def _minutes(s: float) -> str:
    return f"{s / 60:.1f} min" if s >= 90 else f"{s:.0f} s"


def _episodes(report: dict) -> str:
    nominal = sorted({c["episodes"] for c in report["cells"] if c["perturbation"] == "nominal"})
    other = sorted({c["episodes"] for c in report["cells"] if c["perturbation"] != "nominal"})
    text = f"{'/'.join(map(str, nominal))} episodes per nominal cell"
    return text + (f", {'/'.join(map(str, other))} per perturbation cell" if other else "")


def _threshold(value) -> str:
    if isinstance(value, dict):
        return "; ".join(f"{k}: {', '.join(v) if isinstance(v, list) else v}" for k, v in value.items())
    return f"{value:g}"


def _paired(c: dict) -> str:
    p = c.get("paired")
    return "n/a" if p is None else f"{p['lost']} / {p['gained']} (p {p['p_value']:.2g})"


def _cell_row(c: dict) -> str:
    tth = "n/a" if c["time_to_hold_s"] is None else f"{c['time_to_hold_s']:.2f} s"
    return (f"| {c['perturbation']} | {_pct(c['success'])} | {100 * c['ci_low']:.1f}-{100 * c['ci_high']:.1f} % | "
            f"{_pct(c['drop'])} | {_paired(c)} | {tth} | {c['physics_faults']} | {c['episodes']} |")


def report_markdown(report: dict) -> str:
    """transfer.md: provenance, the engine matrix, one table of cells per engine, the certificate rules."""
    v = report["versions"]
    engines = ", ".join(f"{e} {ver}" for e, ver in v["engines"].items())
    train = report["training_engine"]
    lines = [
        f"# Transfer report: {Path(report['checkpoint']).name} on {report['robot']}",
        "",
        f"- checkpoint: `{report['checkpoint']}` (sha256 `{report['checkpoint_sha256']}`)",
        f"- robot YAML: `{report['robot_yaml']}` (sha256 `{report['robot_yaml_sha256']}`)",
        (f"- objects: `{report['objects']}`; seed {report['seed']} for every cell (identical object draws on "
         f"every engine, no training randomisation); {'quick' if report['quick'] else 'full'} plan, "
         f"{_episodes(report)}"),
        (f"- protocol: {report['protocol']['window_s']:g} s window, held within "
         f"{100 * report['protocol']['success_radius']:g} cm for {report['protocol']['hold_s']:g} s"),
        (f"- training engine: {train} ({report['training_engine_source']}); drop = 1 - success / baseline, "
         f"baseline = {train}'s nominal success over the same episodes (same draws: a paired comparison); "
         f"lost / gained: episodes {train} nominal held and the cell did not / the reverse, p: exact McNemar "
         f"test of no change"),
        f"- versions: bgr {v['bgr']}, torch {v['torch']}, python {v['python']}; {engines}",
        (f"- created {report['created']}; evaluation time {_minutes(report['cells_wall_time_s'])} "
         f"(sum over cells, including cells reused from an interrupted run)"),
        "",
        "## Engine matrix (nominal)",
        "",
        "| engine | success | 95 % Wilson | retained vs " + train + " | lost / gained | time to hold | faults | episodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in report["cells"]:
        if c["perturbation"] == "nominal":
            tth = "n/a" if c["time_to_hold_s"] is None else f"{c['time_to_hold_s']:.2f} s"
            lines.append(f"| {c['engine']} | {_pct(c['success'])} | {100 * c['ci_low']:.1f}-{100 * c['ci_high']:.1f} % "
                         f"| {_pct(c['retained'])} | {_paired(c)} | {tth} | {c['physics_faults']} | {c['episodes']} |")
    for engine in dict.fromkeys(c["engine"] for c in report["cells"]):
        lines += ["", f"## {engine}", "",
                  "| perturbation | success | 95 % Wilson | drop | lost / gained | time to hold | faults | episodes |",
                  "|---|---|---|---|---|---|---|---|"]
        lines += [_cell_row(c) for c in report["cells"] if c["engine"] == engine]
    verdict = report["verdict"]
    lines += ["", f"## Certificate rules: {'PASS' if verdict['passed'] else 'FAIL'}", "",
              "| rule | threshold | result | failing cells |", "|---|---|---|---|"]
    for r in verdict["rules"]:
        more = f"; ... ({len(r['failures'])} in all)" if len(r["failures"]) > 6 else ""
        failures = "; ".join(r["failures"][:6]) + more
        mark = "pass" if r["passed"] else "FAIL"
        lines.append(f"| {r['rule']} | {_threshold(r['threshold'])} | {mark} | {failures or '-'} |")
    lines += ["", "![success](transfer_success.png)", "", "![drop](transfer_drop.png)", ""]
    return "\n".join(lines)


def write_report(report: dict, out: str | Path) -> list[Path]:
    """Write transfer.json, transfer.md, transfer_success.png and transfer_drop.png into `out`."""
    out = Path(out)
    paths = [atomic_write_json(out / "transfer.json", report),
             atomic_write_text(out / "transfer.md", report_markdown(report))]
    return paths + write_heatmaps(report, out)

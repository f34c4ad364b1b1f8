"""`bgr synergy fit|plot`: fit the Eq. 1 PCA posture basis of a robot's hand, and draw it (bgr.hand.synergy_fit)."""

from __future__ import annotations

from pathlib import Path

from bgr.cli.flags import flag_value, output_file, output_folder, robot_flags
from bgr.control.synergy import DEFAULT_VARIANCE, SynergyBasis
from bgr.errors import MissingFileError, UsageError
from bgr.hand.synergy_fit import (default_synergy_path, fit_synergy, plot_explained_variance, plot_synergies,
                                  yaml_reference)
from bgr.robot.loader import load_robot


def register(sub) -> None:
    syn = sub.add_parser("synergy", help="fit or draw the hand's PCA posture basis (Eq. 1 synergy prior)")
    syn_sub = syn.add_subparsers(dest="synergy_command", required=True)
    fit = syn_sub.add_parser("fit", help="PCA of a posture set, written next to the robot YAML")
    fit.add_argument("--postures", required=True, type=Path, help="posture file: .yaml, .npy or .csv (M x n)")
    robot_flags(fit)
    k_or_var = fit.add_mutually_exclusive_group()
    k_or_var.add_argument("--k", type=int, default=None, help="number of components")
    k_or_var.add_argument("--variance", type=float, default=None,
                          help=f"retained-variance fraction that picks k (default {DEFAULT_VARIANCE:g})")
    fit.add_argument("--out", type=Path, default=None,
                     help=".npz to write (default: <robot yaml folder>/<yaml name>/synergy.npz)")
    fit.set_defaults(execute=run_fit)
    plot = syn_sub.add_parser("plot", help="explained-variance curve and the first synergies as PNGs")
    robot_flags(plot)
    plot.add_argument("--basis", type=Path, default=None, help=".npz basis (default: the robot's hand.synergy)")
    plot.add_argument("--out-dir", type=Path, default=Path("."), help="folder for synergy_variance.png and "
                                                                      "synergy_components.png")
    plot.set_defaults(execute=run_plot)


def run_fit(ns) -> int:
    spec = load_robot(ns.robot, asset_dir=ns.asset_dir)
    basis, data = fit_synergy(spec, ns.postures, k=ns.k, variance=ns.variance)
    out = output_file(Path(ns.out)) if ns.out is not None else default_synergy_path(spec)
    basis.save_npz(out)
    how = "given" if ns.k is not None else f"smallest k retaining >= {ns.variance or DEFAULT_VARIANCE:g}"
    print(f"{data.q.shape[0]} postures x {spec.hand.group.dof} joints from {data.source}")
    print(f"k = {basis.rank} ({how}), retained variance = {basis.retained_variance:.4f}")
    ratios = basis.explained_variance_ratio
    print("explained variance ratio: " + " ".join(f"{r:.3f}" for r in ratios[: max(basis.rank + 2, 5)]) + " ...")
    print(f"wrote {out}")
    ref = yaml_reference(spec, out)
    if spec.hand.synergy_file is None or spec.hand.synergy_file != out.resolve():
        print(f"to make it the robot's default, set in {spec.source}:\n  hand:\n    synergy: {ref}")
    return 0


def run_plot(ns) -> int:
    spec = load_robot(ns.robot, asset_dir=ns.asset_dir)
    if ns.basis is not None:
        if not ns.basis.is_file():
            raise MissingFileError(f"--basis {ns.basis}: no such file (expected an .npz of `bgr synergy fit`)")
        basis = flag_value("--basis", SynergyBasis.from_npz, ns.basis)
    elif spec.hand.synergy is not None:
        basis = spec.hand.synergy
    else:
        raise UsageError(f"{spec.source}: field 'hand.synergy' is not set; pass --basis FILE")
    out = output_folder(Path(ns.out_dir), "--out-dir")
    a = plot_explained_variance(basis, out / "synergy_variance.png", title=f"{spec.name}: posture PCA")
    b = plot_synergies(spec, basis, out / "synergy_components.png")
    print(f"wrote {a}\nwrote {b}")
    return 0

"""`bgr render`: a contact sheet of one scripted grasp, or a video of one episode (on several engines side by side)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bgr.cli.flags import output_file, positive_float, robot_flags
from bgr.errors import UsageError
from bgr.evaluate import resolve_objects
from bgr.experiments.snapshot import grasp_contact_sheet
from bgr.objects.library import default_objects
from bgr.png import write_png


def register(sub) -> None:
    p = sub.add_parser("render", help="contact sheet of one scripted grasp, or a video of an episode "
                                      "(MuJoCo offscreen, EGL)")
    robot_flags(p)
    p.add_argument("--object", default=None,
                   help="object name in --objects (or its index); with --video a comma-separated list plays "
                        "one episode each; default: the set's first object")
    p.add_argument("--objects", default="default", help="object set name or folder; default: %(default)s")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (the draw of `bgr eval`)")
    p.add_argument("--out", type=Path, default=Path("grasp.png"), help="contact-sheet PNG file to write")
    p.add_argument("--video", type=Path, default=None, metavar="OUT.mp4|OUT.gif",
                   help="write a video of the episode instead of the contact sheet")
    p.add_argument("--policy", default=None, help="with --video: student, teacher, scripted or a checkpoint "
                                                  "file; default: student")
    p.add_argument("--engines", default=None, metavar="E1,E2,...",
                   help="with --video: run the episode on each engine and replay them side by side, "
                        "e.g. mujoco,pybullet,sapien")
    p.add_argument("--seconds", type=positive_float, default=None, help="with --video: episode length; default: 6")
    p.add_argument("--size", default=None, metavar="WxH",
                   help="with --video: frame (per panel) size; default 320x240 (240x180 with --engines)")
    p.add_argument("--fps", type=positive_float, default=None, help="with --video: default real time (1 / policy step)")
    p.set_defaults(execute=run)


def run(ns: argparse.Namespace) -> int:
    if ns.video is not None:
        return _video(ns)
    given = [f for f, v in (("--policy", ns.policy), ("--engines", ns.engines), ("--seconds", ns.seconds),
                            ("--size", ns.size), ("--fps", ns.fps)) if v is not None]
    if given or ns.objects != "default":
        raise UsageError(f"{', '.join(given) or '--objects'} need --video: the contact sheet (--out PNG) shows "
                         "the scripted baseline on the default set")
    names = [o.name for o in default_objects()]
    if ns.object is not None and not ns.object.isdigit() and ns.object not in names:
        raise UsageError(f"--object {ns.object!r}: not in the default set ({', '.join(names)})")
    index = 0 if ns.object is None else int(ns.object) if ns.object.isdigit() else names.index(ns.object)
    if index >= len(names):
        raise UsageError(f"--object {index}: the default set has {len(names)} objects")
    out = output_file(ns.out)
    sheet = grasp_contact_sheet(ns.robot, index, seed=ns.seed, asset_dir=ns.asset_dir)
    path = write_png(out, sheet)
    print(f"wrote {path} ({sheet.shape[1]}x{sheet.shape[0]})")
    return 0


def _episodes(ns: argparse.Namespace):
    """The EpisodeConfigs of `bgr render --video` (one per --object name; an index names the set's object)."""
    from bgr.viz.record import EpisodeConfig, episode_objects   # (renders through MuJoCo's EGL on first use)

    names = ns.object.split(",") if ns.object else [None]
    specs = resolve_objects(ns.objects)[1] if any(n and n.isdigit() for n in names) else ()
    for n in names:
        if n and n.isdigit() and int(n) >= len(specs):
            raise UsageError(f"--object {n}: the set {ns.objects!r} has {len(specs)} objects")
    names = [specs[int(n)].name if n and n.isdigit() else n for n in names]
    policy = ns.policy or "student"
    if policy not in ("student", "teacher", "scripted") and not Path(policy).is_file():
        raise UsageError(f"--policy {policy!r}: expected student, teacher, scripted or a checkpoint file")
    eps = tuple(EpisodeConfig(policy=policy, objects=ns.objects, object=n, robot=ns.robot, seed=ns.seed,
                              seconds=6.0 if ns.seconds is None else ns.seconds,
                              asset_dir=None if ns.asset_dir is None else str(ns.asset_dir)) for n in names)
    for ep in eps:
        episode_objects(ep)           # unknown object or robot: refused before anything runs
    return eps


def _video(ns: argparse.Namespace) -> int:
    from bgr.viz.engines import EnginesVideoConfig, engines_video   # (imageio: the optional `video` extra)
    from bgr.viz.replay import ViewConfig                            # optional: imageio (the video extra)
    from bgr.viz.video import VideoConfig, render_video              # optional: imageio (the video extra)

    try:
        try:
            w, h = (int(v) for v in ns.size.lower().split("x")) if ns.size else (None, None)
            if w is not None and min(w, h) < 1:
                raise ValueError
        except ValueError:
            raise UsageError(f"--size {ns.size!r}: expected WIDTHxHEIGHT in pixels, e.g. 320x240") from None
        eps = _episodes(ns)
        if ns.engines:
            engines = tuple(e.strip() for e in ns.engines.split(","))
            if len(eps) > 1:
                raise UsageError("--engines shows one episode: give one --object")
            cfg = EnginesVideoConfig(eps[0], ns.video, engines, ViewConfig(w or 240, h or 180), ns.fps)
            make = engines_video
        else:
            cfg = VideoConfig(eps, ns.video, ViewConfig(w or 320, h or 240), ns.fps)
            make = render_video
    except (ValueError, FileNotFoundError, ImportError) as err:
        if isinstance(err, UsageError):
            raise
        raise UsageError(str(err)) from None
    path, frames = make(cfg, progress=True)
    print(f"wrote {path} ({frames} frames, {path.stat().st_size / 1e6:.2f} MB)")
    return 0

"""`bgr report DIR... --out SITE`: a static HTML site of evaluation, transfer and ablation folders."""

from __future__ import annotations

import argparse
from pathlib import Path

from bgr.cli.flags import output_folder
from bgr.errors import UsageError
from bgr.viz.site import SiteConfig, build_site


def register(sub) -> None:
    p = sub.add_parser("report", help="static HTML site of evaluation, transfer and ablation folders")
    p.add_argument("dirs", nargs="+", type=Path, metavar="DIR",
                   help="output folders of bgr eval/transfer/ablate (their sub-folders with reports too)")
    p.add_argument("--out", type=Path, required=True, help="site folder to write (open OUT/index.html)")
    p.add_argument("--title", default="bgr results", help="index page title; default: %(default)s")
    p.set_defaults(execute=run)


def run(ns: argparse.Namespace) -> int:
    try:
        written = build_site(SiteConfig(tuple(ns.dirs), output_folder(ns.out), ns.title), progress=True)
    except ValueError as err:
        if isinstance(err, UsageError):
            raise
        raise UsageError(str(err)) from None
    print(f"wrote {written[0]} and {len(written) - 1} pages")
    return 0

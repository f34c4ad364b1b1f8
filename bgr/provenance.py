"""How reports name the files they cite: package files by their place in the package, not this machine's path."""

from __future__ import annotations

import importlib
from pathlib import Path

# The top-level folders of the package (setup.py maps each to its own source folder).
PACKAGE_ROOTS = ("bgr.backends", "bgr.tasks", "bgr.robots", "bgr.transfer", "bgr")


def report_path(path: str | Path) -> str:
    """`path` as a report should cite it: a file inside the installed bgr package as `bgr/...`
    (e.g. `bgr/policies/bgr-default/student.pt`), the same on every machine; any other file as given."""
    resolved = Path(path).resolve()
    for name in PACKAGE_ROOTS:
        for root in importlib.import_module(name).__path__:
            try:
                rel = resolved.relative_to(Path(root).resolve())
            except ValueError:
                continue
            return "/".join([*name.split("."), *rel.parts])
    return str(path)

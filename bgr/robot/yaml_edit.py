"""Write `arm.home` into a robot YAML's text, keeping every other line (and comment) as it was."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from bgr.io import atomic_write_text
from bgr.robot.spec import RobotSpecError


def _flow(q: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):.4f}" for v in q) + "]"


def with_arm_home(text: str, q: np.ndarray, source: str = "robot YAML") -> str:
    """`text` with `arm: home:` set to q (replaced where given, added to `arm:` or as a new `arm:` section).

    A part's home is overridden by the robot YAML's own, so a robot made of parts gets its home here.
    """
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        raise RobotSpecError(f"{source}: not valid YAML: {e}") from None
    if not isinstance(root, yaml.MappingNode):
        raise RobotSpecError(f"{source}: expected a mapping at the top")
    value = _flow(q)
    arm = next((v for k, v in root.value if k.value == "arm"), None)
    if arm is None:
        out = text.rstrip("\n") + f"\narm:\n  home: {value}\n"
    elif not isinstance(arm, yaml.MappingNode) or arm.flow_style:
        raise RobotSpecError(f"{source}: field 'arm': write it as a block mapping to set arm.home")
    else:
        home = next(((k, v) for k, v in arm.value if k.value == "home"), None)
        if home is not None:
            start, end = home[0].start_mark.index, home[1].end_mark.index
            span = text[start:end]
            trailing = span[len(span.rstrip()):]           # a block list ends after its newline
            out = text[:start] + f"home: {value}" + trailing + text[end:]
        else:
            first = arm.value[0][0]
            indent = " " * first.start_mark.column
            line_start = text.rfind("\n", 0, first.start_mark.index) + 1
            out = text[:line_start] + f"{indent}home: {value}\n" + text[line_start:]
    try:
        doc = yaml.safe_load(out)
        ok = np.allclose(doc["arm"]["home"], np.round(q, 4))
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        ok = False
    if not ok:
        raise RobotSpecError(f"{source}: could not write arm.home into the file's text")
    return out


def write_arm_home(path: Path, q: np.ndarray, out: Path | None = None) -> Path:
    """Write the YAML at `path` with arm.home = q to `out` (default: `path` itself), atomically."""
    text = Path(path).read_text()
    return atomic_write_text(out if out is not None else path, with_arm_home(text, q, str(path)))

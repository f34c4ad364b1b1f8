"""Load a robot YAML into a validated, immutable `RobotSpec` (schema: docs in docs/robot_yaml.md).

Validation is strict: unknown or duplicate keys, wrong types or lengths, joints or links missing
from the composed URDF, home / pre-grasp outside the limits are all `RobotSpecError`s whose message
names the YAML file, the field path (``hand.kp[3]``, ``description[1].parent_link``) and what was
expected. Bare names (``"default"``) resolve to the packaged ``bgr.robots/<name>.yaml``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import math
import os
import re
from importlib import resources
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from bgr.control.synergy import SynergyBasis
from bgr.geometry import rpy_to_mat
from bgr.robot.spec import (
    DescriptionPart,
    FrameSpec,
    HandSpec,
    JointGroupSpec,
    WorkspaceSpec,
    RobotSpec,
    RobotSpecError,
)
from bgr.robot.urdf import (
    MOVING_TYPES,
    UrdfModel,
    composed_model,
    matrix_to_quat,
    part_model,
)

PACKAGE = "bgr.robots"
ASSET_SCHEME = "asset://"
PYTHON_SCHEME = "python://"   # python://pybullet_data/franka_panda/panda.urdf: inside an installed package
ASSET_ENV = "BGR_ASSET_DIR"
LIMIT_TOL = 1e-9           # rad; home / pre-grasp may sit on a limit

# field -> required?
_TOP = {"name": True, "description": True, "mount": False, "arm": False, "hand": False, "limits": False,
        "collision_exclude": False, "workspace": False}
_ENTRY = {"file": False, "part": False, "parent_link": False, "pos": False, "rpy": False, "quat": False,
          "drop": False}
# A part YAML: one description file with the arm and/or hand section it brings (robots/parts/*.yaml).
_PART_YAML = {"name": True, "file": True, "drop": False, "arm": False, "hand": False, "collision_exclude": False}
PARTS = "parts"            # packaged part YAMLs: bgr.robots/parts/<name>.yaml
DESCRIPTION_SUFFIXES = (".urdf", ".xacro")
_POSE = {"pos": False, "rpy": False, "quat": False}
_WORKSPACE = {"spawn_x": True, "spawn_y": True, "palm": False}
_PALM = {"link": True, "pos": False, "rpy": False, "quat": False}
_GAINS = {"kp": True, "kd": True, "effort": False, "armature": False, "damping": False}
_MOTION = ("max_velocity", "max_acceleration", "max_jerk")   # arm trajectory limits, all optional
_ARM = {"base_link": True, "flange_link": True, "joints": True, "home": True, **_GAINS,
        **{k: False for k in _MOTION}}
_HAND = {"joints": True, **_GAINS, "v_max": True, "slow_down_distance": True, "pregrasp": True,
         "close": False, "palm": True, "contact_links": True, "synergy": False}


# ----------------------------------------------------------------------------- YAML


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and reads YAML 1.2 floats such as 1e-3."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})", key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


# ----------------------------------------------------------------------------- resolution


def packaged_robots() -> tuple[str, ...]:
    """Names of the robot YAMLs shipped in bgr.robots (usable as `load_robot(name)`)."""
    root = resources.files(PACKAGE)
    return tuple(sorted(p.name[: -len(".yaml")] for p in root.iterdir() if p.name.endswith(".yaml")))


def resolve_robot(path_or_name: str | os.PathLike) -> Path:
    """The YAML file for a path, or for a bare name X the packaged bgr.robots/X.yaml."""
    text = os.fspath(path_or_name)
    path = Path(text).expanduser()
    if path.is_file():
        return path.resolve()
    if re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", text) and not text.endswith((".yaml", ".yml")):
        res = resources.files(PACKAGE) / f"{text}.yaml"
        if res.is_file():
            if not isinstance(res, Path):
                raise RobotSpecError(f"packaged robot {text!r} is not a plain file ({res}); install bgr unzipped")
            return res.resolve()
        raise RobotSpecError(f"robot {text!r}: no such file, and no packaged robot of that name "
                             f"(packaged: {', '.join(packaged_robots())})")
    raise RobotSpecError(f"{text}: robot YAML file not found")


def packaged_parts() -> tuple[str, ...]:
    """Names of the part YAMLs shipped in bgr.robots/parts (usable as `part: NAME` in a description)."""
    root = resources.files(PACKAGE) / PARTS
    return tuple(sorted(p.name[: -len(".yaml")] for p in root.iterdir() if p.name.endswith(".yaml")))


# ----------------------------------------------------------------------------- field readers


class _Reader:
    """Typed field readers that raise errors naming the YAML file and the field path."""

    def __init__(self, file: Path, asset_dir: Path | None, asset_origin: str):
        self.file = file
        self.asset_dir = asset_dir
        self.asset_origin = asset_origin
        self.origins: dict[str, Path] = {}     # "hand.kp" -> the part YAML that gave it (default: self.file)

    def origin(self, field: str) -> Path:
        """The file a field was read from: a part YAML for the arm/hand keys it gave, else the robot YAML."""
        head = ".".join(re.split(r"[.\[]", field)[:2])
        return self.origins.get(head, self.file)

    def error(self, field: str, message: str) -> RobotSpecError:
        return RobotSpecError(f"{self.origin(field)}: field '{field}': {message}")

    def within(self, file: Path) -> "_Reader":
        """A reader for another YAML (a part), same asset directory."""
        return _Reader(file, self.asset_dir, self.asset_origin)

    def mapping(self, value: Any, field: str, schema: dict[str, bool]) -> dict:
        if not isinstance(value, dict):
            raise self.error(field, f"expected a mapping with keys {', '.join(schema)}, got {_kind(value)}")
        for key in value:
            if key not in schema:
                sub = f"{field}.{key}" if field else str(key)
                raise self.error(sub, f"unknown field; expected one of {', '.join(schema)}")
        for key, required in schema.items():
            if required and key not in value:
                raise self.error(f"{field}.{key}" if field else key, "required field is missing")
        return value

    def string(self, value: Any, field: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(field, f"expected a non-empty string, got {_kind(value)}")
        return value

    def number(self, value: Any, field: str, minimum: float | None = None, strict: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(field, f"expected a number, got {_kind(value)}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(field, f"expected a finite number, got {value!r}")
        if minimum is not None and (x <= minimum if strict else x < minimum):
            raise self.error(field, f"expected a number {'>' if strict else '>='} {minimum:g}, got {value!r}")
        return x

    def vector(self, value: Any, field: str, n: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != n:
            raise self.error(field, f"expected a list of {n} numbers, got {_kind(value)}")
        return tuple(self.number(v, f"{field}[{i}]") for i, v in enumerate(value))

    def names(self, value: Any, field: str) -> tuple[str, ...]:
        if not isinstance(value, list) or not value:
            raise self.error(field, f"expected a non-empty list of names, got {_kind(value)}")
        out = tuple(self.string(v, f"{field}[{i}]") for i, v in enumerate(value))
        for i, name in enumerate(out):
            if name in out[:i]:
                raise self.error(f"{field}[{i}]", f"{name!r} is listed twice")
        return out

    def pose(self, value: dict, field: str) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """pos (default 0) and rotation from `rpy` or `quat` (wxyz, default identity) of a mapping."""
        prefix = f"{field}." if field else ""
        pos = self.vector(value["pos"], f"{prefix}pos", 3) if "pos" in value else (0.0, 0.0, 0.0)
        if "rpy" in value and "quat" in value:
            raise self.error(f"{prefix}quat", "give either rpy or quat, not both")
        quat = (1.0, 0.0, 0.0, 0.0)
        if "rpy" in value:
            quat = matrix_to_quat(rpy_to_mat(self.vector(value["rpy"], f"{prefix}rpy", 3)))
        elif "quat" in value:
            q = np.array(self.vector(value["quat"], f"{prefix}quat", 4))
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > 1e-3:
                raise self.error(f"{prefix}quat", f"expected a unit quaternion [w, x, y, z], norm is {norm:.6g}")
            quat = tuple(float(v) for v in q / norm)
        return pos, quat

    def file_path(self, value: Any, field: str) -> Path:
        """A file named relative to the YAML's folder, absolute, asset://rel under the asset dir, or
        python://PACKAGE/rel inside an installed Python package's folder (e.g. pybullet_data)."""
        text = self.string(value, field)
        if text.startswith(PYTHON_SCHEME):
            path = self._python_path(text, field)
        elif text.startswith(ASSET_SCHEME):
            if self.asset_dir is None:
                raise self.error(field, f"{text!r} lies in the asset directory, but none is set: pass "
                                        f"asset_dir= (CLI: --asset-dir DIR) or set {ASSET_ENV}")
            if not self.asset_dir.is_dir():
                raise self.error(field, f"asset directory {self.asset_dir} ({self.asset_origin}) does not exist")
            path = self.asset_dir / text[len(ASSET_SCHEME):]
        else:
            path = Path(text).expanduser()
            if not path.is_absolute():
                path = self.origin(field).parent / path
        if not path.is_file():
            raise self.error(field, f"file not found: {path}")
        return path.resolve()

    def _python_path(self, text: str, field: str) -> Path:
        """python://PACKAGE/rel: rel inside the folder of an installed package, found without importing it;
        PACKAGE may also be an installed distribution that ships data only (example-robot-data): rel is then
        relative to the folder it was installed into (site-packages)."""
        package, _, rest = text[len(PYTHON_SCHEME):].partition("/")
        try:
            found = importlib.util.find_spec(package) if re.fullmatch(r"[A-Za-z_][\w.]*", package) else None
        except (ImportError, ValueError):
            found = None
        folders = list(found.submodule_search_locations or []) if found is not None else []
        if not folders:
            try:
                folders = [Path(importlib.metadata.distribution(package).locate_file(""))]
            except (importlib.metadata.PackageNotFoundError, ValueError):
                folders = []
        if not folders or not rest:
            raise self.error(field, f"{text!r}: expected python://PACKAGE/path/in/it with PACKAGE an installed "
                                    f"Python package or distribution; {package!r} is not installed "
                                    f"(pip install {package})")
        return Path(folders[0]) / rest

    def per_joint(self, value: Any, field: str, joints: Sequence[str], default: np.ndarray | None = None,
                  minimum: float | None = None, strict: bool = False) -> tuple[np.ndarray, list[str]]:
        """Scalar, list in joint order, or {joint: value}; returns values and each joint's field path."""
        n = len(joints)
        if value is None and default is not None:
            return default.astype(float).copy(), [field] * n
        if isinstance(value, list):
            if len(value) != n:
                raise self.error(field, f"expected {n} values (one per joint, in the order of joints), "
                                        f"got {len(value)}")
            paths = [f"{field}[{i}]" for i in range(n)]
            return np.array([self.number(v, p, minimum, strict) for v, p in zip(value, paths)]), paths
        if isinstance(value, dict):
            for key in value:
                if key not in joints:
                    raise self.error(f"{field}.{key}", f"unknown joint; expected one of {', '.join(joints)}")
            missing = [j for j in joints if j not in value]
            if missing and default is None:
                raise self.error(field, f"missing joints {missing} (give every joint, a list, or a scalar)")
            paths = [f"{field}.{j}" for j in joints]
            out = default.astype(float).copy() if default is not None else np.zeros(n)
            for i, j in enumerate(joints):
                if j in value:
                    out[i] = self.number(value[j], paths[i], minimum, strict)
            return out, paths
        return np.full(n, self.number(value, field, minimum, strict)), [field] * n


def _kind(value: Any) -> str:
    if isinstance(value, (dict, list)):
        return f"{type(value).__name__} of {len(value)}"
    return f"{value!r} ({type(value).__name__})"


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


# ----------------------------------------------------------------------------- loader


def load_robot(path_or_name: str | os.PathLike, asset_dir: str | os.PathLike | None = None) -> RobotSpec:
    """Read and validate a robot YAML (or packaged robot name) into a `RobotSpec`.

    `asset_dir` is where ``asset://`` paths point; default: the ``BGR_ASSET_DIR`` environment variable.
    """
    file = resolve_robot(path_or_name)
    if asset_dir is not None:
        adir, origin = Path(asset_dir).expanduser(), "asset_dir argument"
    elif os.environ.get(ASSET_ENV):
        adir, origin = Path(os.environ[ASSET_ENV]).expanduser(), f"${ASSET_ENV}"
    else:
        adir, origin = None, ""
    r = _Reader(file, adir.resolve() if adir is not None else None, origin)
    top = r.mapping(_read_yaml(file), "", _TOP)
    name = r.string(top["name"], "name")

    parts, model, sections = _read_description(r, top["description"])
    mount = top.get("mount")
    mount_pos, mount_quat = r.pose(r.mapping({} if mount is None else mount, "mount", _POSE), "mount")

    arm_raw = r.mapping(_section(r, "arm", top, sections), "arm", _ARM)
    hand_raw = r.mapping(_section(r, "hand", top, sections), "hand", _HAND)
    arm_joints = _group_joints(r, arm_raw["joints"], "arm.joints", model)
    hand_joints = _group_joints(r, hand_raw["joints"], "hand.joints", model)
    for i, j in enumerate(hand_joints):
        if j in arm_joints:
            raise r.error(f"hand.joints[{i}]", f"joint {j!r} is already an arm joint")

    base = _link(r, arm_raw["base_link"], "arm.base_link", model)
    flange = _link(r, arm_raw["flange_link"], "arm.flange_link", model)
    chain = model.chain(base, flange)
    if chain is None:
        raise r.error("arm.flange_link", f"link {flange!r} is not below arm.base_link {base!r}")
    on_chain = [j.name for j in chain if j.type != "fixed"]
    for j in model.moving_joints():
        if j not in arm_joints and j not in hand_joints:
            group = "arm" if j in on_chain else "hand"
            raise r.error(f"{group}.joints", f"URDF joint {j!r} ({model.joints[j].type}) is in neither "
                                             "arm.joints nor hand.joints; every moving joint must be actuated, "
                                             "or left out of the robot with `drop` on its description part")
    for i, j in enumerate(arm_joints):
        if j not in on_chain:
            raise r.error(f"arm.joints[{i}]", f"joint {j!r} is not on the chain from {base!r} to {flange!r} "
                                              f"(chain: {on_chain})")
    for j in on_chain:
        if j not in arm_joints:
            raise r.error("arm.joints", f"chain joint {j!r} between {base!r} and {flange!r} is missing")
    hand_links = model.descendants(flange) | {flange}
    for i, j in enumerate(hand_joints):
        if model.joints[j].child not in hand_links:
            raise r.error(f"hand.joints[{i}]", f"joint {j!r} is not below arm.flange_link {flange!r}")

    limits_raw = top.get("limits")
    limits = _read_limits(r, {} if limits_raw is None else limits_raw, model, arm_joints + hand_joints)
    arm = _group(r, arm_raw, "arm", arm_joints, model, limits)
    hand_group = _group(r, hand_raw, "hand", hand_joints, model, limits)
    arm_home = _posture(r, arm_raw["home"], "arm.home", arm)
    pregrasp = _posture(r, hand_raw["pregrasp"], "hand.pregrasp", hand_group)
    close = None if hand_raw.get("close") is None else _posture(r, hand_raw["close"], "hand.close", hand_group)

    palm_raw = r.mapping(hand_raw["palm"], "hand.palm", _PALM)
    palm_link = _link(r, palm_raw["link"], "hand.palm.link", model, hand_links, flange)
    palm_pos, palm_quat = r.pose(palm_raw, "hand.palm")
    contacts = hand_raw["contact_links"]
    if not isinstance(contacts, dict) or not contacts:
        raise r.error("hand.contact_links", f"expected a non-empty mapping {{link: weight}}, got {_kind(contacts)}")
    contact_links = tuple(_link(r, k, f"hand.contact_links.{k}", model, hand_links, flange) for k in contacts)
    weights = np.array([r.number(v, f"hand.contact_links.{k}", 0.0) for k, v in contacts.items()])
    if not np.any(weights > 0):
        raise r.error("hand.contact_links", "at least one weight must be > 0")
    synergy = hand_raw.get("synergy")
    synergy_file, synergy_basis = (None, None) if synergy is None else _read_synergy(r, synergy, hand_group)

    hand = HandSpec(
        group=hand_group,
        palm=FrameSpec(palm_link, palm_pos, palm_quat),
        contact_links=contact_links,
        contact_weights=_frozen(weights),
        v_max=r.number(hand_raw["v_max"], "hand.v_max", 0.0, strict=True),
        slow_down_distance=r.number(hand_raw["slow_down_distance"], "hand.slow_down_distance", 0.0, strict=True),
        pregrasp=pregrasp,
        synergy_file=synergy_file,
        close=close,
        synergy=synergy_basis,
    )
    exclude = sections["collision_exclude"] + _read_exclude(r, top.get("collision_exclude") or [], model)
    motion = _read_motion_limits(r, arm_raw, arm_joints, model)
    return RobotSpec(name=name, source=file, description=parts, arm=arm, hand=hand, arm_home=arm_home,
                     base_link=base, flange_link=flange, mount_pos=mount_pos, mount_quat=mount_quat,
                     collision_exclude=exclude, workspace=_read_workspace(r, top.get("workspace")), **motion)


def _read_workspace(r: _Reader, value: Any) -> WorkspaceSpec | None:
    """`workspace:` spawn_x/spawn_y [min, max] (world m, min < max) and an optional palm {pos, rpy|quat}."""
    if value is None:
        return None
    raw = r.mapping(value, "workspace", _WORKSPACE)
    boxes = []
    for key in ("spawn_x", "spawn_y"):
        lo, hi = r.vector(raw[key], f"workspace.{key}", 2)
        if not lo < hi:
            raise r.error(f"workspace.{key}", f"expected [min, max] in metres with min < max, got [{lo:g}, {hi:g}]")
        boxes.append((lo, hi))
    if raw.get("palm") is None:
        return WorkspaceSpec(*boxes)
    palm = r.mapping(raw["palm"], "workspace.palm", {"pos": True, "rpy": False, "quat": False})
    return WorkspaceSpec(*boxes, *r.pose(palm, "workspace.palm"))


def _read_motion_limits(r: _Reader, arm_raw: dict, joints: tuple[str, ...], model: UrdfModel) -> dict:
    """arm.max_velocity / max_acceleration / max_jerk (> 0, finite, per joint) as RobotSpec keywords.

    max_velocity defaults to the URDF <limit velocity> where every arm joint has a positive one; the
    others have no default (None: the robot cannot be smoothed until its YAML gives them).
    """
    urdf_vel = np.array([model.joints[j].velocity or np.nan for j in joints])
    out = {}
    for key in _MOTION:
        field, raw = f"arm.{key}", arm_raw.get(key)
        default = urdf_vel if key == "max_velocity" else None
        if raw is None:
            ok = default is not None and np.all(default > 0)
            out[f"arm_{key}"] = _frozen(default) if ok else None
            continue
        values, _ = r.per_joint(raw, field, joints, default=default, minimum=0.0, strict=True)
        missing = [j for j, v in zip(joints, values) if not v > 0]
        if missing:
            raise r.error(field, f"joints {missing} have no positive URDF <limit velocity>; give them here")
        out[f"arm_{key}"] = _frozen(values)
    return out


def _read_exclude(r: _Reader, value: Any, model: UrdfModel) -> tuple[tuple[str, str], ...]:
    """`collision_exclude`: a list of [link, link] pairs of the composed URDF."""
    if not isinstance(value, list):
        raise r.error("collision_exclude", f"expected a list of [link, link] pairs, got {_kind(value)}")
    pairs = []
    for i, pair in enumerate(value):
        field = f"collision_exclude[{i}]"
        if not isinstance(pair, list) or len(pair) != 2:
            raise r.error(field, f"expected a pair [link, link], got {pair!r}")
        a, b = (_link(r, x, f"{field}[{k}]", model) for k, x in enumerate(pair))
        if a == b:
            raise r.error(field, f"a link cannot be excluded from itself ({a!r})")
        pairs.append((a, b))
    return tuple(pairs)


def _read_yaml(file: Path) -> Any:
    try:
        return yaml.load(file.read_text(), Loader=_StrictLoader)
    except yaml.YAMLError as e:
        raise RobotSpecError(f"{file}: not valid YAML: {e}") from None


def _section(r: _Reader, key: str, top: dict, sections: dict) -> dict:
    """The robot's `arm` or `hand` mapping: the parts' keys, each overridden by the robot YAML's own.

    Every key remembers the file it came from (`r.origins`), so errors and relative paths name that file.
    """
    own = top.get(key)
    given = sections[key]
    if own is None and not given:
        raise r.error(key, "required field is missing (give it here, or a description part that brings it)")
    merged = {}
    for part_file, raw in given:
        for k, v in raw.items():
            merged[k] = v
            r.origins[f"{key}.{k}"] = part_file
    if own is not None:
        if not isinstance(own, dict):
            raise r.error(key, f"expected a mapping, got {_kind(own)}")
        for k, v in own.items():
            merged[k] = v
            r.origins.pop(f"{key}.{k}", None)
    return merged


def _resolve_part(r: _Reader, value: Any, field: str) -> Path:
    """A part YAML: a bare name is the packaged bgr.robots/parts/NAME.yaml, else a path like a description file."""
    text = r.string(value, field)
    if re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", text) and not text.endswith((".yaml", ".yml")):
        res = resources.files(PACKAGE) / PARTS / f"{text}.yaml"
        if res.is_file() and isinstance(res, Path):
            return res.resolve()
        raise r.error(field, f"no packaged part {text!r} (packaged: {', '.join(packaged_parts())}); "
                             "give a part YAML path")
    return r.file_path(text, field)


def _description_file(r: _Reader, value: Any, field: str) -> Path:
    file = r.file_path(value, field)
    if not file.name.lower().endswith(DESCRIPTION_SUFFIXES):
        raise r.error(field, f"expected a .urdf or .xacro file, got {file.name!r}")
    return file


def _read_part_yaml(r: _Reader, path: Path) -> tuple[Path, tuple[str, ...], dict, list]:
    """(description file, drop, {"arm"/"hand": raw mapping}, collision_exclude pairs) of a part YAML."""
    pr = r.within(path)
    doc = pr.mapping(_read_yaml(path), "", _PART_YAML)
    pr.string(doc["name"], "name")
    file = _description_file(pr, doc["file"], "file")
    drop = pr.names(doc["drop"], "drop") if doc.get("drop") is not None else ()
    sections = {}
    for key in ("arm", "hand"):
        if doc.get(key) is not None:
            if not isinstance(doc[key], dict):
                raise pr.error(key, f"expected a mapping, got {_kind(doc[key])}")
            sections[key] = dict(doc[key])
    return file, drop, sections, doc.get("collision_exclude") or []


def _read_description(r: _Reader, value: Any) -> tuple[tuple[DescriptionPart, ...], UrdfModel, dict]:
    """Description parts, their composed model, and what part YAMLs bring: arm/hand sections, exclusions."""
    if not isinstance(value, list) or not value:
        raise r.error("description", f"expected a non-empty list of parts, got {_kind(value)}")
    parts: list[DescriptionPart] = []
    links: set[str] = set()
    sections: dict[str, Any] = {"arm": [], "hand": []}
    excludes: list[tuple[Path, list]] = []
    for k, raw in enumerate(value):
        field = f"description[{k}]"
        raw = r.mapping(raw, field, _ENTRY)
        if ("file" in raw) == ("part" in raw):
            raise r.error(field, "give exactly one of 'file' (a URDF or .xacro) and 'part' (a part YAML)")
        drop = r.names(raw["drop"], f"{field}.drop") if raw.get("drop") is not None else ()
        part_yaml = None
        if "part" in raw:
            part_yaml = _resolve_part(r, raw["part"], f"{field}.part")
            file, part_drop, brought, exclude = _read_part_yaml(r, part_yaml)
            drop = part_drop + tuple(d for d in drop if d not in part_drop)
            for key, section in brought.items():
                sections[key].append((part_yaml, section))
            excludes.append((part_yaml, exclude))
        else:
            file = _description_file(r, raw["file"], f"{field}.file")
        where = f"{field}.part" if part_yaml is not None else f"{field}.file"
        if k == 0:
            for key in ("parent_link", "pos", "rpy", "quat"):
                if key in raw:
                    raise r.error(f"{field}.{key}", "the first part is the robot's root; place it with 'mount'")
            parent = None
        else:
            parent = r.string(raw.get("parent_link"), f"{field}.parent_link")
            if parent not in links:
                raise r.error(f"{field}.parent_link", f"link {parent!r} is not in an earlier part")
        pos, quat = r.pose(raw, field)
        part = DescriptionPart(file, parent, pos, quat, drop=drop, part=part_yaml)
        try:
            part_links = part_model(part).links
        except RobotSpecError as e:
            raise r.error(f"{field}.drop" if drop and "drop" in str(e) else where, str(e)) from None
        parts.append(part)
        links |= set(part_links)
    try:
        model = composed_model(parts)
    except RobotSpecError as e:
        raise r.error("description", str(e)) from None
    pairs: tuple[tuple[str, str], ...] = ()
    for part_yaml, exclude in excludes:
        pairs += _read_exclude(r.within(part_yaml), exclude, model)
    sections["collision_exclude"] = pairs
    return tuple(parts), model, sections


def _group_joints(r: _Reader, value: Any, field: str, model: UrdfModel) -> tuple[str, ...]:
    joints = r.names(value, field)
    moving = model.moving_joints()
    for i, j in enumerate(joints):
        if j not in model.joints:
            raise r.error(f"{field}[{i}]", f"joint {j!r} is not in the URDF; its moving joints are {list(moving)}")
        if model.joints[j].type not in MOVING_TYPES + ("continuous",):
            raise r.error(f"{field}[{i}]", f"joint {j!r} is {model.joints[j].type}; expected revolute, continuous "
                                           "or prismatic")
    return joints


def _link(r: _Reader, value: Any, field: str, model: UrdfModel, allowed: set[str] | None = None,
          flange: str = "") -> str:
    link = r.string(value, field)
    if link not in model.links:
        raise r.error(field, f"link {link!r} is not in the URDF (links: {', '.join(model.links)})")
    if allowed is not None and link not in allowed:
        raise r.error(field, f"link {link!r} is not a hand link (the flange {flange!r} or below it)")
    return link


def _read_limits(r: _Reader, value: Any, model: UrdfModel, joints: Sequence[str]) -> dict[str, tuple[float, float]]:
    if not isinstance(value, dict):
        raise r.error("limits", f"expected a mapping {{joint: [lower, upper]}}, got {_kind(value)}")
    out = {}
    for j, lim in value.items():
        field = f"limits.{j}"
        if j not in joints:
            raise r.error(field, f"unknown joint; expected an arm or hand joint ({', '.join(joints)})")
        lo, hi = r.vector(lim, field, 2)
        if not lo < hi:
            raise r.error(field, f"expected lower < upper, got [{lo:g}, {hi:g}]")
        out[j] = (lo, hi)
    for j in joints:
        if j not in out:
            uj = model.joints[j]
            if uj.lower is None or uj.upper is None:
                raise r.error("limits", f"joint {j!r} has no <limit lower upper> in the URDF; give limits.{j}")
            if not uj.lower < uj.upper:
                raise r.error("limits", f"URDF limits of joint {j!r} are empty [{uj.lower:g}, {uj.upper:g}]; "
                                        f"give limits.{j}")
            out[j] = (uj.lower, uj.upper)
    return out


def _group(r: _Reader, raw: dict, group: str, joints: tuple[str, ...], model: UrdfModel,
           limits: dict[str, tuple[float, float]]) -> JointGroupSpec:
    n = len(joints)
    urdf_effort = np.array([model.joints[j].effort if model.joints[j].effort else np.nan for j in joints])
    effort, paths = r.per_joint(raw.get("effort"), f"{group}.effort", joints,
                                default=urdf_effort, minimum=0.0, strict=True)
    for i in range(n):
        if not np.isfinite(effort[i]) or effort[i] <= 0:
            raise r.error(f"{group}.effort", f"joint {joints[i]!r} has no positive URDF <limit effort>; "
                                             f"give {group}.effort")
    urdf_damping = np.array([model.joints[j].damping for j in joints])
    return JointGroupSpec(
        joints=joints,
        kp=_frozen(r.per_joint(raw["kp"], f"{group}.kp", joints, minimum=0.0)[0]),
        kd=_frozen(r.per_joint(raw["kd"], f"{group}.kd", joints, minimum=0.0)[0]),
        effort=_frozen(effort),
        armature=_frozen(r.per_joint(raw.get("armature"), f"{group}.armature", joints,
                                     default=np.zeros(n), minimum=0.0)[0]),
        damping=_frozen(r.per_joint(raw.get("damping"), f"{group}.damping", joints,
                                    default=urdf_damping, minimum=0.0)[0]),
        lower=_frozen([limits[j][0] for j in joints]),
        upper=_frozen([limits[j][1] for j in joints]),
    )


def _posture(r: _Reader, value: Any, field: str, group: JointGroupSpec) -> np.ndarray:
    q, paths = r.per_joint(value, field, group.joints)
    for i, j in enumerate(group.joints):
        if not group.lower[i] - LIMIT_TOL <= q[i] <= group.upper[i] + LIMIT_TOL:
            raise r.error(paths[i], f"{q[i]:g} is outside the limits [{group.lower[i]:g}, {group.upper[i]:g}] "
                                    f"of joint {j!r}")
    return _frozen(q)


def _read_synergy(r: _Reader, value: Any, group: JointGroupSpec) -> tuple[Path, SynergyBasis]:
    """The hand.synergy file and its basis: n = the hand's joints, joint names (if stored) in hand order."""
    path = r.file_path(value, "hand.synergy")
    n = group.dof
    try:
        basis = SynergyBasis.from_npz(path)
    except (OSError, ValueError) as e:
        raise r.error("hand.synergy", f"cannot read {path} as a synergy basis ({e}); expected arrays "
                                      f"mean ({n},) and basis (k, {n}) for {n} hand joints") from None
    if basis.dof != n:
        raise r.error("hand.synergy", f"expected mean ({n},) and basis (k, {n}) for {n} hand joints, "
                                      f"got {basis.mean.shape} and {basis.basis.shape}")
    if basis.joints is not None and basis.joints != group.joints:
        raise r.error("hand.synergy", f"{path.name} was fitted for joints {list(basis.joints)}; "
                                      f"expected hand.joints {list(group.joints)}")
    return path, basis


def expanded_document(path_or_name: str | os.PathLike, asset_dir: str | os.PathLike | None = None) -> dict:
    """A robot YAML as one self-contained document: parts replaced by their files (absolute paths, drops
    merged), the parts' arm/hand keys merged under the YAML's own, relative file paths made absolute.

    Loading it (written anywhere) gives the same robot; tests and tools edit it as a plain mapping.
    """
    load_robot(path_or_name, asset_dir=asset_dir)                 # validates; errors name the original files
    file = resolve_robot(path_or_name)
    doc = _read_yaml(file)
    r = _Reader(file, None, "")
    parts, merged = [], {"arm": {}, "hand": {}}
    excludes = []
    for raw in doc["description"]:
        entry = {k: v for k, v in raw.items() if k not in ("part", "file")}
        if "part" in raw:
            part_yaml = _resolve_part(r, raw["part"], "description.part")
            pdoc = _read_yaml(part_yaml)
            entry = {"file": _absolute(pdoc["file"], part_yaml), **entry}
            drop = list(pdoc.get("drop") or []) + [d for d in (raw.get("drop") or []) if d not in (pdoc.get("drop") or [])]
            if drop:
                entry["drop"] = drop
            for key in ("arm", "hand"):
                for k, v in (pdoc.get(key) or {}).items():
                    merged[key][k] = _absolute(v, part_yaml) if k == "synergy" else v
            excludes += pdoc.get("collision_exclude") or []
        else:
            entry = {"file": _absolute(raw["file"], file), **entry}
        parts.append(entry)
    out = dict(doc)
    out["description"] = parts
    for key in ("arm", "hand"):
        own = {k: (_absolute(v, file) if k == "synergy" else v) for k, v in (doc.get(key) or {}).items()}
        out[key] = {**merged[key], **own}
    if excludes or doc.get("collision_exclude"):
        out["collision_exclude"] = excludes + list(doc.get("collision_exclude") or [])
    return out


def _absolute(value: Any, relative_to: Path) -> Any:
    """A file path of a YAML made absolute against that YAML's folder (asset://, python:// and None kept)."""
    if not isinstance(value, str) or value.startswith((ASSET_SCHEME, PYTHON_SCHEME)):
        return value
    path = Path(value).expanduser()
    return str(path if path.is_absolute() else (relative_to.parent / path).resolve())

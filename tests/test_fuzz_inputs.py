"""Fuzzed user files: every mutation of a robot YAML, an object file or a checkpoint is a named error or a
valid load; never a crash, a hang or a NaN that reaches a result.

CI runs a fixed, bounded set of examples (derandomized). `BGR_FUZZ=long pytest tests/test_fuzz_inputs.py`
runs the longer local profile (docs/reliability.md).
"""

from __future__ import annotations

import copy
import io
import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

hypothesis = pytest.importorskip("hypothesis", reason="the fuzz tests need hypothesis (pip install 'bgr[test]')")
from hypothesis import HealthCheck, event, given, settings, strategies as st  # noqa: E402

from bgr.learn.checkpoint import CheckpointError  # noqa: E402
from bgr.objects.importer import ImportOptions, ObjectImportError, import_folder  # noqa: E402
from bgr.robot.loader import expanded_document, load_robot  # noqa: E402
from bgr.robot.spec import RobotSpecError  # noqa: E402

settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True, database=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.register_profile("long", max_examples=1500, deadline=None, derandomize=False,
                          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.load_profile("long" if os.environ.get("BGR_FUZZ") == "long" else "ci")

DEFAULT_YAML = Path(load_robot("default").source)
BASE_DOC = expanded_document(DEFAULT_YAML)     # parts expanded, file paths absolute


def _leaf_paths(x, path=()):
    if isinstance(x, dict):
        for k, v in x.items():
            yield path + (k,)
            yield from _leaf_paths(v, path + (k,))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield path + (i,)
            yield from _leaf_paths(v, path + (i,))


PATHS = sorted(set(_leaf_paths(BASE_DOC)), key=str)
BAD_VALUES = st.sampled_from([None, "text", [], {}, [1.0, 2.0], float("nan"), float("inf"), -1.0, 0.0, 1e30,
                              -1e30, True, {"a": 1}, "1e3", 12])


def _set(doc, path, value, delete=False):
    node = doc
    for key in path[:-1]:
        node = node[key]
    if delete:
        if isinstance(node, dict):
            del node[path[-1]]
        else:
            node.pop(path[-1])
    else:
        node[path[-1]] = value


def _all_finite(spec) -> bool:
    arrays = [spec.arm_home, spec.hand.pregrasp, spec.hand.contact_weights]
    for g in (spec.arm, spec.hand.group):
        arrays += [g.kp, g.kd, g.effort, g.armature, g.damping]
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays) and \
        math.isfinite(spec.hand.v_max) and math.isfinite(spec.hand.slow_down_distance)


@given(mutations=st.lists(st.tuples(st.sampled_from(PATHS), BAD_VALUES, st.booleans()), min_size=1, max_size=3))
def test_a_mutated_robot_yaml_is_a_named_error_or_a_valid_robot(tmp_path_factory, mutations):
    doc = copy.deepcopy(BASE_DOC)
    for path, value, delete in mutations:
        try:
            _set(doc, path, value, delete)
        except (KeyError, IndexError, TypeError):   # an earlier mutation removed or replaced the parent
            continue
    path = tmp_path_factory.mktemp("yaml") / "robot.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    try:
        spec = load_robot(path)
    except RobotSpecError as err:
        assert str(path) in str(err) or "robot" in str(err)      # names the file
        event("named error")
        return
    event("valid load")
    assert _all_finite(spec), f"{mutations}: loaded with a non-finite number"
    lo, hi = spec.hand.group.lower, spec.hand.group.upper
    assert np.all(lo <= hi) and np.all((spec.hand.pregrasp >= lo - 1e-9) & (spec.hand.pregrasp <= hi + 1e-9))


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["limits"].update(joint1=[1.0, -1.0]) if "limits" in d else d.update(limits={"joint1": [1.0, -1.0]}),
     "limits"),
    (lambda d: d["arm"].update(home=[5.0] * 7), "arm.home"),
    (lambda d: d["arm"].update(kp=[600.0, float("nan"), 400.0, 400.0, 150.0, 150.0, 100.0]), "arm.kp"),
    (lambda d: d["hand"].update(kd=-0.16), "hand.kd"),
    (lambda d: d["hand"].pop("palm"), "hand.palm"),
])
def test_named_robot_yaml_mistakes(tmp_path, edit, field):
    doc = copy.deepcopy(BASE_DOC)
    edit(doc)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    with pytest.raises(RobotSpecError, match=field.replace(".", r"\.")):
        load_robot(path)


# ------------------------------------------------------------------ object files
BOX_OBJ = "".join(f"v {x} {y} {z}\n" for x in (0, 0.04) for y in (0, 0.04) for z in (0, 0.04)) + \
    "f 1 3 2\nf 2 3 4\nf 5 6 7\nf 6 8 7\nf 1 2 5\nf 2 6 5\nf 3 7 4\nf 4 7 8\nf 1 5 3\nf 3 5 7\nf 2 4 6\nf 4 8 6\n"
URDF = """<robot name="thing"><link name="body">
  <contact><lateral_friction value="{friction}"/></contact>
  <inertial><mass value="{mass}"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  <collision><geometry><mesh filename="thing.obj" scale="{scale} {scale} {scale}"/></geometry></collision>
</link></robot>"""
HULLS = ImportOptions(decompose=False)    # the files' parsing is fuzzed here, not CoACD (tests/test_object_sets.py)
NUMBERS = st.sampled_from(["0", "-1", "nan", "inf", "1e-12", "1e9", "abc", "", "0.1", "1"])


def _check_objects(specs):
    for o in specs:
        assert math.isfinite(o.mass) and o.mass > 0 and math.isfinite(o.friction) and o.friction >= 0
        assert all(math.isfinite(s) and s > 0 for s in o.size)
        for p in o.parts:
            assert all(math.isfinite(v) for v in (*p.size, *p.pos, *p.quat))


@given(cut=st.floats(0.0, 1.0), which=st.sampled_from(["obj", "urdf"]),
       mass=NUMBERS, scale=NUMBERS, friction=NUMBERS)
def test_a_truncated_or_odd_object_file_is_a_named_error_or_a_valid_object(tmp_path_factory, cut, which, mass,
                                                                           scale, friction):
    src = tmp_path_factory.mktemp("obj")
    urdf = URDF.format(mass=mass, scale=scale, friction=friction)
    obj = BOX_OBJ
    if which == "obj":
        obj = obj[: int(len(obj) * cut)]
    else:
        urdf = urdf[: int(len(urdf) * cut)] if cut < 0.97 else urdf
    (src / "thing.obj").write_text(obj)
    (src / "thing.urdf").write_text(urdf)
    try:
        specs = import_folder(src, src / "out", HULLS)
    except ObjectImportError as err:
        assert "thing" in str(err)                # names the file
        event("named error")
        return
    event("valid load")
    _check_objects(specs)


@pytest.mark.parametrize("mesh", [
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n",      # flat: zero volume
    "v 0 0 0\nv 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n",                 # degenerate
    "v 0 0 0\nv 0.04 0 0\nv 0 0.04 0\nv 0 0 0.04\nf 1 2 3\n",         # open (not watertight): its hull is used
])
def test_degenerate_meshes(tmp_path, mesh):
    (tmp_path / "m.obj").write_text(mesh)
    try:
        specs = import_folder(tmp_path, tmp_path / "out", HULLS)
    except ObjectImportError as err:
        assert "m.obj" in str(err)
        return
    _check_objects(specs)


# ------------------------------------------------------------------ checkpoints
@pytest.fixture(scope="module")
def student_bytes():
    from bgr.learn.policies import shipped_policy_path

    return shipped_policy_path("student", load_robot("default")).read_bytes()


def _resolve(path):
    from bgr.learn.policies import resolve_policy

    return resolve_policy(path, load_robot("default"))


@given(cut=st.integers(0, 2000), flip=st.integers(0, 10**6))
def test_a_truncated_or_corrupt_checkpoint_is_not_a_bgr_checkpoint(tmp_path_factory, student_bytes, cut, flip):
    data = bytearray(student_bytes[: len(student_bytes) * cut // 2000])
    if data and flip % 3 == 0:
        data[flip % len(data)] ^= 0xFF
    path = tmp_path_factory.mktemp("ckpt") / "policy.pt"
    path.write_bytes(bytes(data))
    try:
        policy = _resolve(path)
    except CheckpointError as err:
        assert str(path) in str(err)
        event("named error")
        return
    event("valid load")
    assert policy.obs_dim == 200        # a flipped byte in padding can leave a valid file


def _edited_student(student_bytes, edit) -> bytes:
    data = torch.load(io.BytesIO(student_bytes), weights_only=True)
    edit(data["payload"])
    buf = io.BytesIO()
    torch.save(data, buf)
    return buf.getvalue()


@pytest.mark.parametrize("edit, words", [
    (lambda p: p["student"]["mlp.0.weight"].fill_(float("nan")), "non-finite"),
    (lambda p: p["student"].update({"mlp.0.weight": torch.zeros(3, 3)}), "shape"),
    (lambda p: p["student"].pop("mlp.6.bias"), "missing"),
    (lambda p: p.update(obs_dim="two hundred"), "obs_dim"),
    (lambda p: p.pop("cells"), "cells"),
])
def test_a_student_checkpoint_with_bad_tensors_is_refused(tmp_path, student_bytes, edit, words):
    path = tmp_path / "policy.pt"
    path.write_bytes(_edited_student(student_bytes, edit))
    with pytest.raises(CheckpointError, match=words):
        _resolve(path)


def test_a_checkpoint_of_another_kind_is_refused(tmp_path, student_bytes):
    data = torch.load(io.BytesIO(student_bytes), weights_only=True)
    data["kind"] = "teacher-run"
    path = tmp_path / "policy.pt"
    torch.save(data, path)
    with pytest.raises(CheckpointError, match="'teacher-run' checkpoint"):
        _resolve(path)

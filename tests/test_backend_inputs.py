"""backends/inputs.py: the argument checks every backend shares, and the same refusal on every engine."""

import numpy as np
import pytest

from bgr.backends import available_backends
from bgr.backends.inputs import (
    float_rows, joint_commands, object_choice, object_frictions, object_masses, servo_gains, world_ids,
)
from bgr.objects.library import default_objects
from bgr.scene import SceneSpec


def test_world_ids_accepts_indices_scalars_and_masks():
    np.testing.assert_array_equal(world_ids([2, 0], 3), [2, 0])
    np.testing.assert_array_equal(world_ids(1, 3), [1])
    np.testing.assert_array_equal(world_ids(np.array([True, False, True]), 3), [0, 2])
    assert world_ids([], 3).size == 0


@pytest.mark.parametrize("ids, error, words", [
    ([3], IndexError, "in [0, 3)"), ([-1], IndexError, "in [0, 3)"), ([0, 0], ValueError, "unique"),
    (np.array([True, False]), ValueError, "boolean mask must have shape (3,)"),
    ([0.5], TypeError, "integer world indices"),
])
def test_world_ids_refuses_bad_ids(ids, error, words):
    with pytest.raises(error) as err:
        world_ids(ids, 3)
    assert words in str(err.value)


def test_float_rows_and_joint_commands_name_the_argument():
    assert float_rows("reset(q)", np.zeros((2, 3)), 2, 3).dtype == np.float64
    with pytest.raises(ValueError, match=r"reset\(q\): expected shape \(2, 3\)"):
        float_rows("reset(q)", np.zeros((2, 4)), 2, 3)
    with pytest.raises(ValueError, match="mass: expected finite"):
        float_rows("mass", [1.0, np.nan], 2)
    q = np.zeros((2, 5, 3))
    joint_commands(q, q, 2, 3)
    with pytest.raises(ValueError, match=r"step\(q_cmd\): expected shape \(2, T, 3\)"):
        joint_commands(np.zeros((2, 5, 4)), np.zeros((2, 5, 4)), 2, 3)
    with pytest.raises(ValueError, match=r"step\(qd_cmd\)"):
        joint_commands(q, np.zeros((2, 4, 3)), 2, 3)
    with pytest.raises(ValueError, match="T must be >= 1"):
        joint_commands(np.zeros((2, 0, 3)), np.zeros((2, 0, 3)), 2, 3)
    bad = q.copy()
    bad[1, 2, 0] = np.inf
    with pytest.raises(ValueError, match="finite"):
        joint_commands(bad, q, 2, 3)
    kp, kd = servo_gains([[1.0, 2.0]], [[0.0, 0.1]], 1, 2)
    assert kp.shape == kd.shape == (1, 2)
    with pytest.raises(ValueError, match="kp and kd must be >= 0"):
        servo_gains([[1.0, 2.0]], [[0.0, -0.1]], 1, 2)
    with pytest.raises(ValueError, match=r"set_gains\(kd\): expected shape \(1, 2\)"):
        servo_gains([[1.0, 2.0]], [0.0, 0.1], 1, 2)


def test_object_choice_masses_and_frictions():
    idx, scale = object_choice([2, 0], None, 2, 3)
    np.testing.assert_array_equal(idx, [2, 0])
    np.testing.assert_array_equal(scale, [1.0, 1.0])
    np.testing.assert_array_equal(object_choice(1, 0.9, 1, 3)[1], [0.9])         # scalars for one world
    for args, error, words in [(([3], None), IndexError, "values in [0, 3), got [3]"),
                               (([0.5], None), TypeError, "integer indices"),
                               (([0, 1], None), ValueError, r"object_index\): expected shape \(1,\)"),
                               (([0], [0.0]), ValueError, "factors > 0")]:
        with pytest.raises(error, match=words):
            object_choice(*args[:1], args[1], 1, 3)
    with pytest.raises(ValueError, match=r"masses > 0 kg"):
        object_masses([0.1, 0.0], 2)
    with pytest.raises(ValueError, match="finite"):
        object_masses([np.nan], 1)
    with pytest.raises(ValueError, match="coefficients >= 0"):
        object_frictions([-0.1], 1)
    np.testing.assert_array_equal(object_frictions(0.0, 1), [0.0])


@pytest.mark.parametrize("engine", available_backends())
def test_every_engine_refuses_duplicate_worlds_and_nonfinite_poses(engine):
    import warnings

    from bgr.backends import make_backend

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        b = make_backend(engine, SceneSpec(robot=None, objects=default_objects()[:1]), 2, num_threads=1)
    try:
        pose = np.array([[0.5, 0.0, 0.9, 1.0, 0.0, 0.0, 0.0]] * 2)
        with pytest.raises(ValueError, match="unique"):
            b.reset([0, 0], np.zeros((2, 0)), pose)
        pose[1, 0] = np.nan
        with pytest.raises(ValueError, match="finite"):
            b.reset([0, 1], np.zeros((2, 0)), pose)
        with pytest.raises(ValueError, match=r"set_gains\(kp\): expected shape \(2, 0\)"):
            b.set_gains([0, 1], np.zeros((1, 0)), np.zeros((2, 0)))
        with pytest.raises(IndexError, match=r"set_object\(object_index\): expected values in \[0, 1\)"):
            b.set_object([0], [1])
        with pytest.raises(ValueError, match=r"set_object_mass\(mass\): expected masses > 0 kg"):
            b.set_object_mass([0, 1], [0.1, -1.0])
        with pytest.raises(ValueError, match=r"set_object_friction\(friction\): expected shape \(2,\)"):
            b.set_object_friction([0, 1], [0.5])
    finally:
        b.close()

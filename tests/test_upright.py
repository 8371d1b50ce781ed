"""``TaskSpec.upright``: the body's up axis within 60 degrees of vertical, read off each
suite model's root joints, against hand-made poses; and the eval reports it."""

import math

import numpy as np
import pytest

import sags_brax


def _quat_about_x(deg):
    h = math.radians(deg) / 2
    return [math.cos(h), math.sin(h), 0.0, 0.0]  # w, x, y, z


@pytest.mark.parametrize("name", ["ant", "humanoid"])
def test_a_free_body_is_upright_within_60_degrees(name):
    spec = sags_brax.make(name).spec
    nq = spec.render.model().nq
    poses = np.zeros((5, nq))
    for row, deg in enumerate((0, 45, 59, 61, 180)):
        poses[row, 3:7] = _quat_about_x(deg)
    np.testing.assert_allclose(spec.up_cosine(poses)[[0, 1, 4]], [1.0, math.sqrt(0.5), -1.0],
                               atol=1e-6)
    assert spec.upright(poses).tolist() == [True, True, True, False, False]
    # a yaw (about z) leaves it standing
    yaw = np.zeros((1, nq))
    yaw[0, 3:7] = [math.cos(1.0), 0.0, 0.0, math.sin(1.0)]
    assert spec.upright(yaw).tolist() == [True]


def test_a_planar_body_is_upright_by_its_pitch():
    spec = sags_brax.make("halfcheetah").spec
    model = spec.render.model()
    q = np.zeros((4, model.nq))
    q[:, 2] = np.radians([0, 50, 70, 180])  # rootx, rootz, rooty
    assert spec.upright(q).tolist() == [True, True, False, False]


def test_an_arm_has_no_upright():
    spec = sags_brax.make("reacher").spec
    assert spec.up_cosine is None and spec.upright(np.zeros((3, 4))) is None
    assert sags_brax.make("amoeba").spec.upright(np.zeros((3, 4))) is None

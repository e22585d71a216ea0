"""Paths: analytic gamma-derivatives against finite differences, the float sample, the closest
point and the ``gamma`` initial condition; config errors name the key."""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cpf_coordination.config import ConfigError, Section
from cpf_vehicle.paths import Helix, Line, closest_gamma, initial_gamma, path_from_config

PATHS = {
    "line": Line(origin=np.array([1.0, -2.0, 0.5]), velocity=np.array([0.7, -1.3, 0.2])),
    "circle": Helix(center=np.array([2.0, -1.0, 0.0]), radius=6.0, period=2 * math.pi,
                    phase=0.4, climb=0.0),
    "helix": Helix(center=np.array([0.0, 0.0, -3.0]), radius=20.0, period=400.0,
                   phase=-3 * math.pi / 4, climb=0.05),
}
GAMMAS = (-37.0, -0.8, 0.0, 0.3, 2.9, 123.4)


@pytest.mark.parametrize("name", sorted(PATHS))
@pytest.mark.parametrize("gamma", GAMMAS)
def test_derivatives_match_central_differences(name, gamma):
    path = PATHS[name]
    h = 1e-4 * (path.period if isinstance(path, Helix) else 1.0) / (2 * math.pi)
    analytic = path.derivatives(gamma, 3)
    assert len(analytic) == 4
    for n in range(1, 4):
        lower_plus = path.derivatives(gamma + h, n - 1)[n - 1]
        lower_minus = path.derivatives(gamma - h, n - 1)[n - 1]
        fd = (lower_plus - lower_minus) / (2 * h)
        scale = max(1.0, float(np.max(np.abs(analytic[n]))))
        assert_allclose(analytic[n], fd, rtol=1e-6, atol=1e-7 * scale,
                        err_msg=f"{name}: derivative of order {n} at gamma={gamma}")


@pytest.mark.parametrize("name", sorted(PATHS))
def test_derivatives_from_position_directly(name):
    """Order 1..3 from z_d alone (no chaining through analytic derivatives)."""
    path = PATHS[name]
    gamma = 0.7
    h = 1e-2 * (path.period if isinstance(path, Helix) else 1.0) / (2 * math.pi)
    z = {k: path.derivatives(gamma + k * h, 0)[0] for k in (-2, -1, 0, 1, 2)}
    fd = [
        (z[1] - z[-1]) / (2 * h),
        (z[1] - 2 * z[0] + z[-1]) / h ** 2,
        (z[2] - 2 * z[1] + 2 * z[-1] - z[-2]) / (2 * h ** 3),
    ]
    analytic = path.derivatives(gamma, 3)
    for n in range(1, 4):
        scale = max(1.0, float(np.max(np.abs(analytic[n]))))
        assert_allclose(analytic[n], fd[n - 1], rtol=1e-3, atol=1e-3 * scale)


@pytest.mark.parametrize("order", (0, 1, 2, 3, 4))
@pytest.mark.parametrize("name", sorted(PATHS))
def test_derivative_list_length(name, order):
    assert len(PATHS[name].derivatives(0.2, order)) == order + 1


@pytest.mark.parametrize("name", sorted(PATHS))
@pytest.mark.parametrize("gamma", GAMMAS)
def test_sample_is_the_first_three_derivatives_as_floats(name, gamma):
    """The controllers' float sample and the array form are one formula, bit for bit."""
    path = PATHS[name]
    sample = path.sample(gamma)
    assert all(type(c) is float for triple in sample for c in triple)
    for triple, array in zip(sample, path.derivatives(gamma, 2), strict=True):
        assert np.array_equal(np.array(triple), array)
    assert sample.pd == tuple(path.derivatives(gamma, 0)[0])


def test_helix_geometry():
    path = PATHS["helix"]
    w = 2 * math.pi / path.period
    g = 13.0
    zd = path.derivatives(g, 0)[0]
    expected = path.center + np.array([path.radius * math.cos(w * g + path.phase),
                                       path.radius * math.sin(w * g + path.phase),
                                       path.climb * g])
    assert_allclose(zd, expected, rtol=1e-12)


def test_path_from_config_builds_each_type():
    line = path_from_config(Section({"type": "line", "origin": [1, 2, 3],
                                     "velocity": [1, 0, 0]}, "path"))
    assert isinstance(line, Line)
    assert_allclose(line.derivatives(2.0, 0)[0], [3.0, 2.0, 3.0])
    circle = path_from_config(Section({"type": "circle", "radius": 5, "period": 10}, "path"))
    assert isinstance(circle, Helix) and circle.climb == 0.0
    helix = path_from_config(Section({"type": "helix", "radius": 5, "period": 10,
                                      "climb": 0.1, "phase": 1.0, "center": [0, 1, 2]},
                                     "path"))
    assert helix.climb == 0.1 and helix.phase == 1.0


@pytest.mark.parametrize("data, key", [
    ({"type": "spiral", "radius": 5, "period": 10}, "path.type"),
    ({"type": "line", "velocity": [0, 0, 0]}, "path.velocity"),
    ({"type": "line"}, "path.velocity"),
    ({"type": "line", "velocity": [1, 0]}, "path.velocity"),
    ({"type": "circle", "radius": -5, "period": 10}, "path.radius"),
    ({"type": "circle", "radius": 0, "period": 10}, "path.radius"),
    ({"type": "helix", "radius": 5, "period": 0}, "path.period"),
    ({"type": "circle", "radius": 5, "period": 10, "climb": 1.0}, "path.climb"),
    ({"type": "circle", "radius": 5, "period": 10, "raduis": 1.0}, "path.raduis"),
])
def test_path_from_config_errors_name_the_key(data, key):
    with pytest.raises(ConfigError) as info:
        path_from_config(Section(data, "path", file="scenario.yaml"))
    assert info.value.key == key
    assert key in str(info.value) and "scenario.yaml" in str(info.value)


CIRCLE_2D = Helix(center=np.array([1.0, -0.5, 0.0]), radius=8.0, period=2 * math.pi, phase=0.3,
                  climb=0.0)
LINE_2D = Line(origin=np.array([0.0, 1.0, 0.0]), velocity=np.array([1.0, 0.5, 0.0]))


@pytest.mark.parametrize("target", [-2.5, 0.0, 1.2, 3.0])
def test_closest_gamma(target):
    p = CIRCLE_2D.derivatives(target, 0)[0][:2]
    radial = (p - CIRCLE_2D.center[:2]) / CIRCLE_2D.radius
    assert_allclose(closest_gamma(CIRCLE_2D, CIRCLE_2D.center[:2] + 3.0 * radial), target,
                    atol=1e-10)
    q = LINE_2D.derivatives(target, 0)[0][:2] + 2.0 * np.array([-0.5, 1.0])  # normal offset
    assert_allclose(closest_gamma(LINE_2D, q), target, atol=1e-10)


def test_closest_gamma_in_3d_uses_the_height():
    # on the axis every point of a turn is at the same planar distance (a tie, resolved by
    # rounding); in 3-D |z_d - p|^2 = r^2 + (climb gamma - z)^2 is least at gamma = z / climb
    helix = Helix(center=np.zeros(3), radius=1.0, period=2 * math.pi, phase=0.0, climb=0.5)
    point = (0.0, 0.0, 0.5)
    assert_allclose(closest_gamma(helix, point, planar=False), 1.0, atol=1e-10)
    assert abs(closest_gamma(helix, point, planar=True) - 1.0) > 0.1


@pytest.mark.parametrize("raw, expected", [(None, 0.0), (2, 2.0), (-1.5, -1.5)])
def test_initial_gamma_number(raw, expected):
    data = {} if raw is None else {"gamma": raw}
    gamma = initial_gamma(Section(data, "initial"), PATHS["circle"], (0.0, 0.0), planar=True)
    assert gamma == expected and type(gamma) is float


def test_initial_gamma_closest_is_the_closest_point():
    path = PATHS["circle"]
    start = path.derivatives(1.2, 0)[0] * 1.5 - path.center * 0.5      # radially outside
    gamma = initial_gamma(Section({"gamma": "closest"}, "initial"), path, start, planar=True)
    assert_allclose(gamma, 1.2, atol=1e-10)


@pytest.mark.parametrize("raw", ["nearest", True, float("nan"), [0.0]])
def test_initial_gamma_errors_name_the_key(raw):
    with pytest.raises(ConfigError) as info:
        initial_gamma(Section({"gamma": raw}, "agents[0].initial", file="s.yaml"),
                      PATHS["line"], (0.0, 0.0, 0.0), planar=False)
    assert info.value.key == "agents[0].initial.gamma" and "closest" in str(info.value)

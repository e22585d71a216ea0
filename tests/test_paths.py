"""Paths: analytic gamma-derivatives against finite differences; config errors name the key."""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cpf_coordination.config import ConfigError, Section
from cpf_vehicle.paths import Helix, Line, path_from_config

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

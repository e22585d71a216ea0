"""Desired paths z_d(gamma) in R^3 with their gamma-derivatives (pure functions of gamma).

`derivatives(gamma, order)` returns the list [z_d, z_d^gamma, z_d^gamma2, ...] up to `order`,
so controllers take exactly the derivatives they need. Planar agents use the first two
components.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cpf_coordination.config import Section


@dataclass(frozen=True)
class Line:
    """z_d(gamma) = origin + gamma * velocity (velocity: metres per unit of gamma)."""

    origin: np.ndarray
    velocity: np.ndarray

    def derivatives(self, gamma: float, order: int = 3) -> list[np.ndarray]:
        out = [self.origin + gamma * self.velocity, self.velocity.copy()]
        out += [np.zeros(3) for _ in range(order - 1)]
        return out[: order + 1]


@dataclass(frozen=True)
class Helix:
    """z_d(gamma) = (cx + r cos(w gamma + phase), cy + r sin(w gamma + phase), cz + climb gamma).

    w = 2 pi / period. The paper's paths are Helix(radius=c_i, period=T, phase=phi_d, climb=d).
    A circle is a helix with climb 0.
    """

    center: np.ndarray
    radius: float
    period: float
    phase: float
    climb: float

    def derivatives(self, gamma: float, order: int = 3) -> list[np.ndarray]:
        w = 2.0 * math.pi / self.period
        a = w * gamma + self.phase
        c, s = math.cos(a), math.sin(a)
        out = [self.center + np.array([self.radius * c, self.radius * s, self.climb * gamma])]
        # d^n/dgamma^n of (r cos a, r sin a) cycles through (-s, c), (-c, -s), (s, -c), (c, s)
        cycle = ((-s, c), (-c, -s), (s, -c), (c, s))
        for n in range(1, order + 1):
            dx, dy = cycle[(n - 1) % 4]
            scale = self.radius * w ** n
            out.append(np.array([scale * dx, scale * dy, self.climb if n == 1 else 0.0]))
        return out


Path = Line | Helix


def path_from_config(section: Section) -> Path:
    """Build a path from its scenario section (`type`: line, circle or helix)."""
    kind = section.choice("type", ("line", "circle", "helix"))
    if kind == "line":
        path: Path = Line(origin=section.vector("origin", 3, [0.0, 0.0, 0.0]),
                          velocity=section.vector("velocity", 3))
        if not np.linalg.norm(path.velocity) > 0:
            raise section.error("velocity", section.data["velocity"], "a non-zero vector")
    else:
        path = Helix(center=section.vector("center", 3, [0.0, 0.0, 0.0]),
                     radius=section.number("radius", positive=True),
                     period=section.number("period", positive=True),
                     phase=section.number("phase", 0.0),
                     climb=section.number("climb", 0.0) if kind == "helix" else 0.0)
    section.finish()
    return path

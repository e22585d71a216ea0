"""Desired paths z_d(gamma) in R^3 with their gamma-derivatives (pure functions of gamma).

`derivatives(gamma, order)` returns [z_d, z_d^gamma, z_d^gamma2, ...] as arrays; `sample(gamma)`
returns the first three as float triples, for the controllers' right-hand sides. Planar agents
use the first two components. `initial_gamma` reads the ``gamma`` initial condition (SPEC D8).
Formulas: docs/maths.md §(14)–(17) (planar agents) and §D7 (the AUV), paper paths in §(22)–(23).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cpf_coordination.config import Section

__all__ = ["DesiredPath", "Helix", "Line", "PathSample", "closest_gamma", "initial_gamma",
           "path_from_config"]

Triple = tuple[float, float, float]


class PathSample(NamedTuple):
    """z_d(gamma), dz_d/dgamma and d^2 z_d/dgamma^2 at one gamma, as float triples."""

    pd: Triple
    pd_g: Triple
    pd_gg: Triple


def _floats(a: np.ndarray) -> Triple:
    x, y, z = a.tolist()
    return x, y, z


@dataclass(frozen=True)
class Line:
    """z_d(gamma) = origin + gamma * velocity (velocity: metres per unit of gamma)."""

    origin: np.ndarray
    velocity: np.ndarray
    _o: Triple = field(init=False, repr=False, compare=False)
    _v: Triple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_o", _floats(self.origin))
        object.__setattr__(self, "_v", _floats(self.velocity))

    def _derivatives(self, gamma: float, order: int) -> list[Triple]:
        (ox, oy, oz), (vx, vy, vz) = self._o, self._v
        out = [(ox + gamma * vx, oy + gamma * vy, oz + gamma * vz), (vx, vy, vz)]
        out += [(0.0, 0.0, 0.0)] * (order - 1)
        return out[: order + 1]

    def derivatives(self, gamma: float, order: int = 3) -> list[np.ndarray]:
        return [np.array(d) for d in self._derivatives(gamma, order)]

    def sample(self, gamma: float) -> PathSample:
        pd, pd_g, pd_gg = self._derivatives(gamma, 2)
        return PathSample(pd, pd_g, pd_gg)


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
    _c: Triple = field(init=False, repr=False, compare=False)
    _w: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_c", _floats(self.center))
        object.__setattr__(self, "_w", 2.0 * math.pi / self.period)

    def _derivatives(self, gamma: float, order: int) -> list[Triple]:
        w, r, climb = self._w, self.radius, self.climb
        cx, cy, cz = self._c
        a = w * gamma + self.phase
        c, s = math.cos(a), math.sin(a)
        out = [(cx + r * c, cy + r * s, cz + climb * gamma)]
        # d^n/dgamma^n of (r cos a, r sin a) cycles through (-s, c), (-c, -s), (s, -c), (c, s)
        cycle = ((-s, c), (-c, -s), (s, -c), (c, s))
        for n in range(1, order + 1):
            dx, dy = cycle[(n - 1) % 4]
            scale = r * w ** n
            out.append((scale * dx, scale * dy, climb if n == 1 else 0.0))
        return out

    def derivatives(self, gamma: float, order: int = 3) -> list[np.ndarray]:
        return [np.array(d) for d in self._derivatives(gamma, order)]

    def sample(self, gamma: float) -> PathSample:
        pd, pd_g, pd_gg = self._derivatives(gamma, 2)
        return PathSample(pd, pd_g, pd_gg)


DesiredPath = Line | Helix


def path_from_config(section: Section) -> DesiredPath:
    """Build a path from its scenario section (`type`: line, circle or helix)."""
    kind = section.choice("type", ("line", "circle", "helix"))
    if kind == "line":
        path: DesiredPath = Line(origin=section.vector("origin", 3, [0.0, 0.0, 0.0]),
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


def closest_gamma(path: DesiredPath, point, *, planar: bool = True) -> float:
    """The path parameter of the path point closest to `point` (first 2 components if planar).

    Line: the (unique) minimiser, found by a Newton step on the quadratic distance. Helix: a
    720-point grid over gamma in [-period/2, period/2) (the first grid minimum wins a tie, e.g.
    a point at the centre of a circle), refined by safeguarded Newton iterations on
    d/dgamma |z_d - p|^2 / 2 = 0; the result lies in about [-period/2, period/2].
    """
    dim = 2 if planar else 3
    p = np.asarray(point, dtype=float)[:dim]

    def phi(g):
        zd = path.derivatives(g, 0)[0][:dim]
        return 0.5 * float(np.dot(zd - p, zd - p))

    if isinstance(path, Helix):
        half = 0.5 * path.period
        grid = np.linspace(-half, half, 721)[:-1]
        values = [phi(g) for g in grid]
        g = float(grid[int(np.argmin(values))])
        step = path.period / 720.0
    else:
        g, step = 0.0, math.inf
    for _ in range(50):
        zd, d1, d2 = (v[:dim] for v in path.derivatives(g, 2))
        grad = float(np.dot(zd - p, d1))
        hess = float(np.dot(d1, d1) + np.dot(zd - p, d2))
        if not hess > 0:
            break
        delta = -grad / hess
        if abs(delta) > step:            # stay inside the grid cell's basin
            delta = math.copysign(step, delta)
        if phi(g + delta) > phi(g) + 1e-15:
            break
        g += delta
        if abs(delta) < 1e-13 * max(1.0, abs(g)):
            break
    return float(g)


def initial_gamma(section: Section, path: DesiredPath, start, *, planar: bool) -> float:
    """The ``gamma`` key of an ``initial`` section: a finite number [0.0] or "closest" (D8).

    "closest" is `closest_gamma(path, start, planar=planar)`.
    """
    raw = section.raw("gamma", 0.0)
    if raw == "closest":
        return closest_gamma(path, start, planar=planar)
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise section.error("gamma", raw, 'a finite number or "closest"')
    return float(raw)

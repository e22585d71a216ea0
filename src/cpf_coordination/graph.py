"""The undirected communication graph G: adjacency A, degree D, Laplacian L = D - A."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class GraphError(ValueError):
    """An edge list that is not a simple graph on the agents 0..n-1."""

    pass


@dataclass(frozen=True)
class Graph:
    """The undirected communication graph G of n agents (edges as (i, j), i < j)."""

    n: int
    edges: tuple[tuple[int, int], ...]  # each undirected edge once, as (i, j) with i < j

    @classmethod
    def from_edges(cls, n: int, edges) -> "Graph":
        seen: set[tuple[int, int]] = set()
        for edge in edges:
            i, j = (int(v) for v in edge)
            if not (0 <= i < n and 0 <= j < n):
                raise GraphError(f"edge {edge} names an agent outside 0..{n - 1}")
            if i == j:
                raise GraphError(f"edge {edge} is a self-loop")
            e = (min(i, j), max(i, j))
            if e in seen:
                raise GraphError(f"edge {edge} is listed twice")
            seen.add(e)
        return cls(n, tuple(sorted(seen)))

    @property
    def adjacency(self) -> np.ndarray:
        a = np.zeros((self.n, self.n))
        for i, j in self.edges:
            a[i, j] = a[j, i] = 1.0
        return a

    @property
    def degree(self) -> np.ndarray:
        return np.diag(self.adjacency.sum(axis=1))

    @property
    def laplacian(self) -> np.ndarray:
        return self.degree - self.adjacency

    def neighbours(self, i: int) -> tuple[int, ...]:
        return tuple(sorted({j for e in self.edges if i in e for j in e if j != i}))

    def is_connected(self) -> bool:
        reached, frontier = {0}, [0]
        while frontier:
            i = frontier.pop()
            for j in self.neighbours(i):
                if j not in reached:
                    reached.add(j)
                    frontier.append(j)
        return len(reached) == self.n

    def algebraic_connectivity(self) -> float:
        """lambda_2(L): the second-smallest Laplacian eigenvalue (> 0 iff G is connected)."""
        if self.n < 2:
            return 0.0
        return float(np.linalg.eigvalsh(self.laplacian)[1])

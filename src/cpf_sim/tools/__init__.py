"""`cpf`: the part of ros2cli (ros2 topic / node / bag) cpf's users need, for the PyPI wheels.

One entry point (`cli.py`); one package per command (`topic/`, `node/`, `bag/`), one module
per verb and an `api.py` of shared helpers, in ros2cli's layout. A verb is a small class whose
docstring is its help, with `add_arguments(parser)` and `main(args)` returning an exit status
(0 / None) or an error message (one line on stderr, exit status 2). `graph.py` joins the ROS graph
(GraphNode); `rates.py` is the ROS-free arithmetic.
"""
from __future__ import annotations

import sys

__all__ = ["VerbError", "warn"]


class VerbError(RuntimeError):
    """An error a verb reports as one line on stderr, exit status 2 (ros2cli says 1)."""


def warn(text: str) -> None:
    """A warning on stderr (ros2cli prints its WARNING lines on stdout; cpf keeps stdout
    for the data so that it can be piped)."""
    print(text, file=sys.stderr, flush=True)

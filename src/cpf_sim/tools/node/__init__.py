"""`cpf node list`: ros2node's verbs cpf needs (list), same flags and output.

One module per verb; `api.py` holds the graph queries.
"""
from __future__ import annotations

from .list import ListVerb

__all__ = ["VERBS"]

VERBS = [ListVerb]

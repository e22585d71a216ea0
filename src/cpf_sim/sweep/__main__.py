"""`python -m cpf_sim.sweep` is `scripts/sweep.sh`: run a sweep file's cells on Dask.

The command line, its exit statuses and what it leaves are in `cli` and in the README
("Parameter sweeps").
"""
from __future__ import annotations

import sys

from .cli import main

__all__: list[str] = []

if __name__ == "__main__":
    sys.exit(main())

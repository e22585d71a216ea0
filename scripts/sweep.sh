#!/usr/bin/env bash
# Run a parameter sweep (cells = cases x grid x seeds of in-process runs) on Dask and leave
# one results table and its plots (README "Parameter sweeps").
#   scripts/sweep.sh SWEEP.yaml [--workers N] [--scheduler tcp://HOST:PORT] [--out DIR]
#                    [--resume] [--figures] [--stop-on-divergence]
# Sets the venv up first when it is missing or out of date (scripts/setup.sh; its output goes
# to stderr). Environment: CPF_VENV (default <checkout>/.venv), PYTHON (for a new venv).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CPF_VENV:-$ROOT/.venv}"
"$ROOT/scripts/setup.sh" --quiet >&2
exec "$VENV/bin/python" -m cpf_sim.sweep "$@"

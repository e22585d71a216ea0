#!/usr/bin/env bash
# Run a scenario (default: the paper's) and leave a run folder.
#   scripts/run_scenario.sh [SCENARIO.yaml] [--mode inprocess|distributed] [--out DIR]
#                           [--seed N] [--t-final S] [--set key=value]...
# Sets the venv up first when it is missing or out of date (scripts/setup.sh; its output goes
# to stderr). Environment: CPF_VENV (default <checkout>/.venv), PYTHON (for a new venv).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CPF_VENV:-$ROOT/.venv}"
"$ROOT/scripts/setup.sh" --quiet >&2
exec "$VENV/bin/python" -m cpf_sim.run "$@"

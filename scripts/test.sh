#!/usr/bin/env bash
# Run the test suite: bootstrap the venv (cheap when up to date), then pytest.
#   scripts/test.sh [PYTEST ARGS...]      e.g. scripts/test.sh -k msgs -x
# Environment: CPF_VENV (default <checkout>/.venv), PYTHON (for a new venv).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CPF_VENV:-$ROOT/.venv}"
"$ROOT/scripts/setup.sh"
cd "$ROOT"
exec "$VENV/bin/python" -m pytest tests -q "$@"

#!/usr/bin/env bash
# Run the quality gates and the test suite: bootstrap the venv (cheap when up to date), then
# ruff (style, parameter counts, complexity), lint-imports (the dependency contracts of
# docs/architecture.md), vulture (dead code; paths and confidence in pyproject.toml), then pytest.
#   scripts/test.sh                       the whole suite, in two pytest workers (pytest-xdist)
#   scripts/test.sh [PYTEST ARGS...]      e.g. scripts/test.sh -k msgs -x (one process)
#   scripts/test.sh tests/test_msgs.py    those files only (or FILE::TEST, one test)
#   scripts/test.sh -m "not ros"          the unit tests only (no ROS node processes)
# Environment: CPF_VENV (default <checkout>/.venv), PYTHON (for a new venv).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${CPF_VENV:-$ROOT/.venv}"
# Ctrl-C or SIGTERM while the venv is checked: one line, exit 130 (the program says its own)
trap 'echo "[test] interrupted while setting up: nothing was tested" >&2; exit 130' INT TERM
"$ROOT/scripts/setup.sh"
cd "$ROOT"
"$VENV/bin/ruff" check --quiet src tests benchmarks
contracts="$("$VENV/bin/lint-imports" --no-cache 2>&1)" || { echo "$contracts"; exit 1; }
"$VENV/bin/vulture"
# named test files or folders replace the default `tests`; the whole suite, asked for with no
# argument, runs in two workers, a test file to each at a time (most of its time is spent
# waiting for runs, not computing)
where=(tests)
for arg in "$@"; do [ -e "${arg%%::*}" ] && where=() && break; done
[ $# -eq 0 ] && where+=(-n 2 --dist loadfile)
# The program starts with INT and TERM ignored: an ignored signal stays ignored across exec and
# Python then installs no handler of its own, so an interrupt while the interpreter starts is
# not a traceback; its first lines take both over (cpf_sim.entry; the tests' conftest.py),
# and every process it starts gets the defaults back.
trap '' INT TERM
exec "$VENV/bin/python" -m pytest "${where[@]}" -q "$@"

#!/usr/bin/env bash
# Sets everything up (scripts/setup.sh test) and runs the whole check: ruff (lint and
# docstrings), mypy (types) and the test suite against the installed package. Arguments go to
# pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh test
.venv/bin/ruff check cosmos tests bench
.venv/bin/mypy
.venv/bin/pytest "$@"

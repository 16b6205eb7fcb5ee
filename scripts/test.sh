#!/usr/bin/env bash
# Sets everything up and runs the whole check: Debian's chromium for the 3D view's browser
# tests if it is missing (apt-get; pip cannot bring it), the package and its test tools
# (scripts/setup.sh test), then ruff (lint and docstrings), mypy (types) and the test suite
# against the installed package, on every processor (pytest-xdist; each test module stays on
# one worker, so its module fixtures are made once). Arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v chromium >/dev/null; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y chromium
fi
scripts/setup.sh test
.venv/bin/ruff check cosmos tests bench
.venv/bin/mypy
.venv/bin/pytest -n auto --dist loadscope "$@"

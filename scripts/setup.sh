#!/usr/bin/env bash
# Creates the project's virtual environment (.venv) if it is missing and installs COSMOS into
# it from this checkout (a regular, non-editable install), with the test tools if asked:
#   scripts/setup.sh          the package
#   scripts/setup.sh test     the package and its test tools
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$python" -m venv .venv
fi
extra=""
[ "${1:-}" = "test" ] && extra="[test]"
.venv/bin/python -m pip install --quiet --disable-pip-version-check ".${extra}"

#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite, on every core (pytest-xdist; a worker
# that runs out of tests takes some of another's, so none idles at the end); the
# editor's tests run on Xvfb.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest -q -p no:cacheprovider -n auto --dist worksteal "$@"

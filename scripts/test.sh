#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite, on every core (pytest-xdist; a worker
# that runs out of tests takes some of another's, so none idles at the end); the
# editor's tests run on Xvfb.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# BLAS and llvmpipe keep to the thread that calls them: the workers already fill the cores,
# and OpenBLAS's threads spin while they wait (with more threads than cores, a numerical
# part of the suite took a third longer).
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
export LP_NUM_THREADS="${LP_NUM_THREADS:-0}"
exec .venv/bin/python -m pytest -q -p no:cacheprovider -n auto --dist worksteal "$@"

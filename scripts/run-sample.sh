#!/usr/bin/env bash
# Set up (if needed), then resize a bundled photograph to 2x its width and bend
# the rocket of the bundled sample project; results go to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p out
.venv/bin/ebd resize assets/coffee.jpg -o out/coffee-wide.png --width 1200 \
    --report out/coffee-wide.report.json
.venv/bin/ebd deform assets/rocket-bend.ebd.json -o out/rocket-bend.png --background original \
    --report out/rocket-bend.report.json

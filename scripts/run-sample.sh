#!/usr/bin/env bash
# Set up (if needed) and resize a bundled sample photograph to twice its width.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p out
.venv/bin/ebd resize assets/coffee.jpg -o out/coffee-wide.png --width 1200 \
    --report out/coffee-wide.report.json
echo "wrote out/coffee-wide.png"

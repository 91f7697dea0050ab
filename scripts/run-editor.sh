#!/usr/bin/env bash
# Set up (if needed) and start the editor on a bundled sample (or on the file given).
# Without a display (a fresh headless machine) it runs on a virtual screen (Xvfb).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
    echo "no display: running the editor on a virtual screen (Xvfb) until stopped with Ctrl+C;" \
         "add --screenshot FILE.png to save a picture of it and quit" >&2
    exec xvfb-run -a -s "-screen 0 1600x1000x24" "$ROOT/.venv/bin/ebd-editor" "$@"
fi
exec "$ROOT/.venv/bin/ebd-editor" "$@"

#!/usr/bin/env bash
# Build the one-folder app with PyInstaller: dist/ebd-editor/ holds the executables
# ebd-editor and ebd, with Python, the libraries, Qt's plugins, the shaders and the
# samples, a .desktop file, an icon and install.sh; dist/ebd-editor-VERSION-linux-ARCH.tar.gz
# packs that folder. It runs from any folder, without the virtual environment.
#   bash scripts/bundle.sh                 ffmpeg (videos) from the system's PATH
#   EBD_BUNDLE_FFMPEG=1 bash scripts/bundle.sh   with imageio-ffmpeg's ffmpeg (about 170 MB)
# Linux only: PyInstaller builds for the system it runs on (no Windows or macOS from here).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || bash scripts/setup.sh
.venv/bin/python -c "import PyInstaller" 2>/dev/null \
    || .venv/bin/python -m pip install -q -e ".[editor,bundle]"

# the package as a wheel installs it (the checkout's own install is editable, a mapping
# PyInstaller does not follow)
SITE="$PWD/build/bundle-site"
rm -rf "$SITE"
.venv/bin/python -m pip install -q --no-deps --no-compile --target "$SITE" .

rm -rf dist/ebd-editor
EBD_BUNDLE_SITE="$SITE" .venv/bin/python -m PyInstaller --noconfirm --log-level WARN \
    --distpath dist --workpath build/pyinstaller scripts/bundle/ebd.spec

APP=dist/ebd-editor
cp scripts/bundle/ebd-editor.desktop scripts/bundle/install.sh assets/ebd-editor.svg \
    assets/ebd-editor.png "$APP/"
cp LICENSE "$APP/LICENSE"
VERSION=$(.venv/bin/python -c "import ebd; print(ebd.__version__)")
TARBALL="dist/ebd-editor-$VERSION-linux-$(uname -m).tar.gz"
tar -C dist -czf "$TARBALL" ebd-editor
echo "built $APP ($(du -sh "$APP" | cut -f1)) and $TARBALL ($(du -sh "$TARBALL" | cut -f1))"

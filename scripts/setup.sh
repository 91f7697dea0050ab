#!/usr/bin/env bash
# Set up a fresh machine: Debian packages for headless OpenGL, Xvfb and xdotool (the
# tests click in a real editor with it), then a virtual environment in .venv with the
# program and its test tools installed.
set -euo pipefail
cd "$(dirname "$0")/.."

DEB_PACKAGES=(xvfb xauth xdotool libegl1 libgl1 libglx-mesa0 libgl1-mesa-dri libglib2.0-0 libfontconfig1
    libdbus-1-3 libxkbcommon-x11-0 libxcb-cursor0 libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0
    libxcb-render-util0 libxcb-shape0 libxcb-xfixes0 libxcb-xkb1)
missing=()
for pkg in "${DEB_PACKAGES[@]}"; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    echo "installing Debian packages: ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi

PYTHON="${PYTHON:-python3}"
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# opencv-contrib-python-headless replaced opencv-python-headless: both are the cv2 module,
# and pip does not remove the old one, so an existing .venv drops it first
.venv/bin/python -m pip uninstall -y -q opencv-python-headless 2>/dev/null || true
.venv/bin/python -m pip install -q -e ".[test,editor,baselines,batch]"
# both were installed side by side before (the removal above took files of the shared
# cv2 folder): reinstall the contrib build's files
.venv/bin/python -c "import cv2; cv2.xphoto.inpaint" 2>/dev/null \
    || .venv/bin/python -m pip install -q --force-reinstall --no-deps opencv-contrib-python-headless
.venv/bin/python -c "import cv2; cv2.xphoto.inpaint"
# seam-carving compiles its functions (numba) at its first import and caches them beside
# it: once here, not in each test process at once
.venv/bin/python -c "import seam_carving"

# The Khronos glTF-Validator (npm), which the glTF exports' tests run through
# scripts/validate_gltf.mjs, and three.js, the viewer of scripts/gltf_viewer_shot.py,
# both pinned, into .tools/ (git-ignored). Without npm the tests that need the
# validator skip and say why.
NPM_TOOLS=(gltf-validator@2.0.0-dev.3.10 three@0.187.0)
if command -v npm >/dev/null 2>&1; then
    for tool in "${NPM_TOOLS[@]}"; do
        name="${tool%@*}" version="${tool##*@}"
        if ! grep -qs "\"version\": \"$version\"" ".tools/node_modules/$name/package.json"; then
            mkdir -p .tools
            npm install --prefix .tools --no-audit --no-fund --save-exact --loglevel=error \
                "$tool" >/dev/null || echo "note: npm could not install $tool into .tools/"
        fi
    done
fi

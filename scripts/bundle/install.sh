#!/usr/bin/env sh
# Install this folder for the current user: the commands ebd-editor and ebd in
# ~/.local/bin, the menu entry and its icon. Run it from the unpacked folder, where it stays.
set -eu
HERE="$(cd "$(dirname "$0")" && pwd)"
DATA="${XDG_DATA_HOME:-$HOME/.local/share}"
mkdir -p "$HOME/.local/bin" "$DATA/applications" "$DATA/icons/hicolor/scalable/apps" \
    "$DATA/icons/hicolor/128x128/apps"
ln -sf "$HERE/ebd-editor" "$HOME/.local/bin/ebd-editor"
ln -sf "$HERE/ebd" "$HOME/.local/bin/ebd"
cp "$HERE/ebd-editor.svg" "$DATA/icons/hicolor/scalable/apps/ebd-editor.svg"
cp "$HERE/ebd-editor.png" "$DATA/icons/hicolor/128x128/apps/ebd-editor.png"
sed "s|^Exec=ebd-editor|Exec=\"$HERE/ebd-editor\"|" "$HERE/ebd-editor.desktop" \
    > "$DATA/applications/ebd-editor.desktop"
echo "installed: ebd-editor and ebd in ~/.local/bin, the menu entry EBD Editor"

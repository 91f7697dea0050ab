"""The Qt editor. :func:`main` starts it, or says in one line how to install what it needs."""
from __future__ import annotations

import sys

#: How to install the editor's packages, for the message when they are missing.
INSTALL_HINT = 'pip install "ebd-editor[editor]"'


def main(argv: list[str] | None = None) -> int:
    """``ebd-editor``: start the editor (exit code 2 when its packages are missing)."""
    try:
        import pyqtgraph  # noqa: F401
        import PySide6  # noqa: F401
        import superqt  # noqa: F401
    except ImportError as exc:
        sys.stderr.write(f"ebd-editor: error: the editor needs {exc.name or 'its packages'}, "
                         f"which is not installed; install it with: {INSTALL_HINT}\n")
        return 2
    from ebd.editor.main import main as start

    return start(argv)

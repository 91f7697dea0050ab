"""Shared fixtures: sample images, a headless GL context, the CLI runner."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ["chelsea.png", "coffee.jpg", "rocket.jpg"]


@pytest.fixture(scope="session")
def gl_context():
    """One standalone EGL context for the whole session."""
    from app.renderer import standalone_context
    return standalone_context()


@pytest.fixture(scope="session")
def sample_images():
    """The bundled photographs as RGBA arrays, by file name."""
    return {name: np.asarray(Image.open(ROOT / "assets" / name).convert("RGBA"))
            for name in SAMPLES}


def run_cli(*args: str) -> tuple[int, str]:
    """Run ``ebd`` in-process; returns (exit code, stderr text)."""
    import contextlib
    import io

    from app.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse usage errors
            code = int(exc.code or 0)
    return code, err.getvalue()

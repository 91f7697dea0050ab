"""``pip install .`` gives a working program: the installed ``ebd`` finds its shaders."""
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from .conftest import ROOT


def test_installed_command_resizes_outside_the_checkout(tmp_path):
    exe = shutil.which("ebd", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("the ebd entry point is not installed in this environment")
    src = tmp_path / "in.png"
    Image.open(ROOT / "assets" / "rocket.jpg").save(src)
    proc = subprocess.run([exe, "resize", str(src), "-o", "out.png", "--width", "320"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert Image.open(tmp_path / "out.png").size == (320, 427)


def test_installed_editor_starts_on_the_sample(tmp_path):
    exe = shutil.which("ebd-editor", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("the ebd-editor entry point is not installed in this environment")
    shot = tmp_path / "shot.png"
    proc = subprocess.run([exe, "--screenshot", str(shot)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    im = Image.open(shot)
    assert im.size[0] > 600 and im.size[1] > 400
    # the canvas shows the photograph, not an empty dark frame
    pixels = np.asarray(im.convert("RGB").resize((64, 40))).reshape(-1, 3)
    assert len(np.unique(pixels, axis=0)) > 200

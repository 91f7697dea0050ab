"""``pip install .`` gives a working program: the installed ``ebd`` finds its shaders."""
import shutil
import subprocess
import sys
from pathlib import Path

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

"""``pip install .`` gives a working program: the installed ``ebd`` finds its shaders."""
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import ebd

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


def test_editor_without_its_packages_says_how_to_install():
    code = ("import sys; sys.modules['PySide6'] = None; from ebd.editor import main; "
            "sys.exit(main([]))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install "ebd-editor[editor]"' in lines[0], proc.stderr


def test_seam_without_its_package_says_how_to_install(monkeypatch, tmp_path):
    from .conftest import run_cli

    monkeypatch.setitem(sys.modules, "seam_carving", None)
    code, err = run_cli("resize", ROOT / "assets" / "rocket.jpg", "-o", tmp_path / "o.png",
                        "--width", "500", "--method", "seam")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert 'pip install "ebd-editor[baselines]"' in err
    assert not (tmp_path / "o.png").exists()


def test_python_m_runs_the_command_line_and_the_editor(tmp_path):
    out = tmp_path / "o.png"
    proc = subprocess.run([sys.executable, "-m", "ebd", "resize",
                           str(ROOT / "assets" / "rocket.jpg"), "-o", str(out), "--width", "300"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert Image.open(out).size == (300, 427)
    proc = subprocess.run([sys.executable, "-m", "ebd.editor", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "ebd-editor" in proc.stdout, proc.stderr


def test_the_wheel_installs_one_package(tmp_path):
    """``pip install .`` puts only ``ebd`` at the top level, with its shaders and assets
    (built from a copy, so the checkout gets no build folder)."""
    import zipfile

    source = tmp_path / "source"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in ("app", "solver", "shaders", "assets"):
        shutil.copytree(ROOT / name, source / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source / name)
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                           str(tmp_path), str(source)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    (wheel,) = tmp_path.glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"ebd", wheel.name.split("-")[0] + "-"
                                                 + wheel.name.split("-")[1] + ".dist-info"}
    assert {"ebd/solver/deform.py", "ebd/editor/window.py", "ebd/shaders/mesh.vert",
            "ebd/assets/rocket.jpg"} <= set(names)


def test_ebd_says_its_version():
    proc = subprocess.run([sys.executable, "-m", "ebd", "--version"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout == f"ebd {ebd.__version__}\n", proc.stderr

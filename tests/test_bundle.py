"""The one-folder app of ``scripts/bundle.sh``, unpacked from its ``.tar.gz`` outside the
checkout and run with a clean environment (no virtual environment on PATH, no PYTHONPATH).

The build takes minutes, so this runs only with ``EBD_BUNDLE_TEST=1`` (which builds the
bundle) or ``EBD_BUNDLE_TEST=built`` (which tests the one already in ``dist/``)."""
import csv
import json
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import ebd

from .conftest import ROOT

MODE = os.environ.get("EBD_BUNDLE_TEST", "")
pytestmark = pytest.mark.skipif(MODE not in ("1", "built"), reason=(
    "the bundle's build takes minutes: set EBD_BUNDLE_TEST=1 to build and test it, or "
    "EBD_BUNDLE_TEST=built to test the one in dist/"))
TARBALL = ROOT / "dist" / f"ebd-editor-{ebd.__version__}-linux-{os.uname().machine}.tar.gz"


@pytest.fixture(scope="module")
def app(tmp_path_factory) -> Path:
    """The bundle's folder, unpacked from the ``.tar.gz`` into a temporary folder."""
    if MODE == "1":
        proc = subprocess.run(["bash", str(ROOT / "scripts" / "bundle.sh")], cwd=ROOT,
                              capture_output=True, text=True, timeout=1800)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert TARBALL.is_file(), f"no {TARBALL.name} in dist/: run scripts/bundle.sh"
    where = tmp_path_factory.mktemp("unpacked")
    with tarfile.open(TARBALL) as tar:
        tar.extractall(where, filter="tar")
    return where / "ebd-editor"


def clean_env(home: Path) -> dict[str, str]:
    """What a desktop session gives a program: a home, the system's PATH, the display."""
    home.mkdir(exist_ok=True)
    return {"HOME": str(home), "PATH": "/usr/local/bin:/usr/bin:/bin", "LANG": "C.UTF-8",
            "DISPLAY": os.environ["DISPLAY"]}


def run(args: list, cwd: Path, home: str = "home") -> subprocess.CompletedProcess:
    """``args`` run in ``cwd`` with a clean environment and a fresh home; it must succeed."""
    proc = subprocess.run([str(a) for a in args], cwd=cwd, env=clean_env(cwd / home),
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    return proc


def test_the_folder_holds_both_commands_the_menu_entry_and_the_icon(app):
    for name in ("ebd-editor", "ebd", "install.sh"):
        assert os.access(app / name, os.X_OK), name
    entry = (app / "ebd-editor.desktop").read_text(encoding="utf-8")
    assert "Exec=ebd-editor %f" in entry and "Icon=ebd-editor" in entry
    assert Image.open(app / "ebd-editor.png").size == (128, 128)
    assert (app / "ebd-editor.svg").read_text(encoding="utf-8").startswith("<svg")


def test_install_sh_puts_the_commands_and_the_menu_entry_in_the_users_home(app, tmp_path):
    run(["sh", app / "install.sh"], tmp_path)
    home = tmp_path / "home"
    assert run([home / ".local" / "bin" / "ebd", "--version"], tmp_path).stdout.strip() \
        == f"ebd {ebd.__version__}"
    entry = home / ".local" / "share" / "applications" / "ebd-editor.desktop"
    assert f'Exec="{app}/ebd-editor" %f' in entry.read_text(encoding="utf-8")
    assert (home / ".local/share/icons/hicolor/scalable/apps/ebd-editor.svg").is_file()
    validate = shutil.which("desktop-file-validate")
    if validate:  # desktop-file-utils, where installed
        for path in (app / "ebd-editor.desktop", entry):
            proc = subprocess.run([validate, str(path)], capture_output=True, text=True)
            assert proc.returncode == 0 and not proc.stdout, proc.stdout


def test_bundled_ebd_says_its_version(app, tmp_path):
    proc = run([app / "ebd", "--version"], tmp_path)
    assert proc.stdout.strip() == f"ebd {ebd.__version__}"


def test_bundled_ebd_deforms_the_bundled_sample(app, tmp_path):
    assets = app / "_internal" / "ebd" / "assets"
    for name in ("rocket-bend.ebd.json", "rocket.jpg"):
        shutil.copy(assets / name, tmp_path / name)
    run([app / "ebd", "deform", "rocket-bend.ebd.json", "-o", "out.png", "--background",
         "original"], tmp_path)
    source = np.asarray(Image.open(tmp_path / "rocket.jpg").convert("RGB"), float)
    out = Image.open(tmp_path / "out.png")
    assert out.format == "PNG" and out.size == (source.shape[1], source.shape[0])
    change = np.abs(np.asarray(out.convert("RGB"), float) - source).mean(axis=2)
    project = json.loads((tmp_path / "rocket-bend.ebd.json").read_text(encoding="utf-8"))
    moved = [h for h in project["handles"] if h["rest"] != h["target"]]
    assert moved
    for handle in moved:  # the object left where the handle was, and came where it went
        for x, y in (handle["rest"], handle["target"]):
            assert change[y - 6:y + 7, x - 6:x + 7].mean() > 10, (handle, x, y)
    assert change[:, :200].max() < 1  # far from the rocket, the photograph as it was


def test_bundled_editor_shows_the_sample_as_the_installed_one_does(app, tmp_path):
    shot = tmp_path / "bundled.png"
    run([app / "ebd-editor", "--screenshot", shot], tmp_path)
    installed = shutil.which("ebd-editor", path=str(Path(sys.executable).parent))
    if installed is None:
        pytest.skip("no installed ebd-editor to compare the bundle's screenshot with")
    reference = tmp_path / "installed.png"
    run([installed, "--screenshot", reference], tmp_path, home="installed-home")
    bundled, expected = Image.open(shot).convert("RGB"), Image.open(reference).convert("RGB")
    assert bundled.size == expected.size and bundled.size[0] > 600 and bundled.size[1] > 400
    small = np.asarray(bundled.resize((160, 100)), float)
    # the canvas shows the photograph, not an empty frame, and as the installed editor does
    assert len(np.unique(small.reshape(-1, 3), axis=0)) > 200
    assert np.abs(small - np.asarray(expected.resize((160, 100)), float)).mean() < 4


def test_bundled_ebd_batch_runs_its_own_worker_processes(app, tmp_path):
    """The local Dask cluster's workers are the bundled executable started again."""
    inputs = tmp_path / "in"
    inputs.mkdir()
    photo = Image.open(app / "_internal" / "ebd" / "assets" / "rocket.jpg").resize((120, 80))
    for name in ("a.png", "b.png"):
        photo.save(inputs / name)
    run([app / "ebd", "batch", "in", "-o", "out", "--width", "90", "--workers", "2",
         "--results", "results.csv"], tmp_path)
    for name in ("a.png", "b.png"):
        assert Image.open(tmp_path / "out" / name).size == (90, 80)
    with open(tmp_path / "results.csv", encoding="utf-8", newline="") as rows:
        assert [row["status"] for row in csv.DictReader(rows)] == ["ok", "ok"]

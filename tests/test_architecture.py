"""The layout docs/design.md describes: the editor on top, the Qt-free application
below it, and the solvers, free of Qt, OpenGL and the application, at the bottom;
resources ship."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

from .conftest import ROOT


def test_import_linter_contracts_hold(tmp_path):
    """The editor on top, the Qt-free application below it, the solvers at the bottom,
    and no Qt or GL where it does not belong: checked on the ``ebd`` package laid out as
    it installs (import-linter reads a package from one folder, and in the checkout
    ``ebd.solver`` lives beside ``ebd``)."""
    ignore = shutil.ignore_patterns("__pycache__")
    shutil.copytree(ROOT / "app", tmp_path / "ebd", ignore=ignore)
    shutil.copytree(ROOT / "solver", tmp_path / "ebd" / "solver", ignore=ignore)
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    proc = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=tmp_path,
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "4 kept, 0 broken" in proc.stdout


def test_solver_imports_without_qt_or_gl():
    code = ("import sys, ebd.solver.resize, ebd.solver.local_global, ebd.solver.saliency;"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('PySide6', 'moderngl') "
            "or (m.startswith('ebd.') and not m.startswith('ebd.solver'))]; "
            "print(bad); assert not bad")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr

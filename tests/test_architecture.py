"""The layout docs/design.md describes: solver never imports Qt or OpenGL; resources ship."""
import shutil
import subprocess
import sys
from pathlib import Path

from .conftest import ROOT


def test_import_linter_contract_holds():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    proc = subprocess.run([exe, str(ROOT / "pyproject.toml")], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 kept, 0 broken" in proc.stdout


def test_solver_imports_without_qt_or_gl():
    code = ("import sys, solver.resize, solver.local_global, solver.saliency;"
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('PySide6', 'moderngl', 'app')]; print(bad); assert not bad")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr

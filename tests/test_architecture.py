"""The layout docs/design.md describes: the editor on top, a Qt-free app below it, and solver,
free of Qt, OpenGL and app, at the bottom; resources ship."""
import shutil
import subprocess
import sys
from pathlib import Path

from .conftest import ROOT


def test_import_linter_contracts_hold():
    """solver imports neither app nor Qt or GL; app outside app.editor imports no Qt;
    nothing but the editor imports app.editor."""
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    proc = subprocess.run([exe, str(ROOT / "pyproject.toml")], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "3 kept, 0 broken" in proc.stdout


def test_solver_imports_without_qt_or_gl():
    code = ("import sys, solver.resize, solver.local_global, solver.saliency;"
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('PySide6', 'moderngl', 'app')]; print(bad); assert not bad")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr

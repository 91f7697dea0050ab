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
    _laid_out(tmp_path)
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    proc = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=tmp_path,
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "4 kept, 0 broken" in proc.stdout


def _laid_out(folder: Path) -> Path:
    """The ``ebd`` package copied into ``folder`` as it installs (``ebd.solver`` inside)."""
    ignore = shutil.ignore_patterns("__pycache__")
    shutil.copytree(ROOT / "app", folder / "ebd", ignore=ignore)
    shutil.copytree(ROOT / "solver", folder / "ebd" / "solver", ignore=ignore)
    return folder


CIRCLES = """
import grimp
graph = grimp.build_graph("ebd", include_external_packages=False)
modules = sorted(graph.modules)
# Tarjan's strongly connected components, iteratively: each one of two modules or more
# is an import circle (imports inside functions and for annotations count)
index, low, on, stack, circles, counter = {}, {}, set(), [], [], [0]
for root in modules:
    if root in index:
        continue
    work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
    index[root] = low[root] = counter[0]; counter[0] += 1; stack.append(root); on.add(root)
    while work:
        v, children = work[-1]
        for w in children:
            if w not in index:
                index[w] = low[w] = counter[0]; counter[0] += 1; stack.append(w); on.add(w)
                work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                break
            if w in on:
                low[v] = min(low[v], index[w])
        else:
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                part = []
                while True:
                    w = stack.pop(); on.discard(w); part.append(w)
                    if w == v:
                        break
                if len(part) > 1:
                    circles.append(sorted(part))
print(circles)
"""


def test_the_import_graph_has_no_circles(tmp_path):
    """Not one import circle among ebd's modules, counting the imports inside functions
    and those for annotations alone (grimp, which import-linter installs)."""
    env = dict(os.environ, PYTHONPATH=str(_laid_out(tmp_path)))
    proc = subprocess.run([sys.executable, "-c", CIRCLES], cwd=tmp_path, capture_output=True,
                          text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", proc.stdout


def test_solver_imports_without_qt_or_gl():
    code = ("import sys, ebd.solver.resize, ebd.solver.local_global, ebd.solver.saliency;"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('PySide6', 'moderngl') "
            "or (m.startswith('ebd.') and not m.startswith('ebd.solver'))]; "
            "print(bad); assert not bad")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr

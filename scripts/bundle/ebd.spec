# PyInstaller spec of the one-folder app (run by scripts/bundle.sh): the executables
# `ebd-editor` and `ebd`, the console scripts of pyproject.toml, in one folder that shares
# one copy of Python, the libraries, Qt's plugins, the shaders and the sample assets.
# Modules are kept as files (noarchive), so the two executables share them too.
import os
from importlib.metadata import entry_points
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files

WORK = Path(workpath)  # noqa: F821 (PyInstaller's spec globals)
SITE = os.environ["EBD_BUNDLE_SITE"]  # the package installed (not editable) by bundle.sh
WITH_FFMPEG = os.environ.get("EBD_BUNDLE_FFMPEG") == "1"

# one launcher per console script, written from the installed entry points
launchers = []
for ep in sorted(entry_points(group="console_scripts"), key=lambda e: e.name):
    if ep.dist is None or ep.dist.name != "ebd-editor":
        continue
    module, func = ep.value.split(":")
    # (a launcher named ebd.py would be imported as the package ebd)
    script = WORK / f"launch_{ep.name.replace('-', '_')}.py"
    # freeze_support: the batch's Dask workers are this executable started again
    script.write_text(f"import multiprocessing\nimport sys\n\nmultiprocessing.freeze_support()\n"
                      f"from {module} import {func}\n\nsys.exit({func}())\n")
    launchers.append((ep.name, str(script)))
assert {name for name, _ in launchers} == {"ebd", "ebd-editor"}, launchers

# what neither executable needs: other Qt bindings, Tk, the test tools, and the baselines
# extra (seam carving, which brings numba and llvmlite, about 200 MB; see docs/install.md)
EXCLUDES = ["tkinter", "_tkinter", "PyQt5", "PyQt6", "PySide2", "IPython", "matplotlib",
            "pytest", "hypothesis", "_pytest", "importlinter", "seam_carving", "numba",
            "llvmlite", "pyqtgraph.opengl", "pyqtgraph.examples", "OpenGL", "bokeh"]


def package_data(kind: str) -> list[tuple[str, str]]:
    """The data files of the package ``ebd.KIND`` as installed (what pyproject's
    package-data ships), for ``ebd/KIND`` in the bundle."""
    folder = Path(SITE) / "ebd" / kind
    return [(str(path), f"ebd/{kind}") for path in sorted(folder.iterdir())
            if path.is_file() and path.suffix not in (".py", ".pyc")]


a = Analysis(  # noqa: F821
    [script for _, script in launchers],
    pathex=[SITE],
    datas=(package_data("shaders") + package_data("assets")
           # the face cascade of --protect-faces (read from cv2.data.haarcascades)
           + collect_data_files("cv2", subdir="data",
                                includes=["haarcascade_frontalface_default.xml"])),
    hiddenimports=["ebd.shaders", "ebd.assets", "ebd.editor.main"],
    excludes=EXCLUDES,
    noarchive=True,
)

# Qt modules and plugins nothing here uses (PySide6's hook collects by the modules imported;
# these come in through libraries that could use them), and Qt's translations (the editor
# speaks English)
UNUSED = ("Qt6Quick", "Qt6Qml", "Qt6Pdf", "Qt6VirtualKeyboard", "Qt6WebEngine", "Qt6Designer",
          "plugins/qmltooling", "plugins/designer", "plugins/sqldrivers", "plugins/printsupport",
          "plugins/tls", "plugins/networkinformation", "Qt/translations")


def keep(entry) -> bool:
    dest = entry[0].replace(os.sep, "/")
    if not WITH_FFMPEG and "imageio_ffmpeg/binaries/ffmpeg-" in dest:
        return False
    return not any(part in dest for part in UNUSED)


a.binaries = [entry for entry in a.binaries if keep(entry)]
a.datas = [entry for entry in a.datas if keep(entry)]
pyz = PYZ(a.pure)  # noqa: F821

# a.scripts: PyInstaller's runtime hooks first, then the launchers; each executable runs
# the hooks and its own launcher
stems = {name: Path(script).stem for name, script in launchers}
hooks = [s for s in a.scripts if s[0] not in stems.values()]
exes = [EXE(pyz, hooks + [s for s in a.scripts if s[0] == stems[name]], [],  # noqa: F821
            exclude_binaries=True, name=name, console=True, strip=False, upx=False)
        for name, _ in launchers]
COLLECT(*exes, a.binaries, a.datas, name="ebd-editor", strip=False, upx=False)  # noqa: F821

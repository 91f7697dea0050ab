"""``ebd-editor [IMAGE|PROJECT]``: start the editor. Given nothing, it offers the unsaved
work of editors that did not close, and opens a bundled sample when none is restored."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from PySide6.QtGui import QSurfaceFormat
from PySide6.QtWidgets import QApplication, QMessageBox

from ebd.editor.files import SAMPLE, one_line
from ebd.editor.settings import parse_backdrop
from ebd.editor.window import MainWindow
from ebd.errors import UserError
from ebd.io.files import atomic_write
from ebd.io.outputs import OutputPlan
from ebd.resources import asset_path


def configure_qt() -> None:
    """Settings to make before the QApplication exists: OpenGL 3.3 core for the canvas,
    no vsync wait, and no idle delay before a requested repaint (Qt waits up to 5 ms on
    X11 to gather input first; a solver frame is what the user waits for)."""
    os.environ.setdefault("QT_QPA_UPDATE_IDLE_TIME", "0")
    fmt = QSurfaceFormat()
    fmt.setVersion(3, 3)
    fmt.setProfile(QSurfaceFormat.CoreProfile)
    fmt.setSwapInterval(0)
    QSurfaceFormat.setDefaultFormat(fmt)


def start_application(name: str = "ebd-editor") -> QApplication:
    """The QApplication (made after :func:`configure_qt`), named ``name`` for its settings
    and recovery files."""
    configure_qt()
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName(name)
    app.setApplicationName(name)
    return app


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ebd-editor", description=__doc__)
    parser.add_argument("path", nargs="?", metavar="IMAGE|PROJECT",
                        help="an image or a *.ebd.json project (default: a bundled sample)")
    parser.add_argument("--screenshot", metavar="PNG",
                        help="save a screenshot of the window once the solver has converged, "
                             "then quit (exit code 1 if it did not converge)")
    parser.add_argument("--backdrop", metavar="COLOUR|checkerboard",
                        help="what transparent pixels are drawn over, kept for the next "
                             "editors (default: as last chosen, at first a checkerboard)")
    args = parser.parse_args(argv)
    try:
        backdrop = None if args.backdrop is None else parse_backdrop(args.backdrop)
    except ValueError as exc:
        parser.exit(2, f"ebd-editor: error: --backdrop: {exc}\n")
    app = start_application()
    window = MainWindow()
    if args.backdrop is not None:
        window.view.set_backdrop(backdrop)
    try:
        return run(app, window, args)
    finally:
        window.worker.stop()  # on every way out: Qt aborts on a QThread destroyed running


def run(app: QApplication, window: MainWindow, args: argparse.Namespace) -> int:
    """Show the window on the work ``args`` name and run the editor; 2 (and one line on
    stderr) when the file named cannot be opened."""
    window.show()
    app.processEvents()
    if window.canvas.gl_error:
        QMessageBox.critical(window, "No OpenGL", f"OpenGL 3.3 is not available: "
                             f"{window.canvas.gl_error}")
    if args.path:
        try:
            window.load_path(args.path)
        except UserError as exc:
            print(f"ebd-editor: {one_line(exc)}", file=sys.stderr)
            window.close()
            return 2
    elif args.screenshot or not window.offer_recovery():
        window.open_path(asset_path(SAMPLE))
    if args.screenshot:
        try:
            plan = screenshot_plan(args, window.doc)
            converged = window.wait_converged(120, background=True)
            image = window.screenshot()
            atomic_write(args.screenshot, lambda tmp: _save_qimage(image, tmp, args.screenshot))
        except UserError as exc:
            print(f"ebd-editor: error: {one_line(exc)}", file=sys.stderr)
            window.close()
            return 2
        plan.remember()
        window.doc.undo_stack.setClean()
        window.close()
        return 0 if converged else 1
    return app.exec()


def screenshot_plan(args: argparse.Namespace, doc) -> OutputPlan:
    """The checked plan of ``--screenshot``: it may replace neither the file opened nor the
    document's image or project, nor a special file (:class:`ebd.io.outputs.OutputPlan`)."""
    plan = OutputPlan()
    plan.read("the file opened", args.path)
    plan.read("the image", doc.image_path)
    plan.read("the project", doc.path)
    plan.write("--screenshot", args.screenshot)
    plan.check()
    return plan


def _save_qimage(image, tmp: Path, path: str) -> None:
    """Encode ``image`` into ``tmp`` in the format of ``path``'s suffix (PNG without one)."""
    fmt = Path(path).suffix.lstrip(".").upper() or "PNG"
    if not image.save(str(tmp), fmt):
        raise OSError(f"Qt cannot write a {fmt} image")


if __name__ == "__main__":
    sys.exit(main())

"""Event-to-frame latency of the real editor (a window on a display or Xvfb); Markdown tables.

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python -m benchmarks.bench_editor

A drag of 100 mouse moves at 60 Hz on a ~5k-vertex mesh, and 100 aspect-slider
steps on a 1024x768 image; then the same on a generated 6000x4000 photograph
(--no-big skips it) at the editor's own defaults for it (the mesh density and
the grid cell of its size on screen), the drag also zoomed in to 100%, where the
canvas draws a level of detail over its screen-size proxy. Latency runs from
posting an event to the end of the first buffer swap showing a solver result at
least as new as it. A second table gives the time to open the photograph (to its
first frame) and its project (to the settled picture).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image
from PySide6.QtCore import QEvent, QEventLoop, QPointF, Qt, QTimer
from PySide6.QtGui import QMouseEvent
from PySide6.QtWidgets import QApplication

from ebd.editor.main import start_application
from ebd.editor.window import MainWindow
from ebd.project.document import Handle, Project, SceneObject
from ebd.project.edits import EditState

ROOT = Path(__file__).resolve().parent.parent
PERIOD = 1 / 60


class Recorder:
    """Times of the buffer swaps and the solver result each one showed."""

    def __init__(self, window: MainWindow):
        self.window = window
        self.swaps: list[tuple[float, int]] = []
        window.canvas.frameSwapped.connect(self._swapped)

    def _swapped(self) -> None:
        self.swaps.append((time.perf_counter(), self.window.canvas.shown_seq))

    def latencies(self, events: list[tuple[float, int]]) -> list[float]:
        out = []
        for t, seq in events:
            shown = [ts for ts, s in self.swaps if s >= seq and ts >= t]
            if shown:
                out.append(min(shown) - t)
        return out


def spin(app, until: float) -> None:
    """Run the event loop until a time."""
    loop = QEventLoop()
    QTimer.singleShot(max(0, int((until - time.perf_counter()) * 1000)), loop.quit)
    loop.exec()


def paced(app, n: int, send) -> list[tuple[float, int]]:
    """Call ``send(k)`` for k = 1..n at 60 Hz from a timer inside the event loop; returns
    when each was sent."""
    loop, sent = QEventLoop(), []
    timer = QTimer()
    timer.setTimerType(Qt.PreciseTimer)
    timer.setInterval(int(PERIOD * 1000))

    def tick():
        k = len(sent) + 1
        if k > n:
            timer.stop()
            loop.quit()
            return
        sent.append((time.perf_counter(), send(k)))
    timer.timeout.connect(tick)
    timer.start()
    loop.exec()
    return sent


def send_move(canvas, p) -> None:
    local = QPointF(*canvas.to_widget(np.asarray(p, float)))
    kind = {"press": QEvent.MouseButtonPress, "move": QEvent.MouseMove,
            "release": QEvent.MouseButtonRelease}
    QApplication.sendEvent(canvas, QMouseEvent(kind["move"], local, local, Qt.NoButton,
                                               Qt.LeftButton, Qt.NoModifier))


def send_button(canvas, p, press: bool) -> None:
    local = QPointF(*canvas.to_widget(np.asarray(p, float)))
    ev = QMouseEvent(QEvent.MouseButtonPress if press else QEvent.MouseButtonRelease, local, local,
                     Qt.LeftButton, Qt.LeftButton if press else Qt.NoButton, Qt.NoModifier)
    QApplication.sendEvent(canvas, ev)


def make_project(folder: Path, max_area: float) -> Path:
    img = Image.open(ROOT / "assets" / "rocket.jpg").convert("RGB").resize((1024, 768))
    img.save(folder / "rocket-1024.png")
    return _ellipse_project(folder / "bench.ebd.json", folder / "rocket-1024.png", (1024, 768),
                            max_area)


def _ellipse_project(path: Path, image: Path, size: tuple[int, int], max_area: float) -> Path:
    """An ellipse around the middle of an image, as the 1024x768 case's, with four handles."""
    sx, sy = size[0] / 1024, size[1] / 768
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    contour = np.stack([sx * (512 + 380 * np.cos(t)), sy * (384 + 300 * np.sin(t))], 1)
    handles = [(sx * x, sy * y) for x, y in ((200, 384), (824, 384), (512, 150), (512, 600))]
    p = Project(image, [SceneObject([tuple(q) for q in contour], [Handle(h, h) for h in handles],
                                    max_area=max_area)])
    p.save(path)
    return path


def make_photo(folder: Path, size: tuple[int, int] = (6000, 4000)) -> Path:
    """A camera-sized JPEG: the rocket enlarged, with sensor-like noise."""
    base = np.asarray(Image.open(ROOT / "assets" / "rocket.jpg").convert("RGB").resize(
        size, Image.BICUBIC), np.float32)
    noise = np.random.default_rng(0).normal(0, 5, base.shape[:2] + (1,)).astype(np.float32)
    path = folder / f"photo-{size[0]}x{size[1]}.jpg"
    Image.fromarray(np.clip(base + noise, 0, 255).astype(np.uint8)).save(path, quality=90)
    return path


def row(name, size, lat, frames, seconds, solve_ms, extra) -> str:
    ms = np.asarray(lat) * 1e3
    return (f"| {name} | {size} | {len(lat)} | {np.median(ms):.1f} | {np.percentile(ms, 95):.1f} | "
            f"{frames / seconds:.0f} | {statistics.median(solve_ms):.1f} | {extra} |")


class Bench:
    """The window, its recorder and the rows measured so far."""

    def __init__(self, app, w: MainWindow, events: int):
        self.app, self.w, self.c, self.n = app, w, w.canvas, events
        self.rec = Recorder(w)
        self.solve_ms: list[float] = []
        w.worker.signals.frame.connect(lambda f: self.solve_ms.append(f.solve_ms))
        self.rows: list[str] = []

    def measure(self, name: str, mesh: str, send) -> None:
        """``send(k)`` for k = 1..n at 60 Hz, then a row for the latencies."""
        w, app = self.w, self.app
        dropped0, solved0 = w.worker.dropped, w.worker.solved
        self.rec.swaps.clear()
        self.solve_ms.clear()
        t_begin = time.perf_counter()
        events = paced(app, self.n, send)
        spin(app, time.perf_counter() + 0.2)
        seconds = time.perf_counter() - t_begin
        lat = self.rec.latencies(events)
        self.rows.append(row(name, mesh, lat, len(self.rec.swaps), seconds, self.solve_ms,
                             f"{w.worker.dropped - dropped0} requests dropped, "
                             f"{w.worker.solved - solved0} solves"))

    def drag(self, name: str, mesh: str, step=(1.5, -1.0)) -> None:
        """Drag the second handle by ``step`` scene pixels per event, then let it settle
        (once the display's inpainted background, made in a worker thread, is there)."""
        w, c = self.w, self.c
        if not _wait(self.app, lambda: c.vacated is not None, 20):
            raise SystemExit("no inpainted background")
        spin(self.app, time.perf_counter() + 0.3)  # and drawn ahead, while the view rests
        start = np.array(w.doc.state.targets[1])
        send_button(c, start, True)

        def move(k):
            send_move(c, start + np.multiply(step, k))
            return w.posted_seq
        self.measure(name, mesh, move)
        send_button(c, start + np.multiply(step, self.n), False)
        w.wait_converged(60)

    def slide(self, name: str, mesh: str) -> None:
        w = self.w

        def slide(k):
            w.resize_panel.params["aspect"] = 0.8 * k / self.n
            return w.posted_seq
        self.measure(name, mesh, slide)
        w.wait_converged(60)


def first_frame(app, w: MainWindow, path: Path) -> float:
    """Seconds from opening ``path`` to the end of the first buffer swap after it."""
    swaps: list[float] = []

    def swapped() -> None:
        swaps.append(time.perf_counter())
    w.canvas.frameSwapped.connect(swapped)
    t0 = time.perf_counter()
    w.open_path(path)
    opened = time.perf_counter()
    while not (swaps and swaps[-1] > opened):
        app.processEvents()
    w.canvas.frameSwapped.disconnect(swapped)
    return swaps[-1] - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--events", type=int, default=100)
    parser.add_argument("--max-area", type=float, default=62.0)
    parser.add_argument("--no-big", action="store_true", help="skip the 6000x4000 photograph")
    args = parser.parse_args()
    app = start_application("ebd-editor-bench")
    w = MainWindow()
    w.resize(1280, 800)
    w.show()
    spin(app, time.perf_counter() + 0.3)
    b = Bench(app, w, args.events)
    c = w.canvas
    canvas = f"canvas {c.width()}x{c.height()}"
    opened = []
    with tempfile.TemporaryDirectory() as tmp:
        w.open_path(make_project(Path(tmp), args.max_area))
        if not w.wait_converged(60):
            raise SystemExit("no converged start")
        b.drag("drag a handle", f"{len(w.mesh.rest)} vertices, {canvas}")
        w.doc.undo_stack.setClean()
        img = Image.open(ROOT / "assets" / "coffee.jpg").convert("RGB").resize((1024, 768))
        img.save(Path(tmp) / "coffee-1024.png")
        w.open_path(Path(tmp) / "coffee-1024.png")
        w.set_mode("resize")
        # the earlier rounds' grid (the default follows the view)
        w.resize_panel.params["cell"] = 16
        if not w.wait_converged(60):
            raise SystemExit("no converged start")
        b.slide("aspect slider", f"1024x768, {len(w.mesh.rest)} grid vertices")
        w.doc.undo_stack.setClean()
        if not args.no_big:
            photo = make_photo(Path(tmp))
            w.set_mode("deform")  # a new image keeps the mode: no resize precompute first
            seconds = first_frame(app, w, photo)
            size = w.doc.size
            proxy = f"proxy {c.proxy.shape[1]}x{c.proxy.shape[0]}"
            opened.append(f"| open the photograph | {size[0]}x{size[1]} JPEG, {proxy} | "
                          f"{seconds:.2f} |")
            default = EditState.for_image(size, c.display_scale(size))
            project = _ellipse_project(Path(tmp) / "photo.ebd.json", photo, size,
                                       default.max_area)
            t0 = time.perf_counter()
            w.open_path(project)
            if not w.wait_converged(120):
                raise SystemExit("no converged start")
            times = w.mesh.prepared.times
            opened.append(f"| open its project, to the settled picture | {len(w.mesh.rest)} "
                          f"vertices (max_area {default.max_area:g} px\u00b2): saliency "
                          f"{times['saliency']:.2f} s, precompute {times['precompute']:.2f} s | "
                          f"{time.perf_counter() - t0:.2f} |")
            mesh = f"{len(w.mesh.rest)} vertices on {size[0]}x{size[1]}, {proxy}"
            b.drag("drag on the photograph", mesh, (1.5 / c.zoom, -1.0 / c.zoom))
            w.doc.undo_stack.setClean()
            # zoomed in to 100% about the dragged handle: the level of detail is drawn
            handle = np.array(w.doc.state.targets[1])
            c.zoom_by(1.0 / (c.zoom * c.devicePixelRatio()), QPointF(*c.to_widget(handle)))
            if not _wait(app, lambda: c.detail is not None, 10):
                raise SystemExit("no level of detail")
            spin(app, time.perf_counter() + 0.3)
            part = c.detail.rect
            b.drag("drag on the photograph at 100%", f"{mesh}, detail {part[2] - part[0]}x"
                   f"{part[3] - part[1]}", (1.5, -1.0))
            w.doc.undo_stack.setClean()
            w.open_path(photo)
            w.set_mode("resize")
            if not w.wait_converged(120):
                raise SystemExit("no converged start")
            b.slide("aspect slider on the photograph", f"{size[0]}x{size[1]}, cell "
                    f"{w.doc.state.cell:g} px, {len(w.mesh.rest)} grid vertices")
            w.doc.undo_stack.setClean()
    w.close()
    print("| job | mesh | events | latency median ms | latency p95 ms | frames per second | "
          "solve per frame ms | notes |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(b.rows))
    if opened:
        print("\n| job | image | seconds |\n|---|---|---|")
        print("\n".join(opened))
    return 0


def _wait(app, condition, timeout_s: float) -> bool:
    until = time.perf_counter() + timeout_s
    while time.perf_counter() < until:
        if condition():
            return True
        spin(app, time.perf_counter() + 0.02)
    return False


if __name__ == "__main__":
    sys.exit(main())

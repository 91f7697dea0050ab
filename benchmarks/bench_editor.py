"""Event-to-frame latency of the real editor (a window on a display or Xvfb); Markdown table.

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_editor.py

A drag of 100 mouse moves at 60 Hz on a ~5k-vertex mesh, and 100 aspect-slider
steps on a 1024x768 image. Latency runs from posting an event to the end of
the first buffer swap showing a solver result at least as new as it.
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
from ebd.project import Handle, Project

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
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    contour = np.stack([512 + 380 * np.cos(t), 384 + 300 * np.sin(t)], 1)
    handles = [(200, 384), (824, 384), (512, 150), (512, 600)]
    p = Project(folder / "rocket-1024.png", [tuple(q) for q in contour],
                [Handle(h, h) for h in handles], max_area=max_area)
    p.save(folder / "bench.ebd.json")
    return folder / "bench.ebd.json"


def row(name, size, lat, frames, seconds, solve_ms, extra) -> str:
    ms = np.asarray(lat) * 1e3
    return (f"| {name} | {size} | {len(lat)} | {np.median(ms):.1f} | {np.percentile(ms, 95):.1f} | "
            f"{frames / seconds:.0f} | {statistics.median(solve_ms):.1f} | {extra} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--events", type=int, default=100)
    parser.add_argument("--max-area", type=float, default=62.0)
    args = parser.parse_args()
    app = start_application("ebd-editor-bench")
    w = MainWindow()
    w.resize(1280, 800)
    w.show()
    spin(app, time.perf_counter() + 0.3)
    rec = Recorder(w)
    solve_ms = []
    w.worker.signals.frame.connect(lambda f: solve_ms.append(f.solve_ms))
    c = w.canvas
    print("| job | mesh | events | latency median ms | latency p95 ms | frames per second | "
          "solve per frame ms | notes |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        w.open_path(make_project(Path(tmp), args.max_area))
        if not w.wait_converged(60):
            raise SystemExit("no converged start")
        n_vertices = len(w.mesh.rest)
        start = np.array(w.doc.state.targets[1])
        send_button(c, start, True)
        dropped0, solved0 = w.worker.dropped, w.worker.solved
        rec.swaps.clear()
        solve_ms.clear()
        t_begin = time.perf_counter()

        def move(k):
            send_move(c, start + [1.5 * k, -1.0 * k])
            return w.posted_seq
        events = paced(app, args.events, move)
        spin(app, time.perf_counter() + 0.2)
        seconds = time.perf_counter() - t_begin
        send_button(c, start + [1.5 * args.events, -1.0 * args.events], False)
        lat = rec.latencies(events)
        print(row("drag a handle", f"{n_vertices} vertices, canvas {c.width()}x{c.height()}", lat,
                  len(rec.swaps), seconds, solve_ms, f"{w.worker.dropped - dropped0} requests dropped, "
                  f"{w.worker.solved - solved0} solves"))
        w.wait_converged(30)
        w.doc.undo_stack.setClean()
    img = Image.open(ROOT / "assets" / "coffee.jpg").convert("RGB").resize((1024, 768))
    with tempfile.TemporaryDirectory() as tmp:
        img.save(Path(tmp) / "coffee-1024.png")
        w.open_path(Path(tmp) / "coffee-1024.png")
        w.set_mode("resize")
        if not w.wait_converged(60):
            raise SystemExit("no converged start")
        n_vertices = len(w.mesh.rest)
        dropped0, solved0 = w.worker.dropped, w.worker.solved
        rec.swaps.clear()
        solve_ms.clear()
        t_begin = time.perf_counter()

        def slide(k):
            w.resize_panel.params["aspect"] = 0.8 * k / args.events
            return w.posted_seq
        events = paced(app, args.events, slide)
        spin(app, time.perf_counter() + 0.2)
        seconds = time.perf_counter() - t_begin
        lat = rec.latencies(events)
        print(row("aspect slider", f"1024x768, {n_vertices} grid vertices", lat, len(rec.swaps),
                  seconds, solve_ms, f"{w.worker.dropped - dropped0} requests dropped, "
                  f"{w.worker.solved - solved0} solves"))
        w.doc.undo_stack.setClean()
    w.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

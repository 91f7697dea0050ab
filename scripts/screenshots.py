"""Screenshots of the editor in both modes, the protection figure and a cut-out's traced
mesh, for the README (run on a display or Xvfb).

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python -m scripts.screenshots docs
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

from ebd.editor.main import start_application
from ebd.editor.window import MainWindow

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs")
    out.mkdir(parents=True, exist_ok=True)
    app = start_application("ebd-editor-screenshots")
    w = MainWindow()
    w.resize(1280, 760)
    w.show()
    app.processEvents()

    w.open_path(ROOT / "assets" / "rocket-sway.ebd.json")
    w.wire_action.trigger()
    w.timeline.onion.setChecked(True)
    w.timeline.set_frame(18)
    w.tools["handles"].selected = {len(w.doc.state.targets) - 1}
    if not w.wait_converged(60, background=True):
        raise SystemExit("the deformation did not converge")
    deadline = time.perf_counter() + 30
    while len(w.canvas.onion) < 2 and time.perf_counter() < deadline:
        app.processEvents()
        time.sleep(0.01)
    print("onion skin outlines:", len(w.canvas.onion))
    app.processEvents()
    w.screenshot().save(str(out / "editor-deform.jpg"), quality=88)

    w.wire_action.trigger()
    w.open_path(ROOT / "assets" / "coffee.jpg")
    w.set_mode("resize")
    w.saliency_action.trigger()
    w.resize_panel.params["width"] = 960
    if not w.wait_converged(60, background=True):
        raise SystemExit("the resize did not converge")
    w.canvas.fit()
    app.processEvents()
    w.screenshot().save(str(out / "editor-resize.jpg"), quality=88)

    w.saliency_action.trigger()
    w.open_path(ROOT / "assets" / "astronaut.jpg")
    w.set_mode("resize")
    w.resize_panel.params["width"] = 768
    w.protect_actions["faces"].trigger()
    w.set_tool("brush")
    if not w.wait_converged(60, background=True):
        raise SystemExit("the protected resize did not converge")
    w.canvas.fit()
    app.processEvents()
    w.screenshot().save(str(out / "editor-protect.jpg"), quality=88)
    w.doc.undo_stack.setClean()
    w.set_mode("deform")
    w.open_path(ROOT / "assets" / "rocket-cutout.png")
    w.object_from_alpha()  # traced in a worker thread
    deadline = time.perf_counter() + 30
    while w.mesh is None and time.perf_counter() < deadline:
        app.processEvents()
        time.sleep(0.01)
    if w.mesh is None:
        raise SystemExit("the cut-out's object was not meshed")
    w.wire_action.trigger()
    w.saliency_action.trigger()  # off again: the mesh alone
    w.resize(900, 700)
    w.canvas.fit()
    app.processEvents()
    time.sleep(0.2)
    app.processEvents()
    w.screenshot().save(str(out / "editor-cutout.jpg"), quality=85)
    w.doc.undo_stack.setClean()
    w.close()
    protection_figure(out / "resize-faces.jpg")
    print(f"wrote {out / 'editor-deform.jpg'}, {out / 'editor-resize.jpg'}, "
          f"{out / 'editor-protect.jpg'}, {out / 'resize-faces.jpg'} and "
          f"{out / 'editor-cutout.jpg'}")
    return 0


def protection_figure(path: Path, height: int = 256) -> None:
    """The astronaut widened 1.5x: uniform scaling (amount 0), ebd, ebd with amount 0.5,
    and ebd with her face protected, side by side."""
    from ebd.io.files import load_image
    from ebd.jobs.resizing import render_resize, solve_resize
    from ebd.model.problems import ResizeProblem
    from ebd.model.protection import face_mask

    image, _ = load_image(ROOT / "assets" / "astronaut.jpg")
    h, w = image.shape[:2]
    faces, _ = face_mask(image)
    panels = []
    for problem in (ResizeProblem(image, amount=0.0), ResizeProblem(image),
                    ResizeProblem(image, amount=0.5), ResizeProblem(image, faces)):
        picture = render_resize(solve_resize(problem, (round(1.5 * w), h)))
        small = Image.fromarray(picture[..., :3]).resize(
            (round(1.5 * w * height / h), height), Image.LANCZOS)
        panels.append(np.asarray(small))
    gap = np.full((height, 6, 3), 255, np.uint8)
    row = np.concatenate([part for panel in panels for part in (panel, gap)][:-1], axis=1)
    Image.fromarray(row).save(path, quality=85)


if __name__ == "__main__":
    sys.exit(main())

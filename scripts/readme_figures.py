"""The docs' before-and-after pictures, each made by the command line (``ebd deform``,
run as a child process; the commands are printed as they run):

* ``cactus-drag.jpg``: a generated cartoon cactus (the shape of
  benchmarks/bench_gestures.py's ``cactus_drag``) held at its foot, its head dragged
  360 px down to the left;
* ``rocket-pin-90.jpg``: assets/rocket-bend.ebd.json as saved, and with a 90-degree
  ``angle`` on its last handle (the nose);
* ``cutout-canvas.jpg``: assets/rocket-cutout.png, its nose bent 240 px to the right
  past the image's edge, on ``--canvas image`` and ``--canvas fit``;
* ``astronaut-moved.jpg``: assets/astronaut.jpg (the only photograph of a person among
  the samples), the astronaut outlined roughly by hand and moved 110 px right over the
  original, the area she left filled by the default fill (GrabCut, given a rectangle
  or a lasso around her, finds her suit without her head).

    .venv/bin/python -m scripts.readme_figures [OUT_FOLDER (default: docs)] [--method M]

``--method`` (default ``ebd``) picks the deformation method of the cactus and the pinned
rotation; each picture's caption says how many triangles it flipped.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from ebd import defaults
from ebd.jobs import compare

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "assets"
#: benchmarks/bench_gestures.py's cactus, moved SHIFT px right onto a 600x500 picture
SHIFT = 200
CACTUS = [(180, 460), (180, 300), (100, 300), (100, 160), (140, 160), (140, 260), (180, 260),
          (180, 80), (200, 60), (240, 60), (260, 80), (260, 200), (300, 200), (300, 120),
          (340, 120), (340, 240), (260, 240), (260, 460)]
#: the astronaut outlined roughly by hand, a few px outside her hair and suit (the
#: helmet in front of her left out), the points held and moved (her face, the neck
#: ring, the suit), and how far she moves
ASTRONAUT_OUTLINE = [
    (200, 18), (250, 15), (285, 35), (300, 70), (298, 120), (285, 150), (300, 175),
    (306, 215), (330, 240), (350, 262), (360, 300), (364, 345), (330, 350), (300, 362),
    (282, 400), (274, 440), (268, 511), (20, 511), (22, 450), (18, 380), (25, 300),
    (45, 250), (80, 225), (112, 208), (118, 185), (135, 160), (165, 148), (158, 120),
    (152, 80), (160, 45)]
ASTRONAUT_HANDLES = [(225.0, 110.0), (210.0, 230.0), (100.0, 400.0), (200.0, 440.0)]
ASTRONAUT_MOVE = 110
#: the part of the rocket photograph shown (x0, y0, x1, y1)
ROCKET_CROP = (180, 60, 540, 427)
#: a checkerboard's squares (px) and greys, as the editor's canvas draws transparency
SQUARE, LIGHT, DARK = 12, 204, 153
#: the height of each picture in a figure, and the JPEG quality
CELL_HEIGHT, QUALITY = 260, 80


def run_deform(project: Path, out: Path, *options: str) -> int:
    """``ebd deform PROJECT -o OUT OPTIONS...`` in a child process; the flipped triangles
    it reports."""
    command = [sys.executable, "-m", "ebd", "deform", str(project), "-o", str(out),
               "--allow-outside", *options]
    print("$ ebd deform", " ".join(command[4:]), flush=True)
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(done.stderr.strip())
    print(done.stdout.strip() + ("\n" + done.stderr.strip() if done.stderr.strip() else ""))
    found = re.search(r"(\d+) flipped triangles", done.stdout)
    return int(found.group(1)) if found else 0


def write_project(folder: Path, name: str, doc: dict) -> Path:
    path = folder / name
    path.write_text(json.dumps(doc, indent=1))
    return path


def rgba(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGBA"))


def on_checkerboard(picture: np.ndarray) -> np.ndarray:
    """An RGBA picture over the editor's checkerboard, RGB."""
    h, w = picture.shape[:2]
    y, x = np.mgrid[0:h, 0:w]
    board = np.where(((x // SQUARE + y // SQUARE) % 2 == 0), LIGHT, DARK)[..., None]
    alpha = picture[..., 3:4] / 255.0
    return (picture[..., :3] * alpha + board * (1 - alpha)).round().astype(np.uint8)


def flips(count: int) -> str:
    return f"{count} flipped triangle{'s' if count != 1 else ''}"


def cactus_image() -> Image.Image:
    """A cartoon cactus on sand under a sky, 600x500: ribs and spines give it detail."""
    w, h = 600, 500
    sky = np.linspace([150, 200, 245], [215, 235, 250], 460)[:, None, :].repeat(w, axis=1)
    sand = np.full((h - 460, w, 3), (222, 196, 140), float)
    picture = Image.fromarray(np.concatenate([sky, sand]).astype(np.uint8))
    outline = [(x + SHIFT, y) for x, y in CACTUS]
    mask = Image.new("L", (w, h))
    ImageDraw.Draw(mask).polygon(outline, fill=255)
    body = Image.new("RGB", (w, h), (70, 150, 70))
    draw = ImageDraw.Draw(body)
    for x in range(0, w, 14):  # ribs
        draw.line([(x, 0), (x, h)], fill=(40, 105, 45), width=3)
    for y in range(30, h, 22):  # spines, offset row by row
        for x in range(7 + (y // 22 % 2) * 7, w, 14):
            draw.line([(x - 3, y - 3), (x + 3, y + 3)], fill=(245, 240, 200), width=2)
    picture.paste(body, (0, 0), mask)
    ImageDraw.Draw(picture).line(outline + outline[:1], fill=(25, 70, 30), width=3)
    return picture


def cactus_figure(folder: Path, method: str) -> Image.Image:
    cactus_image().save(folder / "cactus.png")
    foot, head = (220 + SHIFT, 450), (220 + SHIFT, 75)
    project = write_project(folder, "cactus.ebd.json", {
        "image": "cactus.png", "contour": [[x + SHIFT, y] for x, y in CACTUS],
        "mesh": {"max_area": 40},
        "handles": [{"rest": foot, "target": foot},
                    {"rest": head, "target": [head[0] - 330, head[1] + 145]}]})
    out = folder / "cactus-dragged.png"
    flipped = run_deform(project, out, "--background", "original", "--method", method)
    return compare.figure([("cactus", [
        ("before", np.asarray(cactus_image()), "held at its foot"),
        (f"after: {method}", rgba(out), f"head dragged 360 px; {flips(flipped)}")])],
        CELL_HEIGHT)


def rocket_figure(folder: Path, method: str) -> Image.Image:
    doc = json.loads((ASSETS / "rocket-bend.ebd.json").read_text())
    doc["image"] = str(ASSETS / "rocket.jpg")
    saved = write_project(folder, "rocket-bend.ebd.json", doc)
    doc["handles"][-1]["angle"] = 90
    pinned = write_project(folder, "rocket-pin-90.ebd.json", doc)
    x0, y0, x1, y1 = ROCKET_CROP
    out = folder / "bend.png"
    flipped = run_deform(saved, out, "--background", "original", "--method", method)
    cells = [("as saved", rgba(out)[y0:y1, x0:x1], f"{method}: {flips(flipped)}")]
    out = folder / "pin.png"
    flipped = run_deform(pinned, out, "--background", "original", "--method", method)
    cells.append(("nose pinned at 90 degrees", rgba(out)[y0:y1, x0:x1],
                  f"{method}: {flips(flipped)}"))
    photo = rgba(ASSETS / "rocket.jpg")[y0:y1, x0:x1]
    return compare.figure([("rocket-bend", [("the photograph", photo, "")] + cells)],
                          CELL_HEIGHT)


def cutout_figure(folder: Path) -> Image.Image:
    fins = [[40, 295], [64, 295]]
    project = write_project(folder, "cutout.ebd.json", {
        "image": str(ASSETS / "rocket-cutout.png"), "contour": "alpha",
        "mesh": {"max_area": 30},
        "handles": [{"rest": p, "target": p} for p in fins]
        + [{"rest": [52, 70], "target": [292, 160]}]})
    cells = [("cut-out", on_checkerboard(rgba(ASSETS / "rocket-cutout.png")), "110x320")]
    for canvas, what in (("image", "cut off"), ("fit", "whole")):
        out = folder / f"cutout-{canvas}.png"
        run_deform(project, out, "--canvas", canvas)
        picture = rgba(out)
        cells.append((canvas, on_checkerboard(picture),
                      f"{picture.shape[1]}x{picture.shape[0]}, {what}"))
    # the narrow columns take a taller cell, so that their labels do not meet
    return compare.figure([("--canvas", cells)], round(CELL_HEIGHT * 1.2))


def astronaut_figure(folder: Path) -> Image.Image:
    photo = rgba(ASSETS / "astronaut.jpg")
    project = write_project(folder, "astronaut.ebd.json", {
        "image": str(ASSETS / "astronaut.jpg"), "contour": ASTRONAUT_OUTLINE,
        "mesh": {"max_area": 80},
        "handles": [{"rest": list(p), "target": [p[0] + ASTRONAUT_MOVE, p[1]]}
                    for p in ASTRONAUT_HANDLES]})
    out = folder / "astronaut-moved.png"
    run_deform(project, out, "--background", "original")
    return compare.figure([("astronaut", [
        ("the photograph", photo, "outlined roughly by hand"),
        (f"moved {ASTRONAUT_MOVE} px right", rgba(out), f"fill: {defaults.FILL}")])],
        CELL_HEIGHT)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", default=str(ROOT / "docs"))
    parser.add_argument("--method", default=defaults.DEFORM_METHOD)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="ebd-figures-") as tmp:
        folder = Path(tmp)
        figures = {"cactus-drag.jpg": cactus_figure(folder, args.method),
                   "rocket-pin-90.jpg": rocket_figure(folder, args.method),
                   "cutout-canvas.jpg": cutout_figure(folder),
                   "astronaut-moved.jpg": astronaut_figure(folder)}
    for name, picture in figures.items():
        picture.save(out / name, quality=QUALITY)
        print(out / name, f"{(out / name).stat().st_size / 1000:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main())

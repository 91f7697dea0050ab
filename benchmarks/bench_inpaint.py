"""The fills of a vacated area (ebd.model.FILLS) against each other: time, and quality
where the truth is known.

Quality: a hole of a known shape is cut where the photograph's own pixels are known
(wood of the coffee table, the rocket's outline moved onto the left tower), filled, and
compared with the truth: the mean absolute error (grey levels, over the hole) and the
smear, the mean squared gradient (Sobel, of the grey image) inside the hole over the
truth's there (1: as much detail as the truth; a smear is near 0; well over 1, a
structure pasted where none was), and the seam, the mean gradient across the filled
area's border over the image's own in a ring 4-16 px outside it (1: no seam). A smooth
fill has the lower error where texture cannot be predicted, so all three are given.

Vacated areas (the rocket of assets/rocket-bend.ebd.json, the coffee cup of
assets/coffee.jpg outlined, and a rough box over it): the median time of ``--repeats``
fills, the detail where the truth is unknown, the gradient energy inside the fill over
that of a ring of the image around it, and the seam. Every fill fills the area
ebd.model.fill_mask gives (the outline grown by its margin).
``--best`` adds xphoto's FSR "best" quality, which is not offered (tens of seconds).

    .venv/bin/python -m benchmarks.bench_inpaint [--repeats N] [--best]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from benchmarks.timing import median_time
from ebd.model.fill import FILLS, fill_mask, inpaint_vacated
from ebd.model.outline import Outline

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "assets"
#: a rough box over the coffee cup and its saucer's middle (assets/coffee.jpg, 600x400;
#: the cup's rim is left out), and the cup with its handle and spoon outlined
CUP_BOX = np.array([(180, 80), (420, 80), (470, 180), (430, 330), (200, 330), (150, 200)],
                   float)
CUP = np.array([(165, 50), (200, 18), (300, 10), (392, 22), (428, 70), (414, 120), (412, 220),
                (414, 300), (385, 338), (330, 334), (315, 305), (270, 302), (248, 314),
                (203, 314), (188, 284), (188, 244), (170, 180), (163, 110)], float)


def rgba(name: str) -> np.ndarray:
    return np.asarray(Image.open(ASSETS / name).convert("RGBA"))


def ellipse(cx: float, cy: float, ax: float, ay: float) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    return np.stack([cx + ax * np.cos(t), cy + ay * np.sin(t)], axis=1)


def rocket_contour() -> np.ndarray:
    doc = json.loads((ASSETS / "rocket-bend.ebd.json").read_text())
    return np.array(doc["contour"], float)


def fsr_best(image: np.ndarray, contour: np.ndarray) -> np.ndarray:
    """xphoto's FSR at its best quality on the whole image (measured, not offered)."""
    h, w = image.shape[:2]
    mask = fill_mask([Outline(contour)], (w, h)).astype(np.uint8) * 255
    bgr = np.ascontiguousarray(image[..., 2::-1])
    out = np.zeros_like(bgr)
    cv2.xphoto.inpaint(bgr, cv2.bitwise_not(mask), out, cv2.xphoto.INPAINT_FSR_BEST)
    filled = image.copy()
    filled[..., :3] = out[..., ::-1]
    return filled


def grey_energy(im: np.ndarray) -> np.ndarray:
    """The squared gradient (Sobel) of an image's grey levels, per pixel."""
    grey = cv2.cvtColor(np.ascontiguousarray(im[..., :3]), cv2.COLOR_RGB2GRAY).astype(np.float32)
    return cv2.Sobel(grey, cv2.CV_32F, 1, 0) ** 2 + cv2.Sobel(grey, cv2.CV_32F, 0, 1) ** 2


def ring_detail(filled: np.ndarray, contour: np.ndarray, width: int = 16) -> float:
    """The gradient energy inside a fill over that of a ``width`` px ring of the image
    around it (the smear measure where the truth is unknown)."""
    h, w = filled.shape[:2]
    hole = fill_mask([Outline(contour)], (w, h)).astype(np.uint8)
    inner = cv2.erode(hole, np.ones((5, 5), np.uint8)) > 0
    grown = cv2.dilate(hole, np.ones((2 * width + 5,) * 2, np.uint8)) > 0
    ring = grown & (cv2.dilate(hole, np.ones((5, 5), np.uint8)) == 0)
    energy = grey_energy(filled)
    return float(energy[inner].mean() / energy[ring].mean())


def seam(filled: np.ndarray, contour: np.ndarray) -> float:
    """The mean gradient (Sobel, grey) across the filled area's border over the image's
    own in a ring 4-16 px outside it (1: the fill continues the image; a seam is more)."""
    h, w = filled.shape[:2]
    hole = fill_mask([Outline(contour)], (w, h)).astype(np.uint8)
    grey = cv2.cvtColor(np.ascontiguousarray(filled[..., :3]), cv2.COLOR_RGB2GRAY)
    grey = grey.astype(np.float32)
    grad = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    border = (cv2.dilate(hole, np.ones((3, 3))) > 0) & (cv2.erode(hole, np.ones((3, 3))) == 0)
    ring = (cv2.dilate(hole, np.ones((33, 33))) > 0) & ~(cv2.dilate(hole, np.ones((9, 9))) > 0)
    return float(grad[border].mean() / grad[ring].mean())


def figures(truth: np.ndarray, filled: np.ndarray, contour: np.ndarray) -> tuple[float, float]:
    """(mean absolute error over the filled area, gradient energy over the truth's)."""
    h, w = truth.shape[:2]
    hole = fill_mask([Outline(contour)], (w, h))
    inner = cv2.erode(hole.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0

    def energy(im: np.ndarray) -> float:
        return float(grey_energy(im)[inner].mean())
    error = float(np.abs(filled[hole][:, :3].astype(float) - truth[hole][:, :3]).mean())
    return error, energy(filled) / energy(truth)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--best", action="store_true", help="also FSR's best quality (slow)")
    args = parser.parse_args(argv)
    coffee, rocket = rgba("coffee.jpg"), rgba("rocket.jpg")
    fills = {name: (lambda im, c, f=name: inpaint_vacated(im, [Outline(c)], f)) for name in FILLS}
    if args.best:
        fills["fsr-best"] = fsr_best
    holes = [("coffee: wood by the saucer", coffee, ellipse(530, 300, 55, 70)),
             ("coffee: wood at the top", coffee, ellipse(480, 40, 90, 35)),
             ("rocket outline on the left tower", rocket, rocket_contour() - (125, 0))]
    print("Quality where the truth is known: mean absolute error (grey levels) / detail "
          "(gradient energy over the truth's; 1 is the truth's, 0 a smear) / seam\n")
    print("| hole | pixels | " + " | ".join(fills) + " |")
    print("|---|---|" + "---|" * len(fills))
    for label, image, contour in holes:
        h, w = image.shape[:2]
        cells = []
        for fill in fills.values():
            filled = fill(image, contour)
            error, detail = figures(image, filled, contour)
            cells.append(f"{error:.1f} / {detail:.2f} / {seam(filled, contour):.2f}")
        print(f"| {label} | {int(fill_mask([Outline(contour)], (w, h)).sum()):,} | "
              + " | ".join(cells) + " |")
    print(f"\nVacated areas: time (ms, median of {args.repeats}) / detail (gradient energy "
          "inside the fill over a 16 px ring around it) / seam\n")
    print("| vacated area | pixels | " + " | ".join(fills) + " |")
    print("|---|---|" + "---|" * len(fills))
    for label, image, contour in (("rocket (rocket-bend)", rocket, rocket_contour()),
                                  ("coffee cup", coffee, CUP),
                                  ("a rough box over the cup", coffee, CUP_BOX)):
        h, w = image.shape[:2]
        cells = []
        for name, fill in fills.items():
            ms, filled = median_time(lambda f=fill: f(image, contour),
                                     1 if name == "fsr-best" else args.repeats)
            cells.append(f"{ms:.0f} / {ring_detail(filled, contour):.2f} / "
                         f"{seam(filled, contour):.2f}")
        print(f"| {label} | {int(fill_mask([Outline(contour)], (w, h)).sum()):,} | "
              + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The README's figure of the fills of a vacated area: the coffee cup (outlined with its
handle and spoon) moved far to the left and the bent rocket
(assets/rocket-bend.ebd.json), over the original with the area the object left filled by
each fill (``ebd deform --background original --fill``), and a hole cut in the table's
wood, where the truth is known.

    .venv/bin/python -m scripts.fill_figure [docs/fill-telea-shiftmap-fsr.jpg]
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ebd.jobs import compare, deforming
from ebd.model.fill import FILLS, fill_mask, inpaint_vacated
from ebd.model.outline import Outline
from ebd.project.document import Handle, Project, SceneObject, load_project

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "assets"
#: the cup with its handle and spoon on assets/coffee.jpg, three handles, moved 140 px left
CUP = [(165, 50), (200, 18), (300, 10), (392, 22), (428, 70), (414, 120), (412, 220),
       (414, 300), (385, 338), (330, 334), (315, 305), (270, 302), (248, 314), (203, 314),
       (188, 284), (188, 244), (170, 180), (163, 110)]
CUP_HANDLES = [(230.0, 150.0), (400.0, 150.0), (310.0, 290.0)]
MOVE = np.array([-140.0, 0.0])
#: a hole cut in the wood by the saucer (an ellipse: centre, radii)
HOLE = ((530.0, 300.0), (55.0, 70.0))
#: the part of each picture shown (x0, y0, x1, y1)
CROPS = {"cup moved": (0, 0, 600, 370), "rocket-bend": (200, 100, 460, 427),
         "hole in the wood": (400, 180, 600, 400)}


def projects() -> dict[str, Project]:
    cup = Project(ASSETS / "coffee.jpg", [SceneObject(
        CUP, [Handle(r, tuple(np.add(r, MOVE))) for r in CUP_HANDLES], max_area=60.0)])
    return {"cup moved": cup,
            "rocket-bend": load_project(ASSETS / "rocket-bend.ebd.json")}


def wood_hole() -> list:
    """Each fill of the hole, and the truth with the hole outlined."""
    from PIL import Image

    image = np.asarray(Image.open(ASSETS / "coffee.jpg").convert("RGBA"))
    (cx, cy), (ax, ay) = HOLE
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    hole = Outline(np.stack([cx + ax * np.cos(t), cy + ay * np.sin(t)], axis=1))
    x0, y0, x1, y1 = CROPS["hole in the wood"]
    truth = Image.fromarray(image[..., :3])
    mask = fill_mask([hole], truth.size)
    inner = np.pad(mask, 1)
    edge = mask & ~(inner[:-2, 1:-1] & inner[2:, 1:-1] & inner[1:-1, :-2] & inner[1:-1, 2:])
    shown = np.asarray(truth).copy()
    shown[edge] = (255, 255, 0)
    cells = [(fill, inpaint_vacated(image, [hole], fill)[y0:y1, x0:x1, :3], "")
             for fill in ("telea", "shiftmap", "fsr")]
    return cells + [("truth", shown[y0:y1, x0:x1], "the hole's outline")]


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "fill-telea-shiftmap-fsr.jpg"
    rows = [("hole in the wood", wood_hole())]  # first: the columns take its labels
    for name, project in projects().items():
        cells = []
        for fill in ("telea", "shiftmap", "fsr"):
            assert fill in FILLS
            job = deforming.solve_project(project, fill=fill)
            picture = deforming.render_deformation(job, "original")
            x0, y0, x1, y1 = CROPS[name]
            cells.append((fill, picture[y0:y1, x0:x1], f"fill {job.times['background']:.2f} s"))
        rows.append((name, cells))
    compare.figure(rows, cell_height=200).save(out, quality=80)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

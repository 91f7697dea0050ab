"""Make assets/rocket-cutout.png, a small cut-out with alpha for the tests and the README:
the rocket of assets/rocket.jpg cut out by GrabCut (ebd.outline.grabcut_outline, from a
rough rectangle), its edge feathered (a Gaussian blur of the mask, sigma 1 px).

    .venv/bin/python -m scripts.make_cutout
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from ebd.io.files import load_image
from ebd.model.outline import grabcut_outline, region_mask

ROOT = Path(__file__).resolve().parent.parent
#: The rough rectangle around the rocket, and the part of the photograph kept.
RECT = (296, 120, 354, 410)
CROP = (270, 100, 380, 420)


def main() -> None:
    image, _ = load_image(ROOT / "assets" / "rocket.jpg")
    outline = grabcut_outline(image, RECT)
    mask = region_mask(outline.contour, outline.holes, image.shape[1::-1])
    alpha = cv2.GaussianBlur(mask.astype(np.float32) * 255, (0, 0), 1.0)
    x0, y0, x1, y1 = CROP
    rgba = image[y0:y1, x0:x1].copy()
    rgba[..., 3] = np.rint(alpha[y0:y1, x0:x1]).astype(np.uint8)
    rgba[rgba[..., 3] == 0, :3] = 0  # no colours under full transparency
    out = ROOT / "assets" / "rocket-cutout.png"
    Image.fromarray(rgba, "RGBA").save(out, optimize=True)
    print(f"wrote {out} ({out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()

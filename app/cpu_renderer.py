"""A textured deformed mesh drawn on the CPU, for machines without OpenGL.

The same calls as :class:`ebd.renderer.MeshRenderer`'s headless use. Each output pixel
is mapped back to the image through the affine map of the deformed triangle that
covers it: a triangle-index map rasterised by OpenCV, then one ``cv2.remap``
(bilinear), with 2x supersampling for an antialiased outline. Triangles drawn later
cover earlier ones, as on the GPU.
"""
from __future__ import annotations

import cv2
import numpy as np

from .renderer import check_render_size, unpremultiply

#: Sub-pixel bits of the rasterised triangle corners.
_SHIFT = 4


class CpuRenderer:
    """Holds the image and the mesh, and renders them into arrays."""

    #: The largest picture side: OpenCV's remap takes maps of at most 32767 px a side.
    MAX_SIDE = 32767

    def __init__(self) -> None:
        self.max_side = self.MAX_SIDE
        self.image: np.ndarray | None = None  # premultiplied (H, W, 4) uint8
        self.image_size = (0, 0)
        self.rest: np.ndarray | None = None
        self.triangles: np.ndarray | None = None
        self.deformed: np.ndarray | None = None

    def set_image(self, rgba: np.ndarray) -> None:
        """The (H, W, 4) uint8 image the mesh is textured with."""
        check_render_size((rgba.shape[1], rgba.shape[0]), "the image", self.max_side)
        img = np.asarray(rgba, dtype=np.uint16)  # filtered premultiplied, as the GPU does
        img[..., :3] = (img[..., :3] * img[..., 3:4] + 127) // 255
        self.image = img.astype(np.uint8)
        self.image_size = (rgba.shape[1], rgba.shape[0])

    def set_mesh(self, rest: np.ndarray, triangles: np.ndarray,
                 deformed: np.ndarray | None = None) -> None:
        self.rest = np.asarray(rest, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.deformed = self.rest if deformed is None else np.asarray(deformed, np.float64)

    def update_positions(self, deformed: np.ndarray) -> None:
        self.deformed = np.asarray(deformed, dtype=np.float64)

    def render(self, size: tuple[int, int], background: np.ndarray | None = None,
               samples: int = 0, zoom: float = 1.0) -> np.ndarray:
        """Render into a ``size`` = (W, H) image; (H, W, 4) uint8 RGBA (straight alpha).

        ``background`` (H, W, 4) uint8 is drawn under the mesh, scaled by ``zoom``;
        ``samples`` > 0 antialiases the outline (2x supersampling).
        """
        w, h = int(size[0]), int(size[1])
        check_render_size((w, h), "the output", self.max_side)
        scale = 2 if samples > 0 and 2 * max(w, h) <= self.max_side else 1
        layer = self._warp(w * scale, h * scale, zoom * scale)
        if scale > 1:
            layer = cv2.resize(layer, (w, h), interpolation=cv2.INTER_AREA)
        if background is not None:
            bg = cv2.resize(np.asarray(background), None, fx=zoom, fy=zoom,
                            interpolation=cv2.INTER_NEAREST)[:h, :w].astype(np.float32)
            bg[..., :3] *= bg[..., 3:4] / 255.0
            canvas = np.zeros((h, w, 4), np.float32)
            canvas[:bg.shape[0], :bg.shape[1]] = bg
            layer = layer + canvas * (1.0 - layer[..., 3:4] / 255.0)
        return unpremultiply(np.clip(np.rint(layer), 0, 255).astype(np.uint8))

    def _warp(self, w: int, h: int, zoom: float) -> np.ndarray:
        """The premultiplied mesh layer at ``zoom`` on a ``w`` x ``h`` canvas, float32."""
        q = self.deformed * zoom
        tri = self.triangles
        ids = np.full((h, w), -1, np.int32)
        corners = np.rint((q[tri] - 0.5) * (1 << _SHIFT)).astype(np.int32)  # centres at +0.5
        for t, pts in enumerate(corners):
            cv2.fillConvexPoly(ids, pts, int(t), lineType=cv2.LINE_8, shift=_SHIFT)
        # per triangle, the affine map from output pixels back to image pixels
        src = np.concatenate([q[tri], np.ones((len(tri), 3, 1))], axis=2)  # (T, 3, 3)
        det = np.linalg.det(src)
        ok = np.abs(det) > 1e-12
        maps = np.zeros((len(tri), 3, 2))
        maps[ok] = np.linalg.solve(src[ok], self.rest[tri][ok])
        ys, xs = np.nonzero(ids >= 0)
        t = ids[ys, xs]
        keep = ok[t]
        ys, xs, t = ys[keep], xs[keep], t[keep]
        centre = np.stack([xs + 0.5, ys + 0.5, np.ones(len(xs))], axis=1)
        source = np.einsum("nk,nkd->nd", centre, maps[t]) - 0.5  # image pixel centres at i
        map_x = np.full((h, w), -1e4, np.float32)
        map_y = np.full((h, w), -1e4, np.float32)
        map_x[ys, xs], map_y[ys, xs] = source[:, 0], source[:, 1]
        layer = cv2.remap(self.image, map_x, map_y, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
        inside = np.zeros((h, w), bool)
        inside[ys, xs] = True
        layer[~inside] = 0.0
        return layer

"""A textured deformed mesh drawn on the CPU, for machines without OpenGL.

The same calls as :class:`ebd.renderer.MeshRenderer`'s headless use. Each output pixel
is mapped back to the image through the affine map of the deformed triangle that
covers it: a triangle-index map rasterised by OpenCV, then one ``cv2.remap``
(bilinear), with 2x supersampling for an antialiased outline. Triangles drawn later
cover earlier ones, as on the GPU. The picture is drawn in tiles, so memory stays
bounded whatever its size.
"""
from __future__ import annotations

import cv2
import numpy as np

from ebd.render.alpha import premultiply, unpremultiply
from ebd.render.renderer import Patch, check_render_size, tiles
from ebd.solver.limits import CPU_RENDER_TILE_SIDE

#: Sub-pixel bits of the rasterised triangle corners.
_SHIFT = 4


class CpuRenderer:
    """Holds the image and the mesh, and renders them into arrays."""

    #: The largest image side: OpenCV's remap reads images of at most 32767 px a side.
    MAX_SIDE = 32767

    def __init__(self) -> None:
        self.max_side = self.MAX_SIDE
        self.tile_side = CPU_RENDER_TILE_SIDE
        self.source: np.ndarray | None = None  # the image as given
        self.image: np.ndarray | None = None  # premultiplied (H, W, 4) uint8
        self.image_size = (0, 0)
        self.rest: np.ndarray | None = None
        self.triangles: np.ndarray | None = None
        self.deformed: np.ndarray | None = None

    def release(self) -> None:
        """Nothing to release: the arrays go with the renderer."""

    def set_image(self, rgba: np.ndarray) -> None:
        """The (H, W, 4) uint8 image the mesh is textured with."""
        check_render_size((rgba.shape[1], rgba.shape[0]), "the image", self.max_side)
        self.source = rgba
        self.image = premultiply(rgba)  # filtered premultiplied, as the GPU does
        self.image_size = (rgba.shape[1], rgba.shape[0])

    def set_mesh(self, rest: np.ndarray, triangles: np.ndarray,
                 deformed: np.ndarray | None = None) -> None:
        self.rest = np.asarray(rest, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        self.deformed = self.rest if deformed is None else np.asarray(deformed, np.float64)

    def update_positions(self, deformed: np.ndarray) -> None:
        self.deformed = np.asarray(deformed, dtype=np.float64)

    def render(self, size: tuple[int, int], background: np.ndarray | Patch | None = None,
               samples: int = 0, zoom: float = 1.0, offset: tuple[int, int] = (0, 0)
               ) -> np.ndarray:
        """Render into a ``size`` = (W, H) image; (H, W, 4) uint8 RGBA (straight alpha).

        ``background`` (H, W, 4) uint8, or a :class:`~ebd.renderer.Patch` of the image,
        is drawn under the mesh, scaled by ``zoom``; ``samples`` > 0 antialiases the
        outline (2x supersampling); ``offset`` (whole output pixels) moves mesh and
        background (a canvas grown beyond the image's).
        """
        if isinstance(background, Patch):
            background = background.applied_to(self.source)
        w, h = int(size[0]), int(size[1])
        check_render_size((w, h), "the output", self.max_side)
        scale = 2 if samples > 0 else 1
        ox, oy = int(offset[0]), int(offset[1])
        corners = (self.deformed[self.triangles] * zoom + (ox, oy)) * scale  # (T, 3, 2)
        low, high = corners.min(axis=1), corners.max(axis=1)
        back = None
        if background is not None:
            back = premultiply(cv2.resize(np.asarray(background, np.uint8), None, fx=zoom,
                                          fy=zoom, interpolation=cv2.INTER_NEAREST))
            if (ox, oy) != (0, 0):  # the background at the offset, in the output's frame
                moved = np.zeros((h, w, 4), back.dtype)
                bh, bw = min(back.shape[0], h - oy), min(back.shape[1], w - ox)
                moved[oy:oy + bh, ox:ox + bw] = back[:bh, :bw]
                back = moved
        out = np.zeros((h, w, 4), np.uint8)
        for x0, bottom, tw, th in tiles((w, h), self.tile_side):
            y0 = h - bottom - th  # rows count down from the top here
            origin = np.array([x0, y0], np.float64) * scale
            near = ((high >= origin - 1).all(axis=1)
                    & (low <= origin + [tw * scale + 1, th * scale + 1]).all(axis=1))
            layer = self._warp(tw * scale, th * scale, corners, np.flatnonzero(near), origin)
            if scale > 1:
                layer = cv2.resize(layer, (tw, th), interpolation=cv2.INTER_AREA)
            if back is not None:
                bg = np.zeros((th, tw, 4), np.float32)
                part = back[y0:y0 + th, x0:x0 + tw]
                bg[:part.shape[0], :part.shape[1]] = part
                layer = layer + bg * (1.0 - layer[..., 3:4] / 255.0)
            out[y0:y0 + th, x0:x0 + tw] = np.clip(np.rint(layer), 0, 255)
        return unpremultiply(out)

    def _warp(self, w: int, h: int, corners: np.ndarray, near: np.ndarray,
              origin: np.ndarray) -> np.ndarray:
        """The premultiplied mesh layer on a ``w`` x ``h`` canvas whose top-left corner lies
        at ``origin`` (canvas px), from the triangles ``near`` it; float32."""
        ids = np.full((h, w), -1, np.int32)
        local = corners[near] - origin
        points = np.rint((local - 0.5) * (1 << _SHIFT)).astype(np.int32)  # centres at +0.5
        for k, pts in enumerate(points):
            cv2.fillConvexPoly(ids, pts, k, lineType=cv2.LINE_8, shift=_SHIFT)
        # per triangle, the affine map from canvas pixel centres back to image pixels
        src = np.concatenate([local, np.ones((len(near), 3, 1))], axis=2)  # (T, 3, 3)
        ok = np.abs(np.linalg.det(src)) > 1e-12
        maps = np.zeros((len(near) + 1, 3, 2))
        maps[:-1][ok] = np.linalg.solve(src[ok], self.rest[self.triangles[near[ok]]])
        maps[:, 2] += 0.5 * (maps[:, 0] + maps[:, 1]) - 0.5  # centres, and image px centres
        maps = maps.astype(np.float32)
        covered = ids >= 0
        ids[~covered] = len(near)  # the last map: zeros, drawn transparent below
        xs = np.arange(w, dtype=np.float32)[None, :]
        ys = np.arange(h, dtype=np.float32)[:, None]
        map_x = maps[ids, 0, 0] * xs + maps[ids, 1, 0] * ys + maps[ids, 2, 0]
        map_y = maps[ids, 0, 1] * xs + maps[ids, 1, 1] * ys + maps[ids, 2, 1]
        layer = cv2.remap(self.image, map_x, map_y, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
        layer[~covered] = 0.0
        return layer

"""Draws a textured deformed mesh with moderngl.

The renderer takes a moderngl context from its caller: a headless one for the
command line and tests (:mod:`ebd.platform`), the window's in the editor.
Texture coordinates are the rest positions divided by the image size; positions
are the deformed vertices in output pixels. Textures hold premultiplied colours (their
mipmaps too), so filtering never blends toward the colour of transparent pixels; what
is read back is straight alpha again.
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from ebd.errors import UserError
from ebd.render.alpha import premultiply, unpremultiply
from ebd.resources import shader_source
from ebd.solver.limits import MAX_OUTPUT_PIXELS, RENDER_TILE_SIDE


def pixel_view(width: float, height: float, zoom: float = 1.0,
               offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """3x3 matrix taking pixel coordinates (y down) to NDC for a ``width`` x ``height`` target.

    A point p is drawn at ``zoom * p + offset`` target pixels.
    """
    sx, sy = 2.0 * zoom / width, -2.0 * zoom / height
    tx, ty = 2.0 * offset[0] / width - 1.0, 1.0 - 2.0 * offset[1] / height
    return np.array([[sx, 0.0, tx], [0.0, sy, ty], [0.0, 0.0, 1.0]])


def max_side(ctx: moderngl.Context) -> int:
    """The largest texture, renderbuffer and viewport side a context supports."""
    info = ctx.info
    return int(min(info["GL_MAX_TEXTURE_SIZE"], info["GL_MAX_RENDERBUFFER_SIZE"],
                   *info["GL_MAX_VIEWPORT_DIMS"]))


def check_render_size(size: tuple[int, int], what: str, limit: int) -> None:
    """Refuse a ``size`` = (W, H) picture wider or taller than a renderer's ``limit``
    (px a side) or with more pixels than ebd's loader reads back."""
    w, h = int(size[0]), int(size[1])
    if max(w, h) > limit:
        raise UserError(f"{what} is {w}x{h} px; the renderer draws at most {limit} px a side")
    if w * h > MAX_OUTPUT_PIXELS:
        raise UserError(f"{what} is {w}x{h} = {w * h} pixels; at most {MAX_OUTPUT_PIXELS} "
                        "(the largest image ebd reads)")


def tiles(size: tuple[int, int], side: int) -> list[tuple[int, int, int, int]]:
    """(x0, y0, width, height) of the tiles of at most ``side`` px that cover ``size`` =
    (W, H), y up from the bottom as OpenGL counts (so every tile starts at a multiple of
    ``side``, and pixel quads keep their alignment)."""
    w, h = size
    return [(x0, y0, min(side, w - x0), min(side, h - y0))
            for y0 in range(0, h, side) for x0 in range(0, w, side)]


@dataclass(frozen=True)
class Patch:
    """A background that is the rendered image itself but for ``pixels`` (h, w, 4) uint8
    with their top-left corner at ``origin`` = (x, y): drawn from the image's own texture
    and the patch's, without a copy of the whole image."""

    pixels: np.ndarray
    origin: tuple[int, int]

    def applied_to(self, image: np.ndarray) -> np.ndarray:
        """A copy of ``image`` with the patch in place."""
        (x0, y0), (h, w) = self.origin, self.pixels.shape[:2]
        out = image.copy()
        out[y0:y0 + h, x0:x0 + w] = self.pixels
        return out


class MeshRenderer:
    """Holds the image texture and the mesh buffers, and draws them."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.mesh_prog = ctx.program(vertex_shader=shader_source("mesh.vert"),
                                     fragment_shader=shader_source("mesh.frag"))
        self.flat_prog = ctx.program(vertex_shader=shader_source("flat.vert"),
                                     fragment_shader=shader_source("flat.frag"))
        self.point_prog = ctx.program(vertex_shader=shader_source("flat.vert"),
                                      fragment_shader=shader_source("point.frag"))
        self.max_side = max_side(ctx)
        #: Outputs are drawn in tiles of at most this many px a side (within the
        #: framebuffer's limit), read back one at a time into the picture.
        self.tile_side = min(self.max_side, RENDER_TILE_SIDE)
        self.texture: moderngl.Texture | None = None
        self.detail: moderngl.Texture | None = None  # see set_detail
        self._owns_detail = False
        self._detail_rect = (0.0, 0.0, 1.0, 1.0)
        self.image_size = (0, 0)
        self._vao = None
        self._detail_prog = self._detail_vao = None  # made with the first level of detail
        self._hatch_prog = None  # made with the first hatched draw
        self._checker_prog = None  # made with the first checkerboard
        self._pos = self._uv = self._ibo = None
        self.n_vertices = 0
        self._targets: list = []
        self._target_key: tuple | None = None
        self._target_fbos = (None, None)

    def release(self) -> None:
        """Release this renderer's OpenGL objects, not its context (which a thread's
        renderers share: :func:`ebd.render.platform.thread_context`); it draws no more."""
        self.set_detail(None)
        for obj in (self.texture, self._vao, self._detail_vao, self._pos, self._uv,
                    self._ibo, *self._targets, self.mesh_prog, self.flat_prog,
                    self.point_prog, self._detail_prog, self._hatch_prog,
                    self._checker_prog):
            if obj is not None:
                obj.release()
        self.texture = self._vao = self._detail_vao = self._pos = self._uv = None
        self._ibo = self._detail_prog = self._hatch_prog = self._checker_prog = None
        self._targets, self._target_key, self._target_fbos = [], None, (None, None)

    # --- data -----------------------------------------------------------------
    def set_image(self, rgba: np.ndarray, size: tuple[int, int] | None = None) -> None:
        """Upload an (H, W, 4) uint8 image as a mipmapped texture.

        ``size`` (W, H) is that of the image the mesh's rest positions are in, when
        ``rgba`` is a smaller copy of it (the editor's display proxy); by default
        ``rgba``'s own. Any level of detail (:meth:`set_detail`) is dropped.
        """
        if self.texture is not None:
            self.texture.release()
        self.texture = self._texture(rgba, "the image")
        h, w = rgba.shape[:2]
        self.image_size = (w, h) if size is None else (int(size[0]), int(size[1]))
        self.set_detail(None)

    def set_detail(self, detail: np.ndarray | moderngl.Texture | None,
                   rect: tuple[float, float, float, float] = (0, 0, 1, 1)) -> None:
        """Draw ``detail``, a sharper copy of the image's part ``rect`` = (x0, y0, x1, y1)
        (image pixels), where the mesh samples inside that part (the editor's level of
        detail while zoomed in); None: draw from the image's texture alone.

        ``detail`` is an (H, W, 4) uint8 array, uploaded without mipmaps (it is drawn
        near its own scale), or another renderer's detail texture, shared: that
        renderer keeps it.
        """
        if self.detail is not None and self._owns_detail:
            self.detail.release()
        self.detail, self._owns_detail = None, False
        if detail is None:
            return
        if isinstance(detail, np.ndarray):
            self.detail = self._texture(detail, "the level of detail", mipmaps=False)
            self._owns_detail = True
        else:
            self.detail = detail
        if self._detail_prog is None:  # a program of its own: the plain one stays as cheap
            self._detail_prog = self.ctx.program(
                vertex_shader=shader_source("mesh.vert"),
                fragment_shader=shader_source("mesh_detail.frag"))
        w, h = self.image_size
        x0, y0, x1, y1 = map(float, rect)
        self._detail_rect = (x0 / w, y0 / h, w / (x1 - x0), h / (y1 - y0))

    def _texture(self, rgba: np.ndarray, what: str, mipmaps: bool = True) -> moderngl.Texture:
        """An edge-clamped texture of (H, W, 4) uint8 straight ``rgba``, premultiplied,
        trilinear with mipmaps (made from the premultiplied levels), else bilinear."""
        h, w = rgba.shape[:2]
        check_render_size((w, h), what, self.max_side)
        tex = self.ctx.texture((w, h), 4, _premultiplied_bytes(rgba))
        if mipmaps:
            tex.build_mipmaps()
            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        else:
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return tex

    def set_mesh(self, rest: np.ndarray, triangles: np.ndarray,
                 deformed: np.ndarray | None = None) -> None:
        """Set the mesh: rest positions give texture coordinates."""
        if self.texture is None:
            raise RuntimeError("set_image must come before set_mesh")
        for buf in (self._vao, self._detail_vao, self._pos, self._uv, self._ibo):
            if buf is not None:
                buf.release()
        self._detail_vao = None
        w, h = self.image_size
        uv = (np.asarray(rest, np.float64) / np.array([w, h])).astype("f4")
        pos = np.asarray(rest if deformed is None else deformed, dtype="f4")
        self.n_vertices = len(rest)
        self._pos = self.ctx.buffer(pos.tobytes(), dynamic=True)
        self._uv = self.ctx.buffer(uv.tobytes())
        self._ibo = self.ctx.buffer(np.asarray(triangles, dtype="i4").tobytes())
        self._vao = self.ctx.vertex_array(
            self.mesh_prog, [(self._pos, "2f", "in_pos"), (self._uv, "2f", "in_uv")],
            index_buffer=self._ibo)

    def update_positions(self, deformed: np.ndarray) -> None:
        """Replace the deformed vertex positions (same count as the rest mesh)."""
        data = np.asarray(deformed, dtype="f4")
        if len(data) != self.n_vertices:
            raise ValueError("deformed positions must match the mesh's vertex count")
        # a fresh store, so the driver need not wait for draws still reading the old one
        self._pos.orphan()
        self._pos.write(data.tobytes())

    # --- drawing ----------------------------------------------------------------
    def draw(self, view: np.ndarray, opacity: float = 1.0, blend: bool = True) -> None:
        """Draw the textured mesh into the bound framebuffer with premultiplied blending
        (``blend`` False: replacing what is there, the same for an opaque image and cheaper
        in a software renderer)."""
        self.texture.use(0)
        if self.detail is None:
            prog, vao = self.mesh_prog, self._vao
        else:
            prog = self._detail_prog
            if self._detail_vao is None:
                self._detail_vao = self.ctx.vertex_array(
                    prog, [(self._pos, "2f", "in_pos"), (self._uv, "2f", "in_uv")],
                    index_buffer=self._ibo)
            vao = self._detail_vao
            self.detail.use(1)
            prog["u_detail"].value = 1
            prog["u_detail_rect"].value = self._detail_rect
        prog["u_image"].value = 0
        prog["u_opacity"].value = float(opacity)
        prog["u_view"].write(np.asarray(view, "f4").T.tobytes())
        if blend:
            self.ctx.enable(moderngl.BLEND)
            self.ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        else:
            self.ctx.disable(moderngl.BLEND)
        vao.render(moderngl.TRIANGLES)

    def draw_flat(self, view: np.ndarray, points: np.ndarray, colors: np.ndarray,
                  mode: int = moderngl.LINES, point_size: float = 1.0,
                  hatch: bool = False, checker: bool = False) -> None:
        """Draw untextured primitives (points (N, 2), colours (N, 4) in [0, 1]); with
        ``hatch``, black and white stripes instead of the colours (their alpha kept); with
        ``checker``, an opaque grey checkerboard (under transparent pixels)."""
        if len(points) == 0:
            return
        data = np.hstack([np.asarray(points, "f4"), np.asarray(colors, "f4")])
        vbo = self.ctx.buffer(np.ascontiguousarray(data, dtype="f4").tobytes())
        if hatch and self._hatch_prog is None:
            self._hatch_prog = self.ctx.program(vertex_shader=shader_source("flat.vert"),
                                                fragment_shader=shader_source("hatch.frag"))
        if checker and self._checker_prog is None:
            self._checker_prog = self.ctx.program(vertex_shader=shader_source("flat.vert"),
                                                  fragment_shader=shader_source("checker.frag"))
        prog = (self.point_prog if mode == moderngl.POINTS else self._checker_prog if checker
                else self._hatch_prog if hatch else self.flat_prog)
        vao = self.ctx.vertex_array(prog, [(vbo, "2f 4f", "in_pos", "in_color")])
        prog["u_view"].write(np.asarray(view, "f4").T.tobytes())
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        self.ctx.point_size = point_size
        vao.render(mode)
        vao.release()
        vbo.release()

    def render(self, size: tuple[int, int], background: np.ndarray | None = None,
               samples: int = 0, zoom: float = 1.0, offset: tuple[int, int] = (0, 0)
               ) -> np.ndarray:
        """Render the mesh into an offscreen ``size`` = (W, H) image; (H, W, 4) uint8 RGBA.

        ``background`` is an optional (H, W, 4) uint8 image, or a :class:`Patch` of
        the image, drawn first (the mesh is composited over it); otherwise the
        background is transparent.
        ``samples`` > 0 antialiases the object's outline by multisampling.
        ``zoom`` scales mesh and background (a frame at another size than the image);
        ``offset`` (output pixels) moves them (a canvas grown beyond the image's).
        A picture larger than :attr:`tile_side` is drawn tile by tile: each tile is the
        same viewport over the whole picture, shifted, so the tiles' pixels are the
        whole picture's but for the rounding of the driver's tile-relative arithmetic
        (at most a grey level where the object is opaque, in a few pixels).
        """
        w, h = int(size[0]), int(size[1])
        check_render_size((w, h), "the output", self.max_side)
        ctx = self.ctx
        side = self.tile_side
        fbo, resolved = self._offscreen(min(w, side), min(h, side),
                                        min(samples, ctx.max_samples))
        view = pixel_view(w, h, zoom, offset)
        back = self._background(background) if background is not None else []
        out = np.empty((h, w, 4), np.uint8)
        try:
            for x0, y0, tw, th in tiles((w, h), side):
                fbo.use()
                ctx.viewport = (-x0, -y0, w, h)
                ctx.clear(0.0, 0.0, 0.0, 0.0)
                for quad in back:
                    self._draw_quad(quad, view)
                self.draw(view)
                source = fbo
                if resolved is not None:
                    ctx.copy_framebuffer(resolved, fbo)
                    source = resolved
                tile = np.empty((th, tw, 4), np.uint8)
                source.read_into(tile, viewport=(0, 0, tw, th), components=4, alignment=1)
                out[h - y0 - th:h - y0, x0:x0 + tw] = unpremultiply(tile[::-1])
        finally:
            for vao, vbo, tex in back:
                for obj in (vao, vbo) if tex is self.texture else (vao, vbo, tex):
                    obj.release()
        return out

    def _offscreen(self, w: int, h: int, samples: int):
        """The offscreen framebuffer (and its resolve target) for one size, kept for reuse."""
        key = (w, h, samples)
        if self._target_key != key:
            for obj in self._targets:
                obj.release()
            self._targets, self._target_key = [], None
            ctx = self.ctx
            try:
                color = (ctx.renderbuffer((w, h), 4, samples=samples) if samples
                         else ctx.texture((w, h), 4))
                self._targets.append(color)
                fbo = ctx.framebuffer(color_attachments=[color])
                self._targets.append(fbo)
                resolved = None
                if samples:
                    tex = ctx.texture((w, h), 4)
                    self._targets.append(tex)
                    resolved = ctx.framebuffer(color_attachments=[tex])
                    self._targets.append(resolved)
            except moderngl.Error as exc:  # out of graphics memory, or a driver's own limit
                for obj in self._targets:
                    obj.release()
                self._targets = []
                raise UserError(f"the renderer cannot make a {w}x{h} picture "
                                f"({samples} samples): {str(exc).splitlines()[0]}") from None
            self._target_key, self._target_fbos = key, (fbo, resolved)
        return self._target_fbos

    def _background(self, background: np.ndarray | Patch) -> list[tuple]:
        """The quads (vertex array, buffer, texture) that draw a full-frame background
        (the image's size, at the render's zoom) under the mesh, for every tile of one
        render: a whole image, or the image's own texture and a patch over it."""
        if isinstance(background, Patch):
            (x0, y0), (h, w) = background.origin, background.pixels.shape[:2]
            iw, ih = self.image_size
            return [self._quad(self.texture, (0, 0, iw, ih)),
                    self._quad(self._nearest_texture(background.pixels), (x0, y0, w, h))]
        h, w = background.shape[:2]
        return [self._quad(self._nearest_texture(background), (0, 0, w, h))]

    def _nearest_texture(self, rgba: np.ndarray) -> moderngl.Texture:
        tex = self.ctx.texture(rgba.shape[1::-1], 4, _premultiplied_bytes(rgba))
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        tex.repeat_x = tex.repeat_y = False  # multisamples just outside read the edge
        return tex

    def _quad(self, texture: moderngl.Texture, rect: tuple[int, int, int, int]) -> tuple:
        x0, y0, w, h = rect
        x1, y1 = x0 + w, y0 + h
        corners = np.array([[x0, y0, 0, 0], [x1, y0, 1, 0], [x1, y1, 1, 1], [x0, y0, 0, 0],
                            [x1, y1, 1, 1], [x0, y1, 0, 1]], dtype="f4")
        vbo = self.ctx.buffer(corners)
        vao = self.ctx.vertex_array(self.mesh_prog, [(vbo, "2f 2f", "in_pos", "in_uv")])
        return vao, vbo, texture

    def _draw_quad(self, quad: tuple, view: np.ndarray) -> None:
        """Draw a background quad made by :meth:`_quad`: texels as they are (nearest), and
        replacing what lies under it (a patch is not blended over the image)."""
        vao, _, tex = quad
        mipmapped = tex is self.texture
        if mipmapped:
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        tex.use(0)
        self.mesh_prog["u_image"].value = 0
        self.mesh_prog["u_opacity"].value = 1.0
        self.mesh_prog["u_view"].write(np.asarray(view, "f4").T.tobytes())
        self.ctx.disable(moderngl.BLEND)
        vao.render(moderngl.TRIANGLES)
        if mipmapped:
            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)


def _premultiplied_bytes(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 4) straight uint8 ``rgba`` premultiplied and contiguous, as textures hold it."""
    return np.ascontiguousarray(premultiply(np.asarray(rgba, dtype=np.uint8)))

"""Draws a textured deformed mesh with moderngl.

The renderer takes a moderngl context from its caller: a headless one for the
command line and tests (:mod:`ebd.platform`), the window's in the editor.
Texture coordinates are the rest positions divided by the image size; positions
are the deformed vertices in output pixels.
"""
from __future__ import annotations

import moderngl
import numpy as np

from ebd.solver.limits import MAX_OUTPUT_PIXELS

from .errors import UserError
from .resources import shader_source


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


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """Straight-alpha uint8 RGBA from premultiplied uint8 RGBA.

    Only partly transparent pixels need work, so opaque frames cost one scan.
    """
    out = np.array(rgba, dtype=np.uint8, copy=True)
    alpha = out[..., 3]
    partial = (alpha > 0) & (alpha < 255)
    if partial.any():
        px = out[partial].astype(np.uint32)
        a = px[:, 3:4]
        px[:, :3] = np.minimum((px[:, :3] * 255 + a // 2) // a, 255)
        out[partial] = px.astype(np.uint8)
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
        self.texture: moderngl.Texture | None = None
        self.detail: moderngl.Texture | None = None  # see set_detail
        self._owns_detail = False
        self._detail_rect = (0.0, 0.0, 1.0, 1.0)
        self.image_size = (0, 0)
        self._vao = None
        self._detail_prog = self._detail_vao = None  # made with the first level of detail
        self._pos = self._uv = self._ibo = None
        self.n_vertices = 0
        self._targets: list = []
        self._target_key: tuple | None = None
        self._target_fbos = (None, None)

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
        """An edge-clamped texture of (H, W, 4) uint8 ``rgba``, trilinear with mipmaps,
        else bilinear."""
        rgba = np.ascontiguousarray(rgba, dtype=np.uint8)
        h, w = rgba.shape[:2]
        check_render_size((w, h), what, self.max_side)
        tex = self.ctx.texture((w, h), 4, rgba.tobytes())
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
                  mode: int = moderngl.LINES, point_size: float = 1.0) -> None:
        """Draw untextured primitives (points (N, 2), colours (N, 4) in [0, 1])."""
        if len(points) == 0:
            return
        data = np.hstack([np.asarray(points, "f4"), np.asarray(colors, "f4")])
        vbo = self.ctx.buffer(np.ascontiguousarray(data, dtype="f4").tobytes())
        prog = self.point_prog if mode == moderngl.POINTS else self.flat_prog
        vao = self.ctx.vertex_array(prog, [(vbo, "2f 4f", "in_pos", "in_color")])
        prog["u_view"].write(np.asarray(view, "f4").T.tobytes())
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        self.ctx.point_size = point_size
        vao.render(mode)
        vao.release()
        vbo.release()

    def render(self, size: tuple[int, int], background: np.ndarray | None = None,
               samples: int = 0, zoom: float = 1.0) -> np.ndarray:
        """Render the mesh into an offscreen ``size`` = (W, H) image; (H, W, 4) uint8 RGBA.

        ``background`` is an optional (H, W, 4) uint8 image drawn first (the
        mesh is composited over it); otherwise the background is transparent.
        ``samples`` > 0 antialiases the object's outline by multisampling.
        ``zoom`` scales mesh and background (a frame at another size than the image).
        """
        w, h = int(size[0]), int(size[1])
        check_render_size((w, h), "the output", self.max_side)
        fbo, resolved = self._offscreen(w, h, min(samples, self.ctx.max_samples))
        ctx = self.ctx
        fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.clear(0.0, 0.0, 0.0, 0.0)
        view = pixel_view(w, h, zoom)
        if background is not None:
            self._draw_background(background, view)
        self.draw(view)
        if resolved is not None:
            ctx.copy_framebuffer(resolved, fbo)
            fbo = resolved
        raw = fbo.read(components=4, alignment=1)
        img = np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 4)[::-1]
        return unpremultiply(img)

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

    def _draw_background(self, background: np.ndarray, view: np.ndarray) -> None:
        """Draw a full-frame image (same size as the target) under the mesh."""
        bg = np.ascontiguousarray(background, dtype=np.uint8)
        h, w = bg.shape[:2]
        tex = self.ctx.texture((w, h), 4, bg.tobytes())
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        quad = np.array([[0, 0, 0, 0], [w, 0, 1, 0], [w, h, 1, 1], [0, 0, 0, 0], [w, h, 1, 1],
                         [0, h, 0, 1]], dtype="f4")
        vbo = self.ctx.buffer(quad.tobytes())
        vao = self.ctx.vertex_array(self.mesh_prog, [(vbo, "2f 2f", "in_pos", "in_uv")])
        tex.use(0)
        self.mesh_prog["u_image"].value = 0
        self.mesh_prog["u_opacity"].value = 1.0
        self.mesh_prog["u_view"].write(np.asarray(view, "f4").T.tobytes())
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA
        vao.render(moderngl.TRIANGLES)
        for obj in (vao, vbo, tex):
            obj.release()

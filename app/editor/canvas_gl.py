"""What the canvas draws with OpenGL beside its meshes: a moderngl context on Qt's, the
backdrops under the object (the picture, or the vacated area inpainted, kept as drawn
while the view rests), the transparency under them, and the overlays' edges and
colours."""
from __future__ import annotations

from collections import deque

import moderngl
import numpy as np
from PySide6.QtGui import QOpenGLContext

from ebd.render.renderer import MeshRenderer

BACKGROUND = (0.17, 0.17, 0.18, 1.0)


def heat_colours(values: np.ndarray, alpha: float) -> np.ndarray:
    """A blue-to-red colour (N, 4) for values in [0, 1]."""
    v = np.clip(np.asarray(values, float), 0, 1)[:, None]
    low, mid, high = (np.array([0.1, 0.2, 0.9]), np.array([0.1, 0.9, 0.2]),
                      np.array([0.95, 0.1, 0.1]))
    rgb = np.where(v < 0.5, low + (mid - low) * (v * 2), mid + (high - mid) * (v * 2 - 1))
    return np.hstack([rgb, np.full((len(v), 1), alpha)])


class _QtLoader:
    """Gives moderngl the functions of the OpenGL context Qt made current."""

    def __init__(self, context: QOpenGLContext):
        self.context = context

    def load_opengl_function(self, name: str) -> int:
        return int(self.context.getProcAddress(name.encode()) or 0)

    def release(self) -> None:
        """Qt owns the context."""

    def __enter__(self):
        return self

    def __exit__(self, *args) -> None:
        """Qt makes the context current."""


def current_context() -> moderngl.Context:
    """A moderngl context over Qt's current one, whatever the platform (GLX, EGL).

    ``moderngl.create_context()`` would hand every window the first window's
    context (it keeps one process-wide) and detects only GLX on X11, so the
    context is built from Qt's function loader instead.
    """
    loader = _QtLoader(QOpenGLContext.currentContext())
    ctx = moderngl.Context.__new__(moderngl.Context)
    ctx.mglo, ctx.version_code = moderngl.mgl.create_context(context=loader)
    if ctx.version_code < 330:
        raise RuntimeError(f"OpenGL 3.3 is needed, the context has {ctx.version_code}")
    ctx._info = ctx._extensions = ctx.extra = ctx._gc_mode = None
    ctx._objects = deque()
    ctx._screen = ctx.detect_framebuffer(0)
    ctx.fbo = ctx.detect_framebuffer()
    ctx.mglo.fbo = ctx.fbo.mglo
    return ctx


class Backdrop:
    """A picture under the object (the image, or its vacated area inpainted) drawn once per
    view into a framebuffer of its own: while handles move only the mesh changes, and a
    copy costs a fraction of a textured draw in a software renderer."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.renderer = MeshRenderer(ctx)
        self.picture: np.ndarray | None = None
        self.fbo: moderngl.Framebuffer | None = None
        #: what the picture's transparent pixels are drawn over (see Canvas.transparency)
        self.under: tuple[int, int, int] | None = None
        self._key: tuple | None = None
        self._version = 0
        self._size = (0, 0)
        self._opaque = True

    def set_picture(self, rgba: np.ndarray | None, size: tuple[int, int]) -> None:
        """Show ``rgba`` (a display copy of the image's ``size``), or nothing."""
        self.picture = rgba
        if rgba is not None:
            _set_rect(self.renderer, rgba, size)
            self._size, self._opaque = size, bool((rgba[..., 3] == 255).all())
        self._version += 1

    def set_detail(self, detail, rect) -> None:
        """The picture's level of detail (see :meth:`MeshRenderer.set_detail`)."""
        if self.picture is not None:
            self.renderer.set_detail(detail, rect)
            self._version += 1

    def stale(self, size: tuple[int, int], view: np.ndarray) -> bool:
        return self._key != (size, view.tobytes(), self._version, self.under)

    def draw(self, size: tuple[int, int], view: np.ndarray) -> None:
        """Draw the picture (trilinear) into the framebuffer, at ``view``."""
        if self.fbo is None or self.fbo.size != size:
            if self.fbo is not None:
                self.fbo.color_attachments[0].release()
                self.fbo.release()
            self.fbo = self.ctx.framebuffer(color_attachments=[self.ctx.texture(size, 4)])
        self.fbo.use()
        self.ctx.clear(*BACKGROUND)
        if not self._opaque:
            draw_transparency(self.renderer, view, self._size, self.under)
        self.renderer.texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        self.renderer.draw(view)
        self._key = (size, view.tobytes(), self._version, self.under)

    def copy_to(self, fbo: moderngl.Framebuffer, size: tuple[int, int], view: np.ndarray) -> None:
        """Copy the picture at ``view`` into ``fbo`` (drawn first when out of date)."""
        if self.picture is None:
            return
        if self.stale(size, view):
            self.draw(size, view)
            fbo.use()
        self.ctx.copy_framebuffer(fbo, self.fbo)


def draw_transparency(renderer: MeshRenderer, view: np.ndarray, size: tuple[int, int],
                      colour: tuple[int, int, int] | None) -> None:
    """Fill the rectangle of ``size`` (W, H) at the origin, what transparent pixels are drawn
    over: ``colour`` (RGB, 0-255), or a checkerboard (None)."""
    w, h = size
    rect = np.array([[0, 0], [w, 0], [w, h], [0, 0], [w, h], [0, h]], float)
    rgb = (0.0, 0.0, 0.0) if colour is None else tuple(c / 255 for c in colour)
    renderer.draw_flat(view, rect, np.tile([*rgb, 1.0], (6, 1)), moderngl.TRIANGLES,
                       checker=colour is None)


def _set_rect(renderer: MeshRenderer, rgba: np.ndarray, size: tuple[int, int]) -> None:
    """Show an image (a display copy) as one rectangle of the full image's ``size``."""
    renderer.set_image(rgba, size)
    w, h = size
    rect = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
    renderer.set_mesh(rect, np.array([[0, 1, 2], [0, 2, 3]]))

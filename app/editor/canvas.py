"""The editor's canvas: an OpenGL window drawing with the project's moderngl renderer.

It shows the (deformed or resized) image mesh and the overlays, keeps the
view (zoom about the cursor, pan, fit) and hands mouse, pen and key events, in
image coordinates, to the active tool (:mod:`ebd.editor.tools`).

It draws a display-resolution copy of the image (:mod:`ebd.display`): the proxy, a
texture at screen size, and while zoomed in a sharper copy of the part in view, made
in a worker thread. Every coordinate stays in the full image's pixels.

It is a QOpenGLWindow placed in the main window with a window container,
not a QOpenGLWidget: with Mesa's software OpenGL a QOpenGLWidget costs a
composition of the whole main window per frame, which halved the frame rate
(benchmarks/bench_editor.py). Keys the tool does not take are offered to the
main window's actions, since shortcuts do not reach an embedded window.
"""
from __future__ import annotations

import time

import cv2
import moderngl
import numpy as np
from PySide6.QtCore import QEvent, QPointF, Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence, QMouseEvent, QTabletEvent, QWheelEvent
from PySide6.QtOpenGL import QOpenGLWindow

from ebd.editor.canvas_detail import DetailLevels
from ebd.editor.canvas_gl import (
    BACKGROUND,
    Backdrop,
    current_context,
    draw_transparency,
    heat_colours,
)
from ebd.editor.canvas_view import ViewTransform
from ebd.editor.worker import MeshReady
from ebd.model.display import DetailRequest, downscale, fit_scale
from ebd.render.renderer import MeshRenderer, pixel_view
from ebd.solver.trimesh import unique_edges

#: The protect and keep-size masks' overlay colours (straight alpha, at full weight).
MASK_COLOUR = (255, 60, 60, 110)
KEEP_COLOUR = (60, 140, 255, 110)
#: Milliseconds the view must rest before a level of detail is made for it.
DETAIL_DELAY_MS = 120
#: The proxy's bound where the screen is unknown (device pixels).
FALLBACK_SCREEN = (1920, 1080)


class Canvas(ViewTransform, DetailLevels, QOpenGLWindow):
    """Draws the document and forwards input to a tool."""

    def __init__(self, owner=None, doc=None):
        super().__init__()
        self.owner = owner  # the main window: its actions take the keys the tool leaves
        self.doc = doc  # the document, whose mode this canvas shows
        self.on_drop = None  # called with a local file path dropped on the canvas
        self.ctx: moderngl.Context | None = None
        self.image_renderer: MeshRenderer | None = None
        self.mask_renderer: MeshRenderer | None = None
        self.zoom, self.offset = 1.0, np.zeros(2)
        self.tool = None
        self.show_wireframe = False
        self.show_saliency = False
        self.show_mask = False  # resize: the masks over the picture (the brush)
        self._mask_geometry: int | None = None  # id of the grid the overlay is laid on
        self.image: np.ndarray | None = None  # the full image
        self.proxy: np.ndarray | None = None  # the image at screen size (ebd.display)
        self.proxy_scale = 1.0  # proxy pixels per image pixel
        self.vacated: np.ndarray | None = None  # the proxy with the object's area inpainted
        self.showing_vacated = False
        self.mask_rgba: np.ndarray | None = None  # the protect mask's overlay, proxy size
        self.mesh: MeshReady | None = None
        self.vertices: np.ndarray | None = None
        self.output_size: tuple[int, int] | None = None
        self.flipped = np.zeros(0, dtype=np.int64)
        self.shown_seq = -1
        self.settled = True
        self.onion: list[tuple[np.ndarray, tuple]] = []  # outlines of other keyframes
        self._opaque = True  # the proxy has no transparency: the mesh is drawn unblended
        #: what transparent pixels are drawn over: an RGB colour (0-255), or a checkerboard
        self.transparency: tuple[int, int, int] | None = None
        self._spare: MeshRenderer | None = None  # for render_mesh
        self._spare_image: np.ndarray | None = None
        self._spare_mesh: tuple[np.ndarray, np.ndarray] | None = None  # its rest, triangles
        self._edges = self._boundary = np.zeros((0, 2), dtype=np.int64)
        self._dirty = {"image": False, "vacated": False, "mask": False, "mesh": False,
                       "vertices": False, "image_detail": False, "vacated_detail": False}
        # what is drawn under the object: the image, or the vacated area inpainted
        self._backdrops: dict[bool, Backdrop] = {}  # by "vacated"
        self._last_view: tuple | None = None  # (target size, view matrix) drawn last
        self._draw_ahead = False  # draw the backdrop not shown, while the view rests
        # the level of detail: the request drawn and its pictures (the image's, and the
        # vacated background's or None), the request being made, and one made but not drawn
        self.detail: DetailRequest | None = None
        self._detail_parts: tuple[np.ndarray, np.ndarray | None] | None = None
        self._detail_pending: DetailRequest | None = None
        self._detail_made: tuple | None = None  # (request, image part, vacated part)
        self._detail_refresh = False  # the drawn detail's vacated part is out of date
        self._detail_timer = QTimer()
        self._detail_timer.setSingleShot(True)
        self._detail_timer.setInterval(DETAIL_DELAY_MS)
        self._detail_timer.timeout.connect(self._request_detail)
        self._detail_view: tuple | None = None
        self._pan_from: QPointF | None = None
        self._space = False
        self.frame_times: list[float] = []
        self.last_paint_ms = 0.0
        self.gl_error: str | None = None

    @property
    def mode(self) -> str:
        """The document's mode, "deform" or "resize" (the document owns it)."""
        return "deform" if self.doc is None else self.doc.mode

    # --- data from the window --------------------------------------------------
    def proxy_bound(self) -> tuple[int, int]:
        """The size (device pixels) the proxy fits into: the screen's."""
        screen = self.screen()
        if screen is None:
            return FALLBACK_SCREEN
        size, dpr = screen.size(), screen.devicePixelRatio()
        return (max(1, round(size.width() * dpr)), max(1, round(size.height() * dpr)))

    def set_image(self, rgba: np.ndarray | None) -> None:
        """Show a new image (H, W, 4): its proxy is made here, at once."""
        self.image = rgba
        self.mesh = self.vertices = None
        self.vacated, self.showing_vacated = None, False
        self.detail = self._detail_parts = self._detail_pending = self._detail_made = None
        self.proxy, self.proxy_scale = None, 1.0
        if rgba is not None:
            h, w = rgba.shape[:2]
            self.proxy_scale = fit_scale((w, h), self.proxy_bound())
            self.proxy = downscale(rgba, self.proxy_scale)
            self._opaque = bool((self.proxy[..., 3] == 255).all())
        self._dirty.update(image=True, vacated=True, mesh=True)
        self.update()

    def proxy_factors(self) -> np.ndarray:
        """Proxy pixels per image pixel along x and y (the proxy's sides are whole pixels)."""
        (ph, pw), (h, w) = self.proxy.shape[:2], self.image.shape[:2]
        return np.array([pw / w, ph / h])

    def set_vacated(self, vacated: np.ndarray | None) -> None:
        """The proxy with the object's original area inpainted (None: none yet), drawn
        under the object once it has moved."""
        self.vacated = vacated
        if self.detail is not None or self._detail_pending is not None:
            self._detail_pending = None  # made over the old background: ignored
            if self.detail is not None:  # its vacated part is made again
                self._detail_parts = (self._detail_parts[0], None)
            self._detail_refresh = True
        self._dirty.update(vacated=True, vacated_detail=True)
        self._detail_timer.start()  # and the backdrop is drawn ahead (_request_detail)
        if self.showing_vacated:
            self.update()

    def set_transparency(self, colour: tuple[int, int, int] | None) -> None:
        """Draw transparent pixels over ``colour`` (RGB, 0-255), or a checkerboard (None)."""
        self.transparency = None if colour is None else tuple(int(c) for c in colour)
        for backdrop in self._backdrops.values():
            backdrop.under = self.transparency
        self.update()

    def show_vacated(self, on: bool) -> None:
        """Draw the inpainted background (while the object has moved) or the image."""
        if on == self.showing_vacated:
            return
        self.showing_vacated = on
        if self.vacated is not None:
            self.update()

    def set_mask(self, protect: np.ndarray | None, keep: np.ndarray | None = None) -> None:
        """The resize masks' overlay, (H, W) uint8 weights (255 full), drawn at the proxy's
        size on the shown grid: protection red, keep-size blue."""
        covers = [self._proxy_cover(m) for m in (protect, keep)]
        if all(c is None for c in covers):
            self.mask_rgba = None
        else:
            shape = next(c.shape for c in covers if c is not None)
            p, k = (np.zeros(shape, np.uint8) if c is None else c for c in covers)
            rgba = np.empty(shape + (4,), np.uint8)
            rgba[...] = MASK_COLOUR
            rgba[k > p, :3] = KEEP_COLOUR[:3]
            rgba[..., 3] = (np.maximum(p, k).astype(np.uint16) * MASK_COLOUR[3] // 255)
            self.mask_rgba = rgba
        self._dirty["mask"] = True
        self.update()

    def _proxy_cover(self, mask: np.ndarray | None) -> np.ndarray | None:
        """A mask's weights as uint8 at the proxy's size (where most of a proxy pixel is
        painted)."""
        if mask is None:
            return None
        cover = mask.astype(np.uint8) * np.uint8(255) if mask.dtype == bool else mask
        if self.proxy is not None and self.proxy.shape[:2] != mask.shape:
            ph, pw = self.proxy.shape[:2]
            cover = cv2.resize(cover, (pw, ph), interpolation=cv2.INTER_AREA)
        return cover

    def set_mesh(self, mesh: MeshReady | None, keep_shown: bool = False) -> None:
        """Show a new mesh at rest; ``keep_shown``: a grid of the same vertices as the one
        shown stays where it is until its first result (new masks, the same grid)."""
        kept = (keep_shown and mesh is not None and self.vertices is not None
                and len(self.vertices) == len(mesh.rest))
        self.mesh = mesh
        if not kept:
            self.vertices = None if mesh is None else mesh.rest.copy()
            self.output_size = None
        self.flipped = np.zeros(0, dtype=np.int64)
        if mesh is not None:
            self._edges, self._boundary = unique_edges(mesh.triangles)
        self._dirty["mesh"] = True
        self.update()

    def set_vertices(self, vertices: np.ndarray, seq: int, flipped=None,
                     output_size: tuple[int, int] | None = None, settled: bool = True) -> None:
        """Show a solver result (``settled`` when the solver has finished with it)."""
        if self.mesh is None or len(vertices) != len(self.mesh.rest):
            return
        self.vertices = vertices
        self.settled = settled
        self.shown_seq = seq
        self.output_size = output_size
        self.flipped = np.zeros(0, dtype=np.int64) if flipped is None else flipped
        self._dirty["vertices"] = True
        self.update()

    # --- GL ------------------------------------------------------------------------
    def initializeGL(self) -> None:  # noqa: N802 - Qt API
        try:
            self.ctx = current_context()
            self.image_renderer = MeshRenderer(self.ctx)
            self._backdrops = {False: Backdrop(self.ctx), True: Backdrop(self.ctx)}
            for backdrop in self._backdrops.values():
                backdrop.under = self.transparency
            self.mask_renderer = MeshRenderer(self.ctx)
            self.detail = None
        except Exception as exc:  # no usable OpenGL 3.3: say so instead of crashing
            self.ctx, self.gl_error = None, str(exc)
        for key in self._dirty:
            self._dirty[key] = True

    def _upload(self) -> None:
        d = self._dirty
        size = None if self.image is None else (self.image.shape[1], self.image.shape[0])
        if self._detail_made is not None:
            request, *parts = self._detail_made
            self.detail, self._detail_parts, self._detail_made = request, tuple(parts), None
            d.update(image_detail=True, vacated_detail=True)
        if d["image"] and self.proxy is not None:
            self.image_renderer.set_image(self.proxy, size)  # which drops its detail
            self._backdrops[False].set_picture(self.proxy, size)
            d.update(mesh=True, image_detail=True)
        if d["vacated"] and self.proxy is not None:
            self._backdrops[True].set_picture(self.vacated, size)
            d["vacated_detail"] = True
        if self.mask_rgba is not None and (d["mask"] or d["mesh"] or d["vertices"]):
            self._upload_mask(d["mask"], size)
        if d["mesh"] and self.mesh is not None and self.proxy is not None:
            self.image_renderer.set_mesh(self.mesh.rest, self.mesh.triangles, self.vertices)
            d["vertices"] = False
        if d["vertices"] and self.mesh is not None and self.vertices is not None:
            self.image_renderer.update_positions(self.vertices)
        if (d["image_detail"] or d["vacated_detail"]) and self.proxy is not None:
            self._upload_detail(d["image_detail"], d["vacated_detail"])
        for key in d:
            d[key] = False

    def _upload_mask(self, new_image: bool, size: tuple[int, int]) -> None:
        """Lay the masks' overlay on the grid shown (the live result), or on the image
        while no grid is."""
        if new_image:
            self.mask_renderer.set_image(self.mask_rgba, size)
        on_grid = self.mode == "resize" and self.mesh is not None and self.vertices is not None
        key = id(self.mesh) if on_grid else None
        if new_image or key != self._mask_geometry:
            if on_grid:
                self.mask_renderer.set_mesh(self.mesh.rest, self.mesh.triangles, self.vertices)
            else:
                w, h = size
                rect = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
                self.mask_renderer.set_mesh(rect, np.array([[0, 1, 2], [0, 2, 3]]))
            self._mask_geometry = key
        elif on_grid:
            self.mask_renderer.update_positions(self.vertices)

    def paintGL(self) -> None:  # noqa: N802 - Qt API
        if self.ctx is None:
            return
        t0 = time.perf_counter()
        ctx = self.ctx
        fbo = ctx.detect_framebuffer(self.defaultFramebufferObject())
        fbo.use()
        dpr = self.devicePixelRatio()
        w, h = int(self.width() * dpr), int(self.height() * dpr)
        ctx.viewport = (0, 0, w, h)
        ctx.clear(*BACKGROUND)
        if self.image is None:
            return
        self._upload()
        view = pixel_view(w, h, self.zoom * dpr, tuple(self.offset * dpr))
        self._set_filter()
        source = self.mode == "deform" or self.mesh is None
        self._last_view = ((w, h), view)
        if source and self.proxy is not None:
            vacated = self.showing_vacated and self.vacated is not None
            self._backdrops[vacated].copy_to(fbo, (w, h), view)
            other = self._backdrops[not vacated]
            if self._draw_ahead and other.picture is not None and other.stale((w, h), view):
                other.draw((w, h), view)  # the view rests: ready before a drag needs it
                fbo.use()
        self._draw_ahead = False
        if not source and not self._opaque and self.output_size is not None:
            draw_transparency(self.image_renderer, view, self.output_size, self.transparency)
        if self.mesh is not None:
            self.image_renderer.draw(view, blend=not self._opaque)
        if self.mode == "resize" and self.show_mask and self.mask_rgba is not None:
            self.mask_renderer.draw(view)
        self._draw_overlays(view)
        self._schedule_detail()
        self.frame_times.append(time.perf_counter())
        del self.frame_times[:-120]
        self.last_paint_ms = (time.perf_counter() - t0) * 1e3

    def _set_filter(self) -> None:
        """The mesh's filter: trilinear where the image is shrunk and the picture has
        settled; bilinear while the solver is still moving it (trilinear costs 1.5-2x in
        Mesa's software renderer). The cached background is always trilinear."""
        minify = (self.zoom < 0.99 or self.mode == "resize") and self.settled
        mode = moderngl.LINEAR_MIPMAP_LINEAR if minify else moderngl.LINEAR
        if self.image_renderer.texture is not None:
            self.image_renderer.texture.filter = (mode, moderngl.LINEAR)

    def _draw_overlays(self, view: np.ndarray) -> None:
        r = self.image_renderer
        if self.mesh is not None and self.vertices is not None:
            v, tris = self.vertices, self.mesh.triangles
            if self.show_saliency:
                sal = self.mesh.saliency
                if len(sal) * 2 == len(tris):  # quads: two triangles each
                    sal = np.concatenate([sal, sal])
                r.draw_flat(view, v[tris.ravel()], np.repeat(heat_colours(sal, 0.45), 3, axis=0),
                            moderngl.TRIANGLES)
            if len(self.flipped):  # hatched black and white: seen on any colour
                bad = tris[self.flipped].ravel()
                r.draw_flat(view, v[bad], np.tile([0.0, 0.0, 0.0, 0.85], (len(bad), 1)),
                            moderngl.TRIANGLES, hatch=True)
            if self.show_wireframe:
                e = self._edges.ravel()
                r.draw_flat(view, v[e], np.tile([1.0, 1.0, 1.0, 0.35], (len(e), 1)))
            if self.mode == "deform":
                b = self._boundary.ravel()
                r.draw_flat(view, v[b], np.tile([1.0, 0.85, 0.2, 0.9], (len(b), 1)))
                for pose, colour in self.onion:
                    if len(pose) == len(v):
                        r.draw_flat(view, pose[b], np.tile(colour, (len(b), 1)))
        if self.mode == "resize" and self.output_size:
            w, h = self.output_size
            frame = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
            r.draw_flat(view, frame, np.tile([1.0, 1.0, 1.0, 0.6], (4, 1)), moderngl.LINE_LOOP)
        if self.tool is not None:
            for points, colours, mode, size in self.tool.overlays():
                r.draw_flat(view, points, colours, mode, size)

    # --- input -----------------------------------------------------------------------
    def wheelEvent(self, event: QWheelEvent) -> None:  # noqa: N802 - Qt API
        steps = event.angleDelta().y() / 120.0
        if steps:
            self.zoom_by(1.15 ** steps, event.position())

    def mousePressEvent(self, event: QMouseEvent) -> None:  # noqa: N802 - Qt API
        self.requestActivate()
        if event.button() == Qt.MiddleButton or (event.button() == Qt.LeftButton and self._space):
            self._pan_from = event.position()
            self.setCursor(Qt.ClosedHandCursor)
            return
        if self.tool is not None and self.image is not None:
            self.tool.press(self.to_scene(event.position()), event)

    def mouseMoveEvent(self, event: QMouseEvent) -> None:  # noqa: N802 - Qt API
        if self._pan_from is not None:
            d = event.position() - self._pan_from
            self.offset = self.offset + [d.x(), d.y()]
            self._pan_from = event.position()
            self.update()
            return
        if self.tool is not None and self.image is not None:
            self.tool.move(self.to_scene(event.position()), event)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:  # noqa: N802 - Qt API
        if self._pan_from is not None:
            self._pan_from = None
            self.unsetCursor()
            return
        if self.tool is not None and self.image is not None:
            self.tool.release(self.to_scene(event.position()), event)
            if event.button() == Qt.RightButton:
                self.tool.context_menu(self.to_scene(event.position()),
                                       event.globalPosition().toPoint())

    def tabletEvent(self, event: QTabletEvent) -> None:  # noqa: N802 - Qt API
        """A pen: the tool takes it (the brush reads its pressure and eraser end), or Qt
        sends it again as a mouse event."""
        if event.type() == QEvent.TabletPress:
            self.requestActivate()
        taken = (self.tool is not None and self.image is not None and self._pan_from is None
                 and self.tool.tablet(self.to_scene(event.position()), event))
        event.setAccepted(bool(taken))

    def keyPressEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.key() == Qt.Key_Space and not event.isAutoRepeat():
            self._space = True
            return
        if self.tool is not None and self.tool.key(event):
            return
        if self.owner is not None and self._tab_out(event):
            return
        if self.owner is not None:
            pressed = QKeySequence(event.keyCombination())
            for act in self.owner.findChildren(QAction):
                if act.isEnabled() and pressed in act.shortcuts():
                    act.trigger()
                    return
        super().keyPressEvent(event)

    def _tab_out(self, event) -> bool:
        """Tab and Shift+Tab go on to the window's next or previous control: a window's
        keys never reach the widgets' focus chain, so Tab was a dead end on the canvas."""
        if event.key() not in (Qt.Key_Tab, Qt.Key_Backtab) or (
                event.modifiers() & ~Qt.ShiftModifier):
            return False
        forward = event.key() == Qt.Key_Tab and not event.modifiers() & Qt.ShiftModifier
        box = self.owner.canvas_box
        widget = box.nextInFocusChain() if forward else box.previousInFocusChain()
        while widget is not box:
            if (widget.focusPolicy() & Qt.TabFocus and widget.isVisible()
                    and widget.isEnabled() and widget.window() is box.window()):
                widget.setFocus(Qt.TabFocusReason if forward else Qt.BacktabFocusReason)
                return True
            widget = widget.nextInFocusChain() if forward else widget.previousInFocusChain()
        return False

    def keyReleaseEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.key() == Qt.Key_Space and not event.isAutoRepeat():
            self._space = False
            return
        super().keyReleaseEvent(event)

    def event(self, event) -> bool:  # noqa: D401 - Qt API
        """Accept dropped files (a window has no drop handlers of its own)."""
        if event.type() in (QEvent.DragEnter, QEvent.DragMove):
            if event.mimeData().hasUrls():
                event.acceptProposedAction()
                return True
        if event.type() == QEvent.Drop and self.on_drop is not None:
            files = [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
            if files:
                event.acceptProposedAction()
                self.on_drop(files[0])
                return True
        return super().event(event)

    def fps(self) -> float:
        """Frames drawn per second over the last second."""
        now = time.perf_counter()
        recent = [t for t in self.frame_times if now - t <= 1.0]
        return float(len(recent))

    # --- offscreen renders (export, compare) -------------------------------------------
    def render_mesh(self, image: np.ndarray, rest: np.ndarray, triangles: np.ndarray,
                    vertices: np.ndarray, size: tuple[int, int], background: np.ndarray | None,
                    samples: int = 4) -> np.ndarray:
        """Render a textured mesh offscreen in this window's context into an array, with
        a renderer of its own so that the shown picture is left alone."""
        self.makeCurrent()
        try:
            if self.ctx is None:
                raise RuntimeError(f"no OpenGL context ({self.gl_error or 'never shown'})")
            if self._spare is None:
                self._spare = MeshRenderer(self.ctx)
            if self._spare_image is not image:
                self._spare.set_image(image)
                self._spare_image, self._spare_mesh = image, None
            mesh = self._spare_mesh
            if mesh is None or mesh[0] is not rest or mesh[1] is not triangles:
                self._spare.set_mesh(rest, triangles, vertices)
                self._spare_mesh = (rest, triangles)
            else:
                self._spare.update_positions(vertices)
            return self._spare.render(size, background=background, samples=samples)
        finally:
            self.doneCurrent()

    def render_offscreen(self, size: tuple[int, int], background: np.ndarray | None,
                         samples: int = 4, vertices: np.ndarray | None = None) -> np.ndarray:
        """Render the shown mesh (at its shown vertices, or at ``vertices``) at ``size``
        (the image's or the output's) into an array."""
        if self.mesh is None or self.image is None:
            raise RuntimeError("there is no mesh to render")
        shown = self.vertices if vertices is None else vertices
        return self.render_mesh(self.image, self.mesh.rest, self.mesh.triangles, shown, size,
                                background, samples)

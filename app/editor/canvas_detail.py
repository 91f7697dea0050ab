"""The canvas's levels of detail: while zoomed in, a sharper copy of the part of the image
in view than the proxy, made in a worker thread once the view rests (:mod:`ebd.model.display`)."""
from __future__ import annotations

import numpy as np
from superqt.utils import create_worker

from ebd.model.display import (
    DETAIL_MARGIN,
    DetailRequest,
    detail_request,
    make_detail,
    vacated_detail,
)


def make_details(image: np.ndarray, request: DetailRequest, proxy: np.ndarray,
                  vacated: np.ndarray | None) -> tuple:
    """A level of detail of ``image`` and, with ``vacated``, of its inpainted background
    (run in a worker thread)."""
    part = make_detail(image, request)
    size = (image.shape[1], image.shape[0])
    filled = None if vacated is None else vacated_detail(part, request, size, proxy, vacated)
    return request, part, filled


class DetailLevels:
    """The level of detail of a canvas (a mixin of :class:`ebd.editor.canvas.Canvas`,
    whose detail attributes it keeps and whose backdrops and renderers it gives the
    detail drawn)."""

    def _upload_detail(self, image: bool, vacated: bool) -> None:
        """Give the mesh and the backdrops the detail drawn (or none): the image's
        backdrop shares the mesh's texture; the vacated one waits for its own part."""
        rect = None if self.detail is None else self.detail.rect
        image_part, vacated_part = self._detail_parts or (None, None)
        if image:
            self.image_renderer.set_detail(image_part, rect)
            self._backdrops[False].set_detail(self.image_renderer.detail, rect)
        if vacated:
            self._backdrops[True].set_detail(vacated_part, rect)

    def _schedule_detail(self) -> None:
        """Once the view (or the settled picture) rests, see whether it needs a (new)
        level of detail."""
        key = (self.zoom, tuple(self.offset), self.width(), self.height(),
               self.devicePixelRatio(), self.mode,
               self.shown_seq if self.settled else None)
        if key != self._detail_view:
            self._detail_view = key
            self._detail_timer.start()

    def _detail_need(self, margin: float) -> DetailRequest | None:
        """The level of detail the view needs, reaching ``margin`` of it beyond."""
        view = self.view_rect()
        zoom = self.zoom * self.devicePixelRatio()  # device pixels per scene pixel
        size = (self.image.shape[1], self.image.shape[0])
        sampled = None
        if self.mesh is not None and self.vertices is not None:
            # the image the mesh in view samples: its vertices' rest positions
            v = self.vertices
            x0, y0, x1, y1 = view
            seen = (v[:, 0] >= x0) & (v[:, 0] <= x1) & (v[:, 1] >= y0) & (v[:, 1] <= y1)
            if seen.any():
                rest = self.mesh.rest[seen]
                sampled = (*rest.min(axis=0), *rest.max(axis=0))
            if self.mode == "resize" and self.output_size:  # the view is of the output
                view = sampled or view
                zoom *= float(np.max(np.divide(self.output_size, size)))
        return detail_request(view, zoom, size, self.proxy_scale, sampled, margin)

    def _request_detail(self) -> None:
        """Once the view rests: draw the backdrop not shown ahead, and start making the
        level of detail the view needs (or drop the one drawn when the proxy is sharp
        enough there)."""
        if self.settled and self.mode == "deform" and self._last_view is not None and any(
                b.picture is not None and b.stale(*self._last_view)
                for b in self._backdrops.values()):
            self._draw_ahead = True
            self.update()
        if self.image is None or self.proxy_scale >= 1.0:
            return
        need = self._detail_need(0.0)
        if need is None:
            self._detail_pending = None
            if self.detail is not None:
                self.detail = self._detail_parts = None
                self._dirty.update(image_detail=True, vacated_detail=True)
                self.update()
            return
        if self._detail_pending is not None and self._detail_pending.serves(need):
            return
        if self.detail is not None and self.detail.serves(need):
            if not self._detail_refresh:
                return
            request = self.detail  # the same part, with its vacated background made again
        else:
            request = self._detail_need(DETAIL_MARGIN)
        self._detail_refresh = False
        self._detail_pending = request
        worker = create_worker(make_details, self.image, request, self.proxy, self.vacated,
                               _start_thread=False, _ignore_errors=True)
        worker.returned.connect(self._detail_arrived)
        keep = getattr(self.owner, "keep_job", None)
        if keep is not None:
            keep(worker)  # freed in this thread (see MainWindow.keep_job)
        worker.start()

    def _detail_arrived(self, made: tuple) -> None:
        if made[0] is not self._detail_pending:
            return  # an older request's, or the view no longer needs one
        self._detail_pending = None
        self._detail_made = made
        self.update()

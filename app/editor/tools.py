"""Mouse tools: draw and edit the contour, place and drag handles, paint the protect mask.

A tool receives events in image coordinates from the canvas, edits the
document's state, and records each gesture as one undo step. ``overlays()``
lists what it draws: ``(points, colours, primitive, point size)``.
"""
from __future__ import annotations

import moderngl
import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QMenu

from solver.trimesh import ContourError, point_in_polygon, validate_contour

HANDLE = (0.25, 0.8, 1.0, 1.0)
SELECTED = (1.0, 0.85, 0.1, 1.0)
OUTLINE = (0.0, 0.0, 0.0, 1.0)


def _pick(points, p: np.ndarray, radius: float) -> int | None:
    """The index of the point nearest to ``p`` if it lies within ``radius``."""
    if not len(points):
        return None
    d = np.linalg.norm(np.asarray(points, float) - p, axis=1)
    i = int(np.argmin(d))
    return i if d[i] <= radius else None


def _colours(colour, n: int) -> np.ndarray:
    return np.tile(np.asarray(colour, float), (n, 1))


class Tool:
    """Base tool: does nothing; subclasses override what they handle."""

    def __init__(self, editor):
        self.editor = editor

    @property
    def doc(self):
        return self.editor.doc

    @property
    def canvas(self):
        return self.editor.canvas

    def press(self, p, event) -> None: ...
    def move(self, p, event) -> None: ...
    def release(self, p, event) -> None: ...

    def key(self, event) -> bool:
        return False

    def context_menu(self, p, global_pos) -> None: ...

    def overlays(self) -> list:
        return []


class ContourTool(Tool):
    """Click points (close on the first point or with Enter; Backspace removes the
    last), or drag a freehand lasso; once closed, drag a point to move it."""

    LASSO_STEP = 4.0  # screen px between lasso points

    def __init__(self, editor):
        super().__init__(editor)
        self.cursor: np.ndarray | None = None
        self._press: np.ndarray | None = None
        self._lasso: list | None = None
        self._moving: int | None = None
        self._before = None

    def _nearest_point(self, p) -> int | None:
        return _pick(self.doc.state.contour, p, self.canvas.pick_radius())

    def press(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        s = self.doc.state
        self._before = self.doc.snapshot()
        if s.closed:
            self._moving = self._nearest_point(p)
            return
        self._press = p

    def move(self, p, event) -> None:
        self.cursor = p
        s = self.doc.state
        if self._moving is not None:
            s.contour[self._moving] = (float(p[0]), float(p[1]))
        elif self._press is not None and event.buttons() & Qt.LeftButton:
            step = self.LASSO_STEP / self.canvas.zoom
            if self._lasso is None and np.linalg.norm(p - self._press) > step and not s.contour:
                self._lasso = [tuple(map(float, self._press))]
            if self._lasso is not None and np.linalg.norm(p - self._lasso[-1]) >= step:
                self._lasso.append((float(p[0]), float(p[1])))
        self.canvas.update()

    def release(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        s = self.doc.state
        if self._moving is not None:
            self._moving = None
            try:
                validate_contour(s.contour)
            except ContourError as exc:
                self.doc.set_state(self._before)
                self.editor.warn(f"Contour point not moved: {exc}")
                return
            self.doc.commit(self._before, "Move contour point")
            return
        if self._press is None:
            return
        self._press = None
        if self._lasso is not None:
            points, self._lasso = self._lasso, None
            if len(points) >= 3:
                self._close(points, "Draw lasso")
            return
        first = self._nearest_point(p) == 0
        if first and len(s.contour) >= 3:
            self._close(list(s.contour), "Close contour")
        else:
            s.contour.append((float(p[0]), float(p[1])))
            self.doc.commit(self._before, "Add contour point")

    def _close(self, points, text: str) -> None:
        try:
            poly = validate_contour(points)
        except ContourError as exc:
            self.doc.set_state(self._before)
            self.editor.warn(f"Contour refused: {exc}")
            return
        w, h = self.doc.size
        poly[:, 0] = np.clip(poly[:, 0], 0, w)
        poly[:, 1] = np.clip(poly[:, 1], 0, h)
        s = self.doc.state
        s.contour = [tuple(map(float, q)) for q in poly]
        s.closed = True
        # handles outside the new shape cannot stay
        keep = [i for i, r in enumerate(s.rest) if point_in_polygon(np.array([r]), poly)[0]]
        s.rest = [s.rest[i] for i in keep]
        s.targets = [s.targets[i] for i in keep]
        s.keyframes = [(f, tuple(t[i] for i in keep)) for f, t in s.keyframes]
        self.doc.commit(self._before, text)
        self.editor.tool_done("contour")

    def key(self, event) -> bool:
        s = self.doc.state
        if event.key() in (Qt.Key_Return, Qt.Key_Enter) and not s.closed and len(s.contour) >= 3:
            self._before = self.doc.snapshot()
            self._close(list(s.contour), "Close contour")
            return True
        if event.key() == Qt.Key_Backspace and not s.closed and s.contour:
            before = self.doc.snapshot()
            s.contour.pop()
            self.doc.commit(before, "Remove contour point")
            return True
        if event.key() == Qt.Key_Escape and self._lasso is not None:
            self._lasso = self._press = None
            self.canvas.update()
            return True
        return False

    def overlays(self) -> list:
        s = self.doc.state
        pts = list(self._lasso or s.contour)
        if not pts:
            return []
        out = []
        line = np.asarray(pts, float)
        if not s.closed and self._lasso is None and self.cursor is not None:
            line = np.vstack([line, self.cursor])
        mode = moderngl.LINE_LOOP if s.closed else moderngl.LINE_STRIP
        out.append((line, _colours((0.3, 1.0, 0.4, 1.0), len(line)), mode, 1.0))
        if self._lasso is None:
            dots = np.asarray(pts, float)
            out.append((dots, _colours(OUTLINE, len(dots)), moderngl.POINTS, 8.0))
            out.append((dots, _colours((0.3, 1.0, 0.4, 1.0), len(dots)), moderngl.POINTS, 6.0))
        return out


class HandleTool(Tool):
    """Click inside the shape to add a handle; drag handles (Shift adds to the
    selection, a drag on empty space selects with a rubber band); Del deletes."""

    def __init__(self, editor):
        super().__init__(editor)
        self.selected: set[int] = set()
        self._drag_from: np.ndarray | None = None
        self._start_targets: np.ndarray | None = None
        self._band: tuple[np.ndarray, np.ndarray] | None = None
        self._before = None

    def handle_at(self, p) -> int | None:
        return _pick(self.doc.state.targets, p, self.canvas.pick_radius())

    def press(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        s = self.doc.state
        shift = bool(event.modifiers() & Qt.ShiftModifier)
        i = self.handle_at(p)
        self._before = self.doc.snapshot()
        if i is not None:
            if shift:
                self.selected ^= {i}
            elif i not in self.selected:
                self.selected = {i}
            self._drag_from = p
            self._start_targets = np.asarray(s.targets, float)
        else:
            rest = self.editor.rest_point(p)
            if rest is None or shift:
                self._band = (p, p)
                if not shift:
                    self.selected = set()
            else:
                if any(np.hypot(*(np.asarray(r) - rest)) < 1.0 for r in s.rest):
                    return  # a handle is already there
                s.rest.append(tuple(map(float, rest)))
                s.targets.append((float(p[0]), float(p[1])))
                # every keyframe gets the new handle where it was placed
                s.keyframes = [(f, tuple(t) + ((float(p[0]), float(p[1])),))
                               for f, t in s.keyframes]
                self.selected = {len(s.rest) - 1}
                self.doc.commit(self._before, "Add handle")
        self.canvas.update()

    def move(self, p, event) -> None:
        if self._drag_from is not None and self.selected:
            t = self._start_targets.copy()
            idx = sorted(self.selected)
            t[idx] += p - self._drag_from
            self.doc.state.targets = [tuple(map(float, q)) for q in t]
            self.editor.post_targets()
            if self.editor.mesh is None:  # otherwise the solver's frame repaints
                self.canvas.update()
        elif self._band is not None:
            self._band = (self._band[0], p)
            self.canvas.update()

    def release(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        if self._drag_from is not None:
            self._drag_from = None
            n = len(self.selected)
            self.doc.commit(self._before, "Move handle" if n == 1 else f"Move {n} handles")
        elif self._band is not None:
            a, b = self._band
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            t = np.asarray(self.doc.state.targets, float).reshape(-1, 2)
            inside = np.flatnonzero(((t >= lo) & (t <= hi)).all(axis=1))
            self.selected |= set(int(i) for i in inside)
            self._band = None
        self.canvas.update()

    def delete_selected(self) -> None:
        if not self.selected:
            return
        before = self.doc.snapshot()
        s = self.doc.state
        keep = [i for i in range(len(s.rest)) if i not in self.selected]
        n = len(self.selected)
        s.rest = [s.rest[i] for i in keep]
        s.targets = [s.targets[i] for i in keep]
        s.keyframes = [(f, tuple(t[i] for i in keep)) for f, t in s.keyframes]
        self.selected = set()
        self.doc.commit(before, "Delete handle" if n == 1 else f"Delete {n} handles")

    def key(self, event) -> bool:
        if event.key() in (Qt.Key_Delete, Qt.Key_Backspace):
            self.delete_selected()
            return True
        if event.key() == Qt.Key_A and event.modifiers() & Qt.ControlModifier:
            self.selected = set(range(len(self.doc.state.targets)))
            self.canvas.update()
            return True
        return False

    def context_menu(self, p, global_pos) -> None:
        i = self.handle_at(p)
        if i is None:
            return
        if i not in self.selected:
            self.selected = {i}
        menu = QMenu(self.editor)
        n = len(self.selected)
        menu.addAction("Delete handle" if n == 1 else f"Delete {n} handles", self.delete_selected)
        menu.exec(global_pos)

    def overlays(self) -> list:
        out = []
        t = np.asarray(self.doc.state.targets, float).reshape(-1, 2)
        mesh, shown = self.editor.mesh, self.canvas.vertices
        if mesh is not None and shown is not None and len(mesh.handles) == len(t):
            t = shown[mesh.handles]  # where the shown picture has them
        if len(t):
            cols = np.array([SELECTED if i in self.selected else HANDLE for i in range(len(t))])
            out.append((t, _colours(OUTLINE, len(t)), moderngl.POINTS, 13.0))
            out.append((t, cols, moderngl.POINTS, 9.0))
        if self._band is not None:
            (x0, y0), (x1, y1) = self._band
            rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            out.append((rect, _colours((1, 1, 1, 0.8), 4), moderngl.LINE_LOOP, 1.0))
        return out


class BrushTool(Tool):
    """Paint the protect mask (left button) or erase it (right button) on the source image."""

    def __init__(self, editor):
        super().__init__(editor)
        self.radius = 24.0
        self.cursor: np.ndarray | None = None
        self._value: bool | None = None
        self._last: np.ndarray | None = None
        self._before = None

    def press(self, p, event) -> None:
        if event.button() not in (Qt.LeftButton, Qt.RightButton):
            return
        self._before = self.doc.snapshot()
        s = self.doc.state
        if s.protect is None:
            w, h = self.doc.size
            s.protect = np.zeros((h, w), dtype=bool)
        self._value = event.button() == Qt.LeftButton
        self._last = p
        self._stamp(p, p)

    def move(self, p, event) -> None:
        self.cursor = p
        if self._value is not None:
            self._stamp(self._last, p)
            self._last = p
        self.canvas.update()

    def release(self, p, event) -> None:
        if self._value is None:
            return
        erase = not self._value
        self._value = None
        self.doc.commit(self._before, "Erase protection" if erase else "Paint protection")

    def _stamp(self, a, b) -> None:
        """Set the mask along the segment a-b with the brush's radius."""
        mask = self.doc.state.protect
        h, w = mask.shape
        r = self.radius
        lo = np.floor(np.minimum(a, b) - r).astype(int)
        hi = np.ceil(np.maximum(a, b) + r).astype(int)
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], w), min(hi[1], h)
        if x0 >= x1 or y0 >= y1:
            return
        ys, xs = np.mgrid[y0:y1, x0:x1]
        px = np.stack([xs + 0.5, ys + 0.5], axis=-1)
        ab = b - a
        t = np.clip(((px - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
        d = np.linalg.norm(px - (a + t[..., None] * ab), axis=-1)
        mask[y0:y1, x0:x1][d <= r] = self._value
        self.canvas.set_mask(mask)

    def overlays(self) -> list:
        if self.cursor is None:
            return []
        a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        ring = self.cursor + self.radius * np.stack([np.cos(a), np.sin(a)], axis=1)
        return [(ring, _colours((1, 1, 1, 0.9), len(ring)), moderngl.LINE_LOOP, 1.0)]

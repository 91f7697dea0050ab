"""Mouse tools: draw and edit the contour, select an object for GrabCut, place and drag
handles (the brush that paints the resize masks is :mod:`ebd.editor.brush`).

A tool receives events in image coordinates from the canvas, decides with the
Qt-free geometry of :mod:`ebd.edits`, edits the document's state through its
methods, and records each gesture as one undo step. ``overlays()``
lists what it draws: ``(points, colours, primitive, point size)``.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import moderngl
import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QMenu

from ebd.editor.bone_overlay import RESTING_BONE, bone_overlays
from ebd.project.edits import EditError
from ebd.project.picking import (
    band_selection,
    click_selection,
    contour_click,
    extend_lasso,
    pick,
)

HANDLE = (0.25, 0.8, 1.0, 1.0)
RESTING_HANDLE = (0.25, 0.8, 1.0, 0.55)  # under another tool
SELECTED = (1.0, 0.85, 0.1, 1.0)
OUTLINE = (0.0, 0.0, 0.0, 1.0)


def screen_angle(centre: np.ndarray, p: np.ndarray) -> float:
    """The direction from ``centre`` to ``p`` in degrees, counter-clockwise on screen
    (y points down)."""
    d = np.asarray(p, float) - centre
    return float(np.degrees(np.arctan2(-d[1], d[0])))


def colours(colour, n: int) -> np.ndarray:
    return np.tile(np.asarray(colour, float), (n, 1))



@runtime_checkable
class ToolHost(Protocol):
    """What the tools use of the editor (the main window; a fake in the tests)."""

    doc: Any  # the Document: its state, snapshot() and commit()
    canvas: Any  # the Canvas: zoom, pick_radius(), vertices, mesh, update(), set_mask()
    mesh: Any  # the mesh on screen (a MeshReady), or None

    def warn(self, text: str) -> None: ...
    def note(self, text: str) -> None: ...
    def tool_done(self, key: str) -> None: ...
    def set_tool(self, key: str) -> None: ...
    def sync(self) -> bool: ...
    def post_targets(self) -> None: ...
    def rest_point(self, p: np.ndarray) -> np.ndarray | None: ...
    def object_under(self, p: np.ndarray) -> int | None: ...
    def vertex_taken(self, rest: np.ndarray, ignore: int | None = None) -> bool: ...
    def shown_part(self) -> tuple[np.ndarray, np.ndarray] | None: ...
    def select_object(self, index: int) -> None: ...
    def grabcut_object(self, rect=None, lasso=None) -> None: ...
    def move_in_depth(self, step: float) -> None: ...


def shown_targets(editor: ToolHost) -> np.ndarray:
    """The active object's handles (N, 2), where the shown picture has them."""
    t = np.asarray(editor.doc.state.targets, float).reshape(-1, 2)
    shown = editor.shown_part()
    return shown[0][shown[1]] if shown is not None and len(shown[1]) == len(t) else t


def resting_handles(editor: ToolHost) -> list:
    """The active object's handles, dimmed, for a tool other than the handles' (the bones'
    shows where they are: a handle on a bone is moved off it with the handle tool)."""
    t = shown_targets(editor)
    return [(t, colours(OUTLINE, len(t)), moderngl.POINTS, 11.0),
            (t, colours(RESTING_HANDLE, len(t)), moderngl.POINTS, 7.0)] if len(t) else []


class Tool:
    """Base tool: does nothing; subclasses override what they handle."""

    def __init__(self, editor: ToolHost):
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

    def tablet(self, p, event) -> bool:
        """A pen's event; False: Qt sends it again as a mouse event."""
        return False

    def context_menu(self, p, global_pos) -> None: ...

    def overlays(self) -> list:
        return []


class ContourTool(Tool):
    """Click points (close on the first point or with Enter; Backspace removes the
    last), or drag a freehand lasso; once closed, drag a point to move it."""

    LASSO_STEP = 4.0  # screen px between lasso points

    def __init__(self, editor: ToolHost):
        super().__init__(editor)
        self.cursor: np.ndarray | None = None
        self._press: np.ndarray | None = None
        self._lasso: list | None = None
        self._moving: int | None = None
        self._before = None

    def press(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        s = self.doc.state
        self._before = self.doc.snapshot()
        if s.closed:
            self._moving = pick(s.contour, p, self.canvas.pick_radius())
            return
        self._press = p

    def move(self, p, event) -> None:
        self.cursor = p
        s = self.doc.state
        if self._moving is not None:
            s.move_contour_point(self._moving, p)
        elif self._press is not None and event.buttons() & Qt.LeftButton:
            self._lasso = extend_lasso(self._lasso, self._press, p,
                                       self.LASSO_STEP / self.canvas.zoom, not s.contour)
        self.canvas.update()

    def release(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        s = self.doc.state
        if self._moving is not None:
            self._moving = None
            try:
                s.check_contour()
            except EditError as exc:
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
        if contour_click(s.contour, p, self.canvas.pick_radius()) == "close":
            self._close(list(s.contour), "Close contour")
        else:
            s.add_contour_point(p)
            self.doc.commit(self._before, "Add contour point")

    def _close(self, points, text: str) -> None:
        try:
            self.doc.state.close_contour(points, self.doc.size)
        except EditError as exc:
            self.editor.warn(f"Contour refused: {exc}")
            return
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
            s.remove_last_contour_point()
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
        out.append((line, colours((0.3, 1.0, 0.4, 1.0), len(line)), mode, 1.0))
        if self._lasso is None:
            for hole in s.holes:  # drawn like the contour, not edited point by point
                ring = np.asarray(hole, float)
                out.append((ring, colours((0.3, 1.0, 0.4, 1.0), len(ring)),
                            moderngl.LINE_LOOP, 1.0))
        if self._lasso is None:
            dots = np.asarray(pts, float)
            out.append((dots, colours(OUTLINE, len(dots)), moderngl.POINTS, 8.0))
            out.append((dots, colours((0.3, 1.0, 0.4, 1.0), len(dots)), moderngl.POINTS, 6.0))
        return out


class SelectTool(Tool):
    """Drag a rectangle around an object (or, with Shift, a lasso) for GrabCut to propose
    its outline (:meth:`ToolHost.grabcut_object`)."""

    LASSO_STEP = 4.0  # screen px between lasso points

    def __init__(self, editor: ToolHost):
        super().__init__(editor)
        self._press: np.ndarray | None = None
        self._corner: np.ndarray | None = None
        self._lasso: list | None = None

    def press(self, p, event) -> None:
        if event.button() == Qt.LeftButton:
            self._press, self._corner = p, p
            self._lasso = [tuple(p)] if event.modifiers() & Qt.ShiftModifier else None

    def move(self, p, event) -> None:
        if self._press is None:
            return
        self._corner = p
        if self._lasso is not None:
            self._lasso = extend_lasso(self._lasso, self._press, p,
                                       self.LASSO_STEP / self.canvas.zoom, True)
        self.canvas.update()

    def release(self, p, event) -> None:
        if event.button() != Qt.LeftButton or self._press is None:
            return
        press, lasso = self._press, self._lasso
        self._press = self._corner = self._lasso = None
        self.canvas.update()
        if lasso is not None and len(lasso) >= 3:
            self.editor.grabcut_object(lasso=np.asarray(lasso, float))
        elif lasso is None:
            self.editor.grabcut_object(rect=(*press, *p))

    def key(self, event) -> bool:
        if event.key() == Qt.Key_Escape and self._press is not None:
            self._press = self._corner = self._lasso = None
            self.canvas.update()
            return True
        return False

    def overlays(self) -> list:
        if self._lasso is not None:
            line = np.asarray(self._lasso, float)
        elif self._press is not None:
            (x0, y0), (x1, y1) = self._press, self._corner
            line = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        else:
            return []
        return [(line, colours((1, 1, 1, 0.9), len(line)), moderngl.LINE_LOOP, 1.0)]


class HandleTool(Tool):
    """Click inside the shape to add a handle (inside another object: edit that one);
    drag handles (Shift adds to the selection, a drag on empty space selects with a
    rubber band); Ctrl-drag a handle to pin another point of the shape with it; drag
    the ring around a selected handle (or Alt-drag around a handle) to fix the rotation
    there; Del deletes."""

    #: Length (screen px) of the tick that shows a handle's fixed angle.
    TICK = 16.0
    #: The rotation ring's radius around a selected handle, and how near it a press
    #: takes it (screen px).
    RING, RING_GRIP = 32.0, 6.0

    def __init__(self, editor: ToolHost):
        super().__init__(editor)
        self._selected: frozenset[int] = frozenset()
        #: called with the selection whenever it changes (the panel's angle field)
        self.selection_changed: list[Callable[[frozenset[int]], None]] = []
        self._drag_from: np.ndarray | None = None
        self._start_targets: list | None = None
        self._band: tuple[np.ndarray, np.ndarray] | None = None
        self._repin: int | None = None  # the handle a Ctrl-drag moves over the shape
        #: the handle a drag turns, its angle, the mouse's angle and the centre of both
        self._turn: tuple[int, float, float, np.ndarray] | None = None
        self._ring_press: np.ndarray | None = None  # a press on the ring not yet turned
        self._over_ring = False  # the mouse rests on the ring
        self._before = None

    @property
    def selected(self) -> frozenset[int]:
        """The selected handles' indices in the active object."""
        return self._selected

    @selected.setter
    def selected(self, indices) -> None:
        indices = frozenset(indices)
        if indices != self._selected:
            self._selected = indices
            for listener in self.selection_changed:
                listener(indices)

    def handle_at(self, p) -> int | None:
        """The handle drawn under ``p`` (where the shown picture has it: a handle held by a
        mesh vertex beside its point is drawn, and taken, at that vertex), else the one
        whose own point is there."""
        radius = self.canvas.pick_radius()
        drawn = pick(shown_targets(self.editor), p, radius)
        return drawn if drawn is not None else pick(self.doc.state.targets, p, radius)

    def ring_at(self, p) -> int | None:
        """The handle whose rotation ring lies under ``p`` (the one selected handle's)."""
        if len(self.selected) != 1:
            return None
        i = next(iter(self.selected))
        shown = shown_targets(self.editor)
        if i >= len(shown):
            return None
        gap = np.linalg.norm(np.subtract(p, shown[i])) * self.canvas.zoom
        return i if abs(gap - self.RING) <= self.RING_GRIP else None

    def _start_turn(self, i: int, p) -> None:
        """Turn handle ``i`` with the mouse, from its angle and the press at ``p``, around
        the handle as drawn."""
        self.selected = {i}
        start = self.doc.state.angles[i] or 0.0
        centre = shown_targets(self.editor)[i]
        self._turn = (i, start, screen_angle(centre, p), centre)

    def press(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        s = self.doc.state
        shift = bool(event.modifiers() & Qt.ShiftModifier)
        i = self.handle_at(p)
        ring = self.ring_at(p) if i is None else None
        self._before = self.doc.snapshot()
        if i is not None and event.modifiers() & Qt.AltModifier:
            self._start_turn(i, p)
        elif ring is not None:
            self._start_turn(ring, p)
            self._ring_press = np.asarray(p, float)
        elif i is not None and event.modifiers() & Qt.ControlModifier:
            self.selected, self._repin = {i}, i
        elif i is not None:
            self.selected = click_selection(self.selected, i, shift)
            self._drag_from = p
            self._start_targets = list(s.targets)
        else:
            under = self.editor.object_under(p)
            if under is not None and under != s.active and not shift:
                self.editor.select_object(under)
                return
            rest = self.editor.rest_point(p)
            if rest is None or shift:
                self._band = (p, p)
                if not shift:
                    self.selected = set()
            else:
                self._add_handle(rest, p)
        self.canvas.update()

    def _add_handle(self, rest: np.ndarray, p) -> None:
        """A new handle at the rest point ``rest`` (under ``p``), selected, as one undo
        step; a note where a handle already holds the mesh there."""
        if self.editor.vertex_taken(rest):
            self.editor.note("A handle already holds the mesh there: add it further away, "
                             "or make the mesh finer")
            return
        try:
            self.selected = {self.doc.state.add_handle(rest, p)}
        except EditError:
            return  # a handle is already there
        self.doc.commit(self._before, "Add handle")

    def move(self, p, event) -> None:
        if self._turn is not None:
            i, angle, last, centre = self._turn
            s = self.doc.state
            now = screen_angle(centre, p)
            if now != last:
                self._ring_press = None  # a turn, not a click
            angle += (now - last + 180.0) % 360.0 - 180.0  # round and round: whole turns add
            self._turn = (i, angle, now, centre)
            s.set_angle(i, round(angle, 1))
            self.editor.sync()  # the same mesh and handles: new local-step targets
            self.canvas.update()
        elif self._repin is not None:
            rest = self.editor.rest_point(p)
            if rest is not None and not self.editor.vertex_taken(rest, self._repin):
                try:
                    self.doc.state.repin_handle(self._repin, rest, p)
                except EditError:
                    return  # another handle is there
                self.editor.sync()  # the same mesh: the solver attaches it at once
                self.canvas.update()
        elif self._drag_from is not None and self.selected:
            self.doc.state.drag_handles(self._start_targets, self.selected, p - self._drag_from)
            self.editor.post_targets()
            if self.editor.mesh is None:  # otherwise the solver's frame repaints
                self.canvas.update()
        elif self._band is not None:
            self._band = (self._band[0], p)
            self.canvas.update()
        elif (self.ring_at(p) is not None) != self._over_ring:  # the ring lights up
            self._over_ring = not self._over_ring
            self.canvas.update()

    def release(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        if self._turn is not None and self._ring_press is not None:
            # a click on the ring that turned nothing adds a handle, as one beside it does
            self._turn, press, self._ring_press = None, self._ring_press, None
            rest = self.editor.rest_point(press)
            if rest is not None:
                self._add_handle(rest, press)
        elif self._turn is not None:
            self._turn = None
            self.doc.commit_pose(self._before, "Turn handle")
        elif self._repin is not None:
            self._repin = None
            self.doc.commit(self._before, "Re-pin handle")
        elif self._drag_from is not None:
            self._drag_from = None
            n = len(self.selected)
            self.doc.commit_pose(self._before,
                                 "Move handle" if n == 1 else f"Move {n} handles")
        elif self._band is not None:
            self.selected |= band_selection(shown_targets(self.editor), *self._band)
            self._band = None
        self.canvas.update()

    def delete_selected(self) -> None:
        if not self.selected:
            return
        before = self.doc.snapshot()
        n = len(self.selected)
        self.doc.state.remove_handles(self.selected)
        self.selected = frozenset()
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
        menu = QMenu(self.editor)  # the window
        n = len(self.selected)
        menu.addAction("Delete handle" if n == 1 else f"Delete {n} handles", self.delete_selected)
        menu.addAction("Bring Forward", lambda: self.editor.move_in_depth(1.0))
        menu.addAction("Send Backward", lambda: self.editor.move_in_depth(-1.0))
        if self.doc.state.angles[i] is not None:
            menu.addAction("Free Rotation", lambda: self.free_rotation(i))
        menu.exec(global_pos)

    def free_rotation(self, i: int) -> None:
        """Let the triangles around handle ``i`` turn freely again."""
        before = self.doc.snapshot()
        self.doc.state.set_angle(i, None)
        self.doc.commit(before, "Free rotation")

    def overlays(self) -> list:
        s = self.doc.state
        out = bone_overlays(s.objects[s.active].bones, colour=RESTING_BONE)
        t = shown_targets(self.editor)
        if len(t):
            cols = np.array([SELECTED if i in self.selected else HANDLE for i in range(len(t))])
            out.append((t, colours(OUTLINE, len(t)), moderngl.POINTS, 13.0))
            out.append((t, cols, moderngl.POINTS, 9.0))
            fixed = [i for i, a in enumerate(s.angles) if a is not None]
            if fixed:  # a tick along each fixed angle (counter-clockwise on screen)
                a = np.radians([s.angles[i] for i in fixed])
                tip = t[fixed] + self.TICK / self.canvas.zoom * np.stack(
                    [np.cos(a), -np.sin(a)], axis=1)
                ticks = np.stack([t[fixed], tip], axis=1).reshape(-1, 2)
                out.append((ticks, colours(SELECTED, len(ticks)), moderngl.LINES, 1.0))
            if len(self.selected) == 1 and next(iter(self.selected)) < len(t):
                out.extend(self._ring(t[next(iter(self.selected))]))
        if self._band is not None:
            (x0, y0), (x1, y1) = self._band
            rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            out.append((rect, colours((1, 1, 1, 0.8), 4), moderngl.LINE_LOOP, 1.0))
        return out

    def _ring(self, centre: np.ndarray) -> list:
        """The rotation ring around the selected handle at ``centre`` (white under the
        mouse or while it turns), with a knob at its fixed angle."""
        i = next(iter(self.selected))
        r = self.RING / self.canvas.zoom
        a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
        ring = centre + r * np.stack([np.cos(a), np.sin(a)], axis=1)
        edge = centre + (r + 1.0 / self.canvas.zoom) * (ring - centre) / r
        lit = self._over_ring or self._turn is not None
        colour = (1.0, 1.0, 1.0, 1.0) if lit else SELECTED
        out = [(edge, colours(OUTLINE, len(edge)), moderngl.LINE_LOOP, 1.0),
               (ring, colours(colour, len(ring)), moderngl.LINE_LOOP, 1.0)]
        angle = self.doc.state.angles[i]
        if angle is not None:
            knob = centre + r * np.array([[np.cos(np.radians(angle)), -np.sin(np.radians(angle))]])
            out += [(knob, colours(OUTLINE, 1), moderngl.POINTS, 9.0),
                    (knob, colours(colour, 1), moderngl.POINTS, 6.0)]
        return out

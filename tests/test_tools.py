"""The mouse tools driven by fake events, with a fake canvas and document (no window, no GL)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PySide6.QtCore import QEvent, Qt
from PySide6.QtGui import QPointingDevice

from ebd.editor.brush import BrushTool
from ebd.editor.tools import ContourTool, HandleTool, SelectTool, ToolHost
from ebd.project.edits import EditState

CUP = [(180.0, 80.0), (420.0, 80.0), (470.0, 180.0), (430.0, 330.0), (200.0, 330.0),
       (150.0, 200.0)]


@dataclass
class FakeEvent:
    """What the tools read from a mouse or key event."""

    pressed: Qt.MouseButton = Qt.LeftButton
    held: Qt.MouseButton = Qt.LeftButton
    mods: Qt.KeyboardModifier = Qt.NoModifier
    code: int = 0

    def button(self):
        return self.pressed

    def buttons(self):
        return self.held

    def modifiers(self):
        return self.mods

    def key(self):
        return self.code


class FakeCanvas:
    zoom = 1.0
    vertices = None
    mesh = None
    output_size = None

    def pick_radius(self) -> float:
        return 8.0

    def update(self) -> None: ...

    def set_mask(self, mask, keep=None) -> None:
        self.mask, self.keep = mask, keep


@dataclass
class FakeDoc:
    """A document that records its undo steps."""

    state: EditState = field(default_factory=EditState)
    size: tuple[int, int] = (600, 400)
    steps: list = field(default_factory=list)

    def snapshot(self) -> EditState:
        return self.state.copy()

    def commit(self, before: EditState, text: str, merge_id: int = -1) -> bool:
        self.steps.append((before, text))
        return True

    def commit_pose(self, before: EditState, text: str) -> bool:
        return self.commit(before, text)  # auto-key off

    def set_state(self, state: EditState) -> None:
        self.state = state.copy()


class FakeEditor:
    def __init__(self, state: EditState | None = None):
        self.doc, self.canvas, self.mesh = FakeDoc(state or EditState()), FakeCanvas(), None
        self.warnings: list[str] = []
        self.notes: list[str] = []
        self.taken: list[tuple[float, float]] = []  # rest points whose vertex has a handle
        self.synced = 0
        self.done: list[str] = []
        self.grabcuts: list = []

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def note(self, text: str) -> None:
        self.notes.append(text)

    def vertex_taken(self, rest, ignore=None) -> bool:
        return any(np.hypot(*(np.asarray(rest) - r)) < 5.0 for r in self.taken)

    def sync(self) -> None:
        self.synced += 1

    def tool_done(self, key: str) -> None:
        self.done.append(key)

    def post_targets(self) -> None: ...

    def rest_point(self, p):
        return np.asarray(p, float) if self.doc.state.inside(p) else None

    def object_under(self, p):
        return self.doc.state.object_at(p)

    def select_object(self, index: int) -> None:
        self.doc.state.select_object(index)

    def shown_part(self):
        return None

    def set_tool(self, key: str) -> None:
        self.done.append(f"set {key}")

    def grabcut_object(self, rect=None, lasso=None) -> None:
        self.grabcuts.append((rect, lasso))

    def move_in_depth(self, step: float) -> None: ...


def click(tool, p, **kw) -> None:
    p = np.asarray(p, float)
    tool.press(p, FakeEvent(**kw))
    tool.release(p, FakeEvent(**kw))


def drag(tool, a, b, **kw) -> None:
    tool.press(np.asarray(a, float), FakeEvent(**kw))
    tool.move(np.asarray(b, float), FakeEvent(**kw))
    tool.release(np.asarray(b, float), FakeEvent(**kw))


def test_the_tools_talk_to_a_fake_through_the_tool_host_interface():
    """The fake is a ToolHost, and the select tool's rectangle reaches it as a GrabCut."""
    editor = FakeEditor()
    assert isinstance(editor, ToolHost)
    tool = SelectTool(editor)
    drag(tool, (10, 20), (200, 150))
    assert editor.grabcuts == [((10.0, 20.0, 200.0, 150.0), None)]


def test_clicks_draw_and_close_a_contour():
    editor = FakeEditor()
    tool = ContourTool(editor)
    for p in CUP:
        click(tool, p)
    click(tool, (182, 83))  # near the first point: closes
    s = editor.doc.state
    assert s.closed and s.contour == CUP and editor.done == ["contour"]
    assert [text for _, text in editor.doc.steps] == ["Add contour point"] * 6 + ["Close contour"]


def test_a_refused_contour_warns_and_changes_nothing():
    editor = FakeEditor()
    tool = ContourTool(editor)
    for p in [(100, 100), (300, 100), (120, 300), (300, 260)]:  # a bow tie
        click(tool, p)
    assert tool.key(FakeEvent(code=Qt.Key_Return))
    assert not editor.doc.state.closed and "intersects itself" in editor.warnings[0]


def test_a_contour_point_dragged_across_goes_back():
    editor = FakeEditor(EditState.single(contour=list(CUP), closed=True))
    tool = ContourTool(editor)
    drag(tool, CUP[1], (170, 380))  # over the opposite side
    assert editor.doc.state.contour == CUP and editor.warnings
    drag(tool, CUP[1], (425, 70))
    assert editor.doc.state.contour[1] == (425.0, 70.0)


def test_handles_are_added_selected_dragged_and_deleted():
    editor = FakeEditor(EditState.single(contour=list(CUP), closed=True))
    tool = HandleTool(editor)
    for p in [(250, 200), (300, 200), (400, 220)]:
        click(tool, p)
    s = editor.doc.state
    assert s.rest == [(250.0, 200.0), (300.0, 200.0), (400.0, 220.0)] and tool.selected == {2}
    click(tool, (250, 200))
    click(tool, (300, 200), mods=Qt.ShiftModifier)
    assert tool.selected == {0, 1}
    drag(tool, (250, 200), (260, 190))
    assert np.allclose(editor.doc.state.targets, [(260, 190), (310, 190), (400, 220)])
    drag(tool, (10, 10), (420, 240))  # a rubber band from outside the shape
    assert tool.selected == {0, 1, 2}
    tool.key(FakeEvent(code=Qt.Key_Delete))
    assert editor.doc.state.rest == [] and editor.doc.steps[-1][1] == "Delete 3 handles"


def test_no_handle_is_added_on_a_vertex_that_has_one():
    editor = FakeEditor(EditState.single(contour=list(CUP), closed=True))
    editor.taken = [(250.0, 200.0)]
    tool = HandleTool(editor)
    click(tool, (252, 201))
    assert editor.doc.state.rest == [] and editor.doc.steps == []
    assert "already holds the mesh" in editor.notes[-1]
    click(tool, (300, 200))
    assert editor.doc.state.rest == [(300.0, 200.0)]


def test_a_ctrl_drag_pins_another_point_of_the_shape_with_the_handle():
    editor = FakeEditor(EditState.single(contour=list(CUP), closed=True))
    tool = HandleTool(editor)
    click(tool, (250, 200))
    click(tool, (350, 200))
    s = editor.doc.state
    s.targets[1] = (360.0, 190.0)  # posed
    drag(tool, (360, 190), (380, 250), mods=Qt.ControlModifier)
    assert s.rest[1] == (380.0, 250.0) and s.targets[1] == (380.0, 250.0)
    assert s.rest[0] == s.targets[0] == (250.0, 200.0) and editor.synced == 1
    assert editor.doc.steps[-1][1] == "Re-pin handle"
    editor.taken = [(250.0, 200.0)]  # the first handle's vertex
    drag(tool, (380, 250), (253, 201), mods=Qt.ControlModifier)
    assert s.rest[1] == (380.0, 250.0)


def test_a_brush_stroke_paints_and_erases():
    editor = FakeEditor()
    tool = BrushTool(editor)
    tool.radius = 10.0
    drag(tool, (100, 100), (200, 100))
    mask = editor.doc.state.protect
    assert mask[100, 150] and not mask[130, 150] and editor.canvas.mask is mask
    drag(tool, (150, 100), (150, 100), pressed=Qt.RightButton, held=Qt.RightButton)
    assert not editor.doc.state.protect[100, 150] and editor.doc.state.protect[100, 110]
    assert mask[100, 150]  # the first stroke's array, which a solver may hold, is untouched
    assert [text for _, text in editor.doc.steps] == ["Paint protection", "Erase protection"]


@dataclass
class FakePen:
    """What the brush reads from a tablet event."""

    kind: QEvent.Type
    pressure_: float = 1.0
    pressed: Qt.MouseButton = Qt.LeftButton
    pointer: QPointingDevice.PointerType = QPointingDevice.PointerType.Pen

    def type(self):
        return self.kind

    def button(self):
        return self.pressed

    def pressure(self):
        return self.pressure_

    def pointerType(self):  # noqa: N802 - Qt's name
        return self.pointer


def test_a_pen_stroke_and_a_mouse_stroke_do_not_mix():
    """A pen press during a mouse stroke is absorbed (the mouse's goes on); a barrel
    button is left to come again as a mouse event; mouse events during a pen stroke are
    the pen's own, sent again by Qt, and ignored."""
    editor = FakeEditor()
    tool = BrushTool(editor)
    tool.radius, tool.hardness = 10.0, 1.0
    tool.press(np.array([100.0, 100.0]), FakeEvent())
    assert tool.tablet(np.array([300.0, 300.0]), FakePen(QEvent.TabletPress))
    assert not tool.tablet(np.array([300.0, 300.0]), FakePen(QEvent.TabletMove))
    tool.release(np.array([100.0, 100.0]), FakeEvent())
    assert len(editor.doc.steps) == 1 and not editor.doc.state.protect[300, 300]
    assert not tool.tablet(np.array([50.0, 50.0]),
                           FakePen(QEvent.TabletPress, pressed=Qt.RightButton))
    assert tool.tablet(np.array([200.0, 200.0]), FakePen(QEvent.TabletPress, 0.5))
    tool.press(np.array([200.0, 200.0]), FakeEvent())
    tool.move(np.array([200.0, 260.0]), FakeEvent())
    assert tool.tablet(np.array([260.0, 200.0]), FakePen(QEvent.TabletMove, 0.5))
    tool.release(np.array([200.0, 260.0]), FakeEvent())
    assert tool.tablet(np.array([260.0, 200.0]), FakePen(QEvent.TabletRelease, 0.0))
    mask = editor.doc.state.protect
    assert mask[200, 255] and not mask[255, 200]  # the pen's path, not the mouse's
    assert mask[203, 200] and not mask[207, 200]  # half the radius at half the pressure
    assert len(editor.doc.steps) == 2


def test_the_brush_paints_the_image_point_the_shown_grid_takes_from():
    """Over a result widened 2x, a stroke at output x paints image x / 2; keep-size
    strokes go to the keep mask."""
    from types import SimpleNamespace

    from ebd.solver.grid import make_grid

    editor = FakeEditor()
    grid = make_grid(600, 400, 50.0)
    editor.canvas.mesh = SimpleNamespace(rest=grid.rest, triangles=grid.triangles())
    editor.canvas.vertices = grid.rest * [2.0, 1.0]
    editor.canvas.output_size = (1200, 400)
    tool = BrushTool(editor)
    tool.radius, tool.hardness, tool.paints = 5.0, 1.0, "keep"
    drag(tool, (400, 200), (400, 200))
    keep = editor.doc.state.keep
    assert keep[200, 200] == 255 and keep[200, 400] == 0 and editor.doc.state.protect is None
    assert editor.canvas.keep is keep


def test_the_shortcut_sheet_lists_every_action_with_a_shortcut(qapp):
    from ebd.editor.actions import ACTIONS, shortcut_sheet

    sheet = shortcut_sheet()
    with_keys = [a for a in ACTIONS if a.shortcut]
    assert len(sheet) == len(with_keys) and all(keys for _, _, keys in sheet)
    assert [text for _, text, _ in sheet] == [a.text.replace("&", "") for a in with_keys]
    assert ("Edit", "Next Object", "O") in sheet

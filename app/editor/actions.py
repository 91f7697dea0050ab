"""The editor's actions as data: from :data:`ACTIONS` the menus, the toolbar and the
tips are made (:func:`build_actions`), and :func:`shortcut_sheet` lists the shortcuts.

An action's ``handler`` is a dotted path from the main window (``files.save``,
``canvas.fit``); one starting with ``@`` is an action or menu the window makes itself
(the undo stack's, a dock's, the recent files), placed here in its menu.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import reduce

from PySide6.QtGui import QAction, QActionGroup, QKeySequence
from PySide6.QtWidgets import QAbstractSpinBox, QApplication, QLineEdit, QMainWindow, QMenu
from superqt import QLabeledDoubleSlider

Key = str | QKeySequence.StandardKey


@dataclass(frozen=True)
class Action:
    """One entry of a menu: its id, text, menu (``/`` for a submenu) and what it calls."""

    id: str
    text: str
    menu: str
    handler: str
    shortcut: tuple[Key, ...] = ()
    tip: str = ""
    args: tuple = ()  # what the handler is called with (else a toggle's checked state)
    checkable: bool = False
    group: str = ""  # actions of one group exclude each other
    toolbar: bool = False
    separated: bool = False  # a separator before it (not at the top of a menu or toolbar)


ACTIONS: tuple[Action, ...] = (
    Action("open", "&Open…", "&File", "files.open_dialog", (QKeySequence.Open,)),
    Action("recent", "Open &Recent", "&File", "@recent"),
    Action("open_sample", "Open &Sample", "&File", "files.open_sample"),
    Action("save", "&Save Project", "&File", "files.save", (QKeySequence.Save,),
           separated=True),
    Action("save_as", "Save Project &As…", "&File", "files.save_as", (QKeySequence.SaveAs,)),
    Action("export_image", "&Export Image…", "&File", "exports.export_dialog", ("Ctrl+E",)),
    Action("export_animation", "Export &Animation…", "&File", "exports.export_animation_dialog",
           ("Ctrl+Shift+E",)),
    Action("quit", "&Quit", "&File", "close", (QKeySequence.Quit,), separated=True),
    Action("undo", "&Undo", "&Edit", "@undo", (QKeySequence.Undo,)),
    Action("redo", "&Redo", "&Edit", "@redo", ("Ctrl+Shift+Z", "Ctrl+Y")),
    Action("delete_handles", "&Delete Handles", "&Edit", "delete_handles",
           (QKeySequence.Delete,), separated=True),
    Action("clear_contour", "Clear &Contour", "&Edit", "objects.clear_contour"),
    Action("alpha", "Object from &Alpha", "&Edit", "objects.object_from_alpha",
           tip="Make the image's opaque region the object (its holes kept)"),
    Action("layers", "Objects from &Layers…", "&Edit", "objects.objects_from_layers",
           tip="Make some of a Photoshop file's layers the objects, over the others"),
    Action("reset_pose", "Reset &Pose", "&Edit", "objects.reset_pose", ("Ctrl+Shift+R",),
           tip="Put every handle back at its rest point"),
    Action("forward", "Bring &Forward", "&Edit", "objects.move_in_depth", ("Ctrl+]",),
           "The selected handles (or the whole object) nearer the viewer", (1.0,),
           separated=True),
    Action("backward", "Send &Backward", "&Edit", "objects.move_in_depth", ("Ctrl+[",),
           "The selected handles (or the whole object) further back", (-1.0,)),
    Action("new_object", "&New Object", "&Edit", "objects.new_object", ("Ctrl+Shift+N",),
           "Draw another object's contour", separated=True),
    Action("next_object", "Next &Object", "&Edit", "objects.next_object", ("O",),
           "Edit the next object (a click inside an object selects it too)"),
    Action("delete_object", "Delete Ob&ject", "&Edit", "objects.delete_object",
           ("Ctrl+Shift+Del",)),
    Action("escape", "Cancel / Put the Brush Down", "&Edit", "escape", ("Escape",),
           "Cancel the drag or lasso under way, or put the brush down, wherever the "
           "keyboard focus is", separated=True),
    Action("deform", "&Deform", "&Mode", "set_mode", ("Ctrl+1",),
           "Bend an outlined object by dragging handles", ("deform",),
           checkable=True, group="mode", toolbar=True),
    Action("resize", "&Resize", "&Mode", "set_mode", ("Ctrl+2",),
           "Change the picture's size; detail keeps its shape", ("resize",),
           checkable=True, group="mode", toolbar=True),
    Action("contour", "&Contour", "&Tools", "tool_action", ("C",),
           "Outline the object: click points around it, or drag a lasso", ("contour",),
           checkable=True, group="tool", toolbar=True, separated=True),
    Action("select", "&Select Object", "&Tools", "tool_action", ("G",),
           "Drag a rectangle around an object and let GrabCut outline it", ("select",),
           checkable=True, group="tool", toolbar=True),
    Action("handles", "&Handles", "&Tools", "tool_action", ("V",),
           "Click inside the object to add a handle; drag handles to bend it", ("handles",),
           checkable=True, group="tool", toolbar=True),
    Action("bones", "&Bones", "&Tools", "tool_action", ("J",),
           "Draw bones inside the object; drag a tail to turn a bone, Ctrl-drag a chain's "
           "end to pose it", ("bones",), checkable=True, group="tool", toolbar=True),
    Action("brush", "&Protect Brush", "&Tools", "tool_action", ("B",),
           "Paint the regions that must keep their shape when resizing", ("brush",),
           checkable=True, group="tool", toolbar=True),
    Action("protect_faces", "Protect &Faces", "&Tools", "params.protect_automatically",
           tip="Paint the faces found into the protect mask", args=("faces",),
           separated=True),
    Action("protect_skin", "Protect &Skin Tones", "&Tools", "params.protect_automatically",
           tip="Paint the skin-toned regions into the protect mask", args=("skin",)),
    Action("set_key", "Set &Keyframe", "&Animation", "keyframes.set_keyframe", ("K",),
           "Keep the handles' positions at this frame"),
    Action("delete_key", "&Delete Keyframe", "&Animation", "keyframes.delete_current_keyframe",
           ("Shift+K",)),
    Action("auto_key", "&Auto-Key", "&Animation", "@auto_key", ("Shift+A",)),
    Action("copy_pose", "&Copy Pose", "&Animation", "rig.copy_pose", ("Ctrl+Shift+C",)),
    Action("paste_pose", "Paste P&ose", "&Animation", "rig.paste_pose", ("Ctrl+Shift+V",)),
    Action("play", "&Play / Pause", "&Animation", "timeline.play.toggle", ("P",)),
    Action("next_frame", "&Next Frame", "&Animation", "keyframes.step_frame", ("Right",),
           args=(1,)),
    Action("previous_frame", "P&revious Frame", "&Animation", "keyframes.step_frame", ("Left",),
           args=(-1,)),
    Action("fit", "&Fit to Window", "&View", "canvas.fit", ("Ctrl+0",)),
    Action("zoom_in", "Zoom &In", "&View", "canvas.zoom_by", (QKeySequence.ZoomIn,),
           args=(1.25,)),
    Action("zoom_out", "Zoom &Out", "&View", "canvas.zoom_by", (QKeySequence.ZoomOut,),
           args=(0.8,)),
    Action("wireframe", "Mesh &Wireframe", "&View", "view.toggle_wireframe", ("W",),
           "Show the triangles the picture is bent with", checkable=True, toolbar=True,
           separated=True),
    Action("saliency", "&Saliency Heat Map", "&View", "view.toggle_saliency", ("H",),
           "Show how detailed each part of the image is (red: detailed, kept rigid)",
           checkable=True, toolbar=True),
    Action("protect_mask", "&Protect Mask", "&View", "view.toggle_mask", ("M",),
           "Show the painted protection over the resized picture", checkable=True),
    Action("parameters_dock", "Parameters", "&View", "@parameters_dock", separated=True),
    Action("energy_dock", "Energy per iteration", "&View", "@energy_dock"),
    Action("timeline_dock", "Timeline", "&View", "@timeline_dock"),
    Action("dope_dock", "Dope Sheet", "&View", "@dope_dock"),
    Action("curve_dock", "Curve Editor", "&View", "@curve_dock"),
    Action("toolbar", "Toolbar", "&View", "@toolbar"),
    Action("checkerboard", "&Checkerboard", "&View/Transparency &Backdrop", "view.set_backdrop",
           tip="Draw transparent pixels over a grey checkerboard", args=(None,),
           separated=True),
    Action("backdrop_colour", "C&olour…", "&View/Transparency &Backdrop", "view.pick_backdrop",
           tip="Draw transparent pixels over a colour of your choice"),
    Action("compare", "&Compare Methods…", "&View", "compare_methods", ("Ctrl+M",),
           "Every method on this image or object, side by side, with figures",
           separated=True),
    Action("shortcuts", "&Keyboard Shortcuts", "&Help", "help.show_shortcuts", ("F1",),
           "Every key and mouse gesture of the editor"),
    Action("about", "&About EBD editor", "&Help", "help.show_about"),
)

#: What the canvas does with keys and the mouse beyond the actions above: (what, how).
CANVAS_GESTURES: tuple[tuple[str, str], ...] = (
    ("Pan the view", "Space + drag, or the middle button"),
    ("Zoom about the pointer", "Mouse wheel"),
    ("Close the contour", "Enter, or a click on its first point"),
    ("Remove the last contour point", "Backspace"),
    ("Select several handles", "Shift + click, or drag a rubber band"),
    ("Turn a pinned handle", "Drag the ring around the selected handle, or Alt + drag"),
    ("Paint protection, erase it", "Left button, right button; a pen's tip, its eraser"),
    ("Draw a bone, a child bone", "Drag from head to tail; Shift + drag from a bone's tail"),
    ("Turn a bone, pose a chain (IK)", "Drag its tail; Ctrl + drag the chain's end"),
    ("Select, move, delete keys", "Click or box in the dope sheet, drag, Delete; Ctrl+C, "
                                  "Ctrl+V"),
)


def key_text(key: Key) -> str:
    """A shortcut as it reads on this platform."""
    return QKeySequence(key).toString(QKeySequence.NativeText)


def plain(text: str) -> str:
    """A menu text without its mnemonics."""
    return text.replace("&", "")


def keys_text(action: Action) -> str:
    """An action's shortcuts as they read here, joined by "or"."""
    return " or ".join(key_text(k) for k in action.shortcut)


def shortcut_sheet() -> list[tuple[str, str, str]]:
    """Every action with a shortcut: (menu, text, keys), in menu order."""
    return [(a.menu.replace("&", ""), plain(a.text), keys_text(a))
            for a in ACTIONS if a.shortcut]


def tooltip(action: Action) -> str:
    """An action's tooltip: its name and keys, then what it does, in words."""
    name = plain(action.text).removesuffix("…")
    head = f"{name} ({keys_text(action)})" if action.shortcut else name
    return f"{head}\n{action.tip}" if action.tip else head


def apply_typed_value() -> None:
    """Apply a number typed into the focused box and not yet entered (a box applies what
    is typed on Enter or when it loses the focus, and a shortcut or a menu leaves the
    focus where it is): Save, Export or Close then take it, as the box shows it."""
    widget = QApplication.focusWidget()
    if isinstance(widget, QAbstractSpinBox):
        widget.interpretText()
    elif (isinstance(widget, QLineEdit) and isinstance(widget.parent(), QLabeledDoubleSlider)
          and widget.hasAcceptableInput()):  # a labelled slider's number
        try:
            value = float(widget.text())
        except ValueError:  # a form Python does not read (a decimal comma): left to Enter
            return
        widget.parent().setValue(value)


def _handler(window: QMainWindow, action: Action):
    """What triggering ``action`` calls, after :func:`apply_typed_value`: its arguments,
    a toggle's checked state, or nothing."""
    target = reduce(getattr, action.handler.split("."), window)
    if action.args or not action.checkable:
        def run(_=False) -> None:
            apply_typed_value()
            target(*action.args)
    else:
        def run(checked: bool) -> None:
            apply_typed_value()
            target(checked)
    return run


def _make(window: QMainWindow, action: Action, made: dict[str, QAction | QMenu]
          ) -> QAction | QMenu:
    if action.handler.startswith("@"):
        item = made[action.handler[1:]]
        if isinstance(item, QAction) and action.shortcut:
            # the undo stack's own action takes every binding of its standard key
            one = action.shortcut[0]
            standard = len(action.shortcut) == 1 and isinstance(one, QKeySequence.StandardKey)
            item.setShortcuts(one if standard else [QKeySequence(k) for k in action.shortcut])
        return item
    act = QAction(action.text, window)
    if action.shortcut:
        act.setShortcuts([QKeySequence(k) for k in action.shortcut])
    act.setCheckable(action.checkable)
    if action.tip:
        act.setStatusTip(action.tip)
    act.setToolTip(tooltip(action))
    act.triggered.connect(_handler(window, action))
    return act


def build_actions(window: QMainWindow, made: dict[str, QAction | QMenu]
                  ) -> tuple[dict[str, QAction], dict[str, QMenu]]:
    """Make :data:`ACTIONS` into the window's menus and toolbar; ``made``: the window's own
    actions and menus by name (``@name`` handlers). Returns the actions by id and the
    menus by path."""
    menus: dict[str, QMenu] = {}
    groups: dict[str, QActionGroup] = {}
    actions: dict[str, QAction] = {}
    bar = window.addToolBar("Tools")
    bar.setObjectName("tools")
    made = {**made, "toolbar": bar.toggleViewAction()}
    for action in ACTIONS:
        parent = action.menu.rpartition("/")[0]
        if action.separated and parent and action.menu not in menus:
            menus[parent].addSeparator()  # a submenu's first action: before the submenu
            menu = _menu(window, action.menu, menus)
        else:
            menu = _menu(window, action.menu, menus)
            if action.separated and menu.actions():  # none at a menu's top
                menu.addSeparator()
        item = _make(window, action, made)
        if isinstance(item, QMenu):
            menu.addMenu(item)
            continue
        menu.addAction(item)
        actions[action.id] = item
        if action.group:
            if action.group not in groups:
                groups[action.group] = QActionGroup(window)
            groups[action.group].addAction(item)
    groups["tool"].setExclusionPolicy(QActionGroup.ExclusionPolicy.ExclusiveOptional)
    for i, action in enumerate(a for a in ACTIONS if a.toolbar):
        if action.separated and i:
            bar.addSeparator()
        bar.addAction(actions[action.id])
    return actions, menus


def _menu(window: QMainWindow, path: str, menus: dict[str, QMenu]) -> QMenu:
    """The menu at ``path`` (``Top/Sub``), made at its first use."""
    if path not in menus:
        parent, _, title = path.rpartition("/")
        owner = _menu(window, parent, menus) if parent else window.menuBar()
        menus[path] = owner.addMenu(title)
    return menus[path]

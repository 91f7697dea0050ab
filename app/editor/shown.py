"""What the canvas shows of the scene's mesh, for the tools: the active object's part, its
vertices on screen, and what lies under a point."""
from __future__ import annotations

import numpy as np

from ebd.editor.worker import MeshReady
from ebd.project.edits import EditState
from ebd.project.picking import rest_point, triangles_at


def active_part(mesh: MeshReady | None, state: EditState):
    """The active object's prepared part of ``mesh`` (None when it is not meshed)."""
    if mesh is None or mesh.kind != "triangle":
        return None
    ready = state.ready_objects()
    if state.active not in ready:
        return None
    return mesh.prepared.objects[ready.index(state.active)]


def vertex_taken(part, rest: np.ndarray, ignore: int | None = None) -> bool:
    """Whether the mesh vertex of ``part`` a handle at ``rest`` would attach to already has
    one (other than handle ``ignore``)."""
    if part is None or not len(part.mesh.handles):
        return False
    nearest = int(np.argmin(np.sum((part.mesh.points - rest) ** 2, axis=1)))
    taken = part.mesh.handles.tolist()
    if ignore is not None and ignore < len(taken):
        taken.pop(ignore)
    return nearest in taken


def shown_part(mesh: MeshReady | None, state: EditState, shown: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """The active object's vertices among the ``shown`` ones of ``mesh``, and its handles'
    ids among them (None when it is not on screen)."""
    part = active_part(mesh, state)
    if part is None or shown is None or len(shown) != len(mesh.rest):
        return None
    first = _vertex_offset(mesh, part)
    return shown[first:first + len(part.mesh.points)], part.mesh.handles


def _vertex_offset(mesh: MeshReady, part) -> int:
    offset = 0
    for other in mesh.prepared.objects:
        if other is part:
            return offset
        offset += len(other.mesh.points)
    raise ValueError("not a part of the mesh on screen")


def rest_point_under(mesh: MeshReady | None, state: EditState, shown: np.ndarray | None,
                     p: np.ndarray) -> np.ndarray | None:
    """The active object's rest-shape point under the scene point ``p``, or None outside
    it."""
    part, on_screen = active_part(mesh, state), shown_part(mesh, state, shown)
    if part is not None and on_screen is not None:
        return rest_point(p, on_screen[0], part.mesh.triangles, part.mesh.points)
    return np.asarray(p, float) if state.inside(p) else None


def object_under(mesh: MeshReady | None, state: EditState, shown: np.ndarray | None,
                 p: np.ndarray) -> int | None:
    """The object shown in front at the scene point ``p`` (None: none is)."""
    if mesh is None or mesh.kind != "triangle" or shown is None:
        return state.object_at(p)
    hits = np.flatnonzero(triangles_at(p, shown, mesh.triangles))
    if not len(hits):
        return None
    vertex = mesh.triangles[hits[-1], 0]  # the last drawn is in front
    ready = state.ready_objects()
    ends = np.cumsum([len(o.mesh.points) for o in mesh.prepared.objects])
    return ready[int(np.searchsorted(ends, vertex, side="right"))]

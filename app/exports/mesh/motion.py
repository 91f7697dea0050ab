"""The deformed mesh for engines and animation editors: the files of an export and each
object's motion.

Both formats take a scene's objects as :class:`ObjectMotion`: one mesh per object, its
rest vertices (the texture coordinates), its triangles back to front, and its vertices
at every frame. Their coordinates are y up: an image pixel (x, y) is (x, H - y).
"""
from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ebd.errors import UserError, one_line
from ebd.io.files import encode_image
from ebd.io.paths import shown
from ebd.solver.limits import MAX_MESH_EXPORT_BYTES

#: The kinds of mesh export, by the end of the output's name.
MESH_SUFFIXES = {".glb": "glb", ".gltf": "gltf", ".spine.json": "spine"}


#: Bytes of vertex data an export holds per vertex and frame (glTF: a float32 VEC3 morph
#: target; Spine: two JSON numbers of up to 12 characters).
BYTES_PER_VERTEX_FRAME = {"glb": 12, "gltf": 12, "spine": 24}


def mesh_export_kind(path: str | os.PathLike) -> str | None:
    """``glb``, ``gltf`` or ``spine`` for a mesh export's path, else None."""
    name = str(path).lower()
    return next((kind for suffix, kind in MESH_SUFFIXES.items() if name.endswith(suffix)),
                None)


def export_files(path: str | os.PathLike) -> list[Path]:
    """The files an export to ``path`` writes, ``path`` first: a ``.gltf``'s ``.bin``, a
    Spine skeleton's ``.atlas`` and its page ``.spine.png`` (never the ``.png`` of the
    same name, which is likely the project's own image)."""
    path = Path(path)
    kind = mesh_export_kind(path)
    if kind == "gltf":
        return [path, path.with_suffix(".bin")]
    if kind == "spine":
        stem = path.name[:-len(".spine.json")]
        if not stem:
            raise UserError(f"cannot write {path}: the name needs a stem before .spine.json")
        if one_line(stem) != stem or stem != stem.lstrip():
            # Spine's atlas reader takes the page's name from its own line, trimmed
            raise UserError(f"cannot write {path}: a Spine atlas cannot name a page whose name "
                            "starts with a space or holds a control character")
        return [path, path.with_name(f"{stem}.atlas"), path.with_name(f"{stem}.spine.png")]
    return [path]


def export_outputs(path: str | os.PathLike, option: str = "-o") -> list[tuple[str, Path, bool]]:
    """The files of an export (:func:`export_files`) as (what, path, side) triples, as
    :meth:`ebd.outputs.OutputPlan.write` takes them: the files beside the one named are
    side files."""
    files = export_files(path)
    return [(option, files[0], False)] + [
        (f"{option} {shown(files[0])}'s {SIDE_FILES[f.suffix]}", f, True) for f in files[1:]]


#: What each side file of an export is, by its suffix.
SIDE_FILES = {".bin": "buffer", ".atlas": "atlas", ".png": "atlas page"}


#: Bytes a mesh export holds per vertex and frame while it is written, beyond the file's
#: own: the solved vertices (float64 pairs), the scene's copy of them, and the y-up and
#: rounded copies the writers make.
HELD_BYTES_PER_VERTEX_FRAME = 64


def held_bytes(kind: str, frames: int, vertices: int) -> int:
    """The bytes a mesh export of ``frames`` frames of ``vertices`` vertices holds: every
    frame's vertices (it needs them all) and its file's data, twice (built, then encoded)."""
    return (HELD_BYTES_PER_VERTEX_FRAME + 2 * BYTES_PER_VERTEX_FRAME[kind]) * frames * vertices


def check_export_size(kind: str, frames: int, vertices: int) -> None:
    """Refuse an export whose per-frame vertex data (and a glTF's weights, one per frame
    and morph target) would be over :data:`MAX_MESH_EXPORT_BYTES`."""
    size = BYTES_PER_VERTEX_FRAME[kind] * frames * vertices
    if kind != "spine":
        size += 4 * frames * frames
    if size > MAX_MESH_EXPORT_BYTES:
        raise UserError(f"a {kind} export of {frames} frames of {vertices} vertices would hold "
                        f"{size / 1e6:.0f} MB of vertex data, over the cap of "
                        f"{MAX_MESH_EXPORT_BYTES / 1e6:.0f} MB: use fewer frames or a "
                        "coarser mesh")


@dataclass
class ObjectMotion:
    """One object's mesh and motion, in image pixels."""

    name: str
    rest: np.ndarray  # (V, 2) rest vertices, which give the texture coordinates
    triangles: np.ndarray  # (T, 3) vertex ids, back to front, counter-clockwise with y up
    frames: np.ndarray  # (F, V, 2) the vertices of every frame
    keyframes: tuple[int, ...] = ()  # the frames of the object's keyframes


def scene_motions(prepared, frames: Sequence[np.ndarray],
                  keyframes: Sequence[Sequence[int]] = ()) -> list[ObjectMotion]:
    """Each object of a prepared scene with its vertices at ``frames`` (each (V, 2), the
    whole scene's), back to front: objects by the mean place of their triangles in the
    scene's draw order, each one's triangles in that order."""
    frames = np.asarray(frames, dtype=np.float64)
    order = np.asarray(prepared.draw_order)
    place = np.empty(len(order), dtype=np.int64)
    place[order] = np.arange(len(order))
    motions, v0, t0 = [], 0, 0
    for i, part in enumerate(prepared.objects):
        nv, nt = len(part.mesh.points), len(part.mesh.triangles)
        drawn = np.argsort(place[t0:t0 + nt], kind="stable")
        triangles = part.mesh.triangles[drawn][:, [0, 2, 1]]  # y up turns the winding
        keys = tuple(int(f) for f in keyframes[i]) if i < len(keyframes) else ()
        motions.append((place[t0:t0 + nt].mean(), i, ObjectMotion(
            object_name(i), part.mesh.points, triangles, frames[:, v0:v0 + nv], keys)))
        v0, t0 = v0 + nv, t0 + nt
    return [m for _, _, m in sorted(motions, key=lambda item: item[:2])]


def object_name(index: int) -> str:
    """The name of a scene's object ``index`` (from 0) in the exports: ``object-N``."""
    return f"object-{index + 1}"


def is_still(frames: Sequence[np.ndarray]) -> bool:
    """Whether every frame has the first frame's vertices (no motion)."""
    return all(np.array_equal(frames[0], f) for f in frames[1:])


def png_bytes(rgba: np.ndarray) -> bytes:
    """An (H, W, 4) image as PNG bytes, with its alpha."""
    out = io.BytesIO()
    encode_image(out, "PNG", rgba, keep_alpha=True)
    return out.getvalue()


@dataclass(frozen=True)
class Placement:
    """Where a mesh export's coordinates are: on a canvas of ``size`` (W, H) px, grown
    beyond the image's or the image's own, with the image's top-left corner at ``offset``
    (x, y) px in it (an image pixel p is canvas pixel p + offset), as the PNG export
    on that canvas has it."""

    size: tuple[int, int]
    offset: tuple[int, int] = (0, 0)

    def grown(self, image_size: tuple[int, int]) -> bool:
        """Whether the canvas is other than the image's."""
        return self.size != tuple(image_size) or self.offset != (0, 0)

    def lift(self, image_height: int) -> tuple[int, int]:
        """The image's bottom-left corner on the canvas, x right and y up: where the
        image's own y-up coordinates (:func:`y_up`) are moved to."""
        return self.offset[0], self.size[1] - image_height - self.offset[1]


def y_up(points: np.ndarray, height: int) -> np.ndarray:
    """Image pixels (x right, y down) as (x, height - y)."""
    return np.stack([points[..., 0], height - points[..., 1]], axis=-1)

"""Spine JSON exports (the format of Spine 4.2, as its authors document it and their
runtimes read it): ``NAME.spine.json`` with its texture atlas ``NAME.atlas`` and the
atlas's page ``NAME.spine.png`` (the image, with its alpha) beside it.

The skeleton has one bone, ``root``, at the image's bottom-left corner (the origin, or
on a canvas grown to fit the deformed objects the image's corner on it, the canvas's
bottom-left corner being the origin; the skeleton's ``x``, ``y``, ``width`` and
``height`` bound the setup pose's attachments in that frame, as Spine has them), and one slot
per object (back to front, Spine's draw order) holding a mesh attachment: the rest
vertices in pixels, y up (:mod:`ebd.mesh_exports`), the texture coordinates, the
triangles, and ``hull``, the number of vertices of the outer boundary, which come first.
The animation ``animation`` holds each mesh's deform keys: offsets from the rest
vertices at the keyframes (and at the first and last frame) when the interpolation is
linear, at every frame otherwise; Spine blends its keys linearly.

A project's bones (:mod:`ebd.exports.mesh.spine_bones`) come under ``root`` with their
rotate timelines; the slots stay on ``root``, so the deform keys alone give the picture,
which is the solve's.
"""
from __future__ import annotations

import json
import os
from typing import Sequence

import numpy as np

from ebd.exports.mesh.motion import ObjectMotion, Placement, export_files, png_bytes, y_up
from ebd.exports.mesh.spine_bones import rotate_timelines, setup_bones
from ebd.io.files import atomic_write_all
from ebd.solver.trimesh import polygon_area

#: The Spine version whose JSON format is written (skins as a list, deform keys under
#: ``animations.NAME.attachments.SKIN.SLOT.ATTACHMENT.deform``, both since 4.0 and 4.1).
SPINE_VERSION = "4.2.0"
#: Names in the skeleton: the bone, the skin, the atlas region (the whole image) and
#: the animation.
ROOT, SKIN, REGION, ANIMATION = "root", "default", "image", "animation"
#: Decimals of written coordinates and offsets (pixels).
DECIMALS = 4


def boundary_loops(triangles: np.ndarray) -> list[list[int]]:
    """The closed loops of a consistently oriented mesh's boundary edges (those of one
    triangle), each as vertex ids in the triangles' winding."""
    a = triangles.reshape(-1)
    b = triangles[:, [1, 2, 0]].reshape(-1)
    n = int(triangles.max()) + 1
    boundary = ~np.isin(a * n + b, b * n + a)
    following = dict(zip(a[boundary].tolist(), b[boundary].tolist()))
    loops, seen = [], set()
    for start in following:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = following[v]
        loops.append(loop)
    return loops


def hull_first(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, int]:
    """A vertex order with the outer boundary's vertices first (the loop of the largest
    area, in order), then the others as they were; and the outer boundary's length."""
    hull = max(boundary_loops(triangles), key=lambda loop: abs(polygon_area(points[loop])))
    rest = np.setdiff1d(np.arange(len(points)), hull)
    return np.concatenate([np.asarray(hull, dtype=np.int64), rest]), len(hull)


def key_frames(frames: int, keyframes: Sequence[int], interpolation: str) -> list[int]:
    """The frames given deform keys: the keyframes and both ends when the interpolation
    is linear (Spine's own), every frame otherwise."""
    if interpolation != "linear":
        return list(range(frames))
    return sorted({0, frames - 1} | {k for k in keyframes if 0 <= k < frames})


def _deform_key(time: float, offsets: np.ndarray) -> dict:
    """A deform key: ``offsets`` (flat, from the setup pose) with its leading and trailing
    zeros left out (``offset`` counts the leading ones)."""
    key: dict = {"time": round(time, 6)}
    moved = np.flatnonzero(offsets)
    if len(moved):
        if moved[0]:
            key["offset"] = int(moved[0])
        key["vertices"] = offsets[moved[0]:moved[-1] + 1].tolist()
    return key


def document(motions: Sequence[ObjectMotion], size: tuple[int, int], fps: float,
             interpolation: str, still: bool, rigs=None, place: Placement | None = None
             ) -> dict:
    """The skeleton of ``motions`` over a ``size`` (W, H) image, the atlas's one region,
    with the bones of ``rigs`` (object name -> :class:`ebd.project.timeline.ObjectAnimation`
    of an object with bones), on the canvas ``place`` (None: the image's; else the root
    bone stands at the image's bottom-left corner on it). With ``still``, each object's
    first frame is its setup pose and there is no animation."""
    w, h = size
    place = place or Placement(size)
    bone = {"name": ROOT}
    if place.grown(size):
        bone["x"], bone["y"] = place.lift(h)
    slots, attachments, timelines, corners = [], {}, {}, []
    for m in motions:
        order, hull = hull_first(m.rest, m.triangles)
        ids = np.empty(len(order), dtype=np.int64)
        ids[order] = np.arange(len(order))
        poses = np.round(y_up(m.frames[:, order], h), DECIMALS)
        setup = poses[0] if still else np.round(y_up(m.rest[order], h), DECIMALS)
        corners += [setup.min(axis=0), setup.max(axis=0)]
        slots.append({"name": m.name, "bone": ROOT, "attachment": m.name})
        attachments[m.name] = {m.name: {
            "type": "mesh", "path": REGION, "width": w, "height": h, "hull": hull,
            "uvs": np.round(m.rest[order] / np.array([w, h]), 8).reshape(-1).tolist(),
            "triangles": ids[m.triangles].reshape(-1).tolist(),
            "vertices": setup.reshape(-1).tolist()}}
        keys = key_frames(len(m.frames), m.keyframes, interpolation)
        timelines[m.name] = {m.name: {"deform": [
            _deform_key(f / fps, np.round(poses[f] - setup, DECIMALS).reshape(-1))
            for f in keys]}}
    low = np.min(corners, axis=0) + [bone.get("x", 0), bone.get("y", 0)]  # the world's
    high = np.max(corners, axis=0) + [bone.get("x", 0), bone.get("y", 0)]
    doc = {
        "skeleton": {"spine": SPINE_VERSION, "x": float(low[0]), "y": float(low[1]),
                     "width": float(high[0] - low[0]), "height": float(high[1] - low[1]),
                     "fps": fps, "images": "./"},
        "bones": [bone] + setup_bones(rigs or {}, h, ROOT, still),
        "slots": slots,
        "skins": [{"name": SKIN, "attachments": attachments}],
    }
    if not still:
        doc["animations"] = {ANIMATION: {"attachments": {SKIN: timelines}}}
        if rigs:
            doc["animations"][ANIMATION]["bones"] = rotate_timelines(
                rigs, fps, len(motions[0].frames))
    return doc


def atlas_text(page: str, size: tuple[int, int]) -> str:
    """A Spine 4 texture atlas of one page, ``page`` (the image), and one region covering
    it, :data:`REGION`."""
    w, h = size
    return (f"{page}\nsize: {w},{h}\nfilter: Linear,Linear\npma: false\n"
            f"{REGION}\nbounds: 0,0,{w},{h}\n")


def save(path: str | os.PathLike, motions: Sequence[ObjectMotion], image: np.ndarray,
         fps: float, interpolation: str, still: bool, rigs=None,
         place: Placement | None = None) -> None:
    """Write ``motions`` over ``image`` on the canvas ``place`` as a Spine skeleton (with
    the bones of ``rigs``, see :func:`document`), its atlas and its page, atomically
    (every file or none)."""
    h, w = image.shape[:2]
    skeleton, atlas, page = export_files(path)
    text = json.dumps(document(motions, (w, h), fps, interpolation, still, rigs, place),
                      indent=1, allow_nan=False)
    png = png_bytes(image)
    atlas_doc = atlas_text(page.name, (w, h))
    # the atlas names its page by the bytes of its file name, UTF-8 or not
    atlas_bytes = atlas_doc.encode("utf-8", "surrogateescape")
    atomic_write_all([(skeleton, lambda tmp: tmp.write_text(text + "\n", encoding="utf-8")),
                      (atlas, lambda tmp: tmp.write_bytes(atlas_bytes)),
                      (page, lambda tmp: tmp.write_bytes(png))])

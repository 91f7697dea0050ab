"""Writing a mesh export: glTF 2.0 (:mod:`ebd.exports.mesh.gltf`) or Spine JSON
(:mod:`ebd.exports.mesh.spine`).
"""
from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from ebd import defaults
from ebd.exports.mesh.motion import (
    Placement,
    is_still,
    mesh_export_kind,
    object_name,
    scene_motions,
)


def save_mesh_export(path: str | os.PathLike, prepared, image: np.ndarray,
                     frames: Sequence[np.ndarray], anim=None, canvas=None) -> bool:
    """Write a glTF or Spine export of a prepared scene's solved ``frames`` (each (V, 2))
    of the animation ``anim`` (None: ``frames`` is one pose), placed on ``canvas`` (its
    ``size`` and the image's ``offset`` in it, :class:`ebd.jobs.deforming.Canvas`; None:
    the image's); a still (no motion) is written as its one pose, with no animation.
    Returns whether it was a still."""
    from ebd.exports.mesh import gltf, spine

    still = is_still(frames)
    tracks = [] if anim is None else [[k.frame for k in track] for track in anim.tracks]
    motions = scene_motions(prepared, frames[:1] if still else frames, tracks)
    fps = defaults.FPS if anim is None else anim.fps
    h, w = image.shape[:2]
    place = Placement((w, h)) if canvas is None else Placement(tuple(canvas.size),
                                                                tuple(canvas.offset))
    if mesh_export_kind(path) == "spine":
        # keys per channel and bones: no one interpolation between keyframes, every frame
        interpolation = (defaults.INTERPOLATION if anim is None else
                         anim.interpolation if anim.whole_pose else "per-frame")
        rigs = {object_name(i): o for i, o in enumerate(
            getattr(anim, "objects", None) or ()) if o.bones}
        spine.save(path, motions, image, fps, interpolation, still, rigs, place)
    else:
        gltf.save(path, motions, image, fps, still, place)
    return still

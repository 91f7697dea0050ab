"""How the canvas draws an object's bones: posed segments with their joints."""
from __future__ import annotations

from collections.abc import Sequence

import moderngl
import numpy as np

from ebd.project.bones import Bone, forward

BONE = (0.95, 0.45, 0.95, 1.0)
RESTING_BONE = (0.95, 0.45, 0.95, 0.6)  # under another tool
CHOSEN_BONE = (1.0, 0.85, 0.1, 1.0)
JOINT, JOINT_EDGE = (1.0, 1.0, 1.0, 1.0), (0.0, 0.0, 0.0, 1.0)


def bone_overlays(bones: Sequence[Bone], selected: str | None = None, colour=BONE) -> list:
    """The posed ``bones`` as a tool's overlays (``selected`` highlighted)."""
    if not bones:
        return []
    placed = forward(bones)
    segs = np.array([[placed[b.name].head, placed[b.name].apply(b.head, b.tail)]
                     for b in bones]).reshape(-1, 2)
    cols = np.repeat([CHOSEN_BONE if b.name == selected else colour for b in bones], 2,
                     axis=0)
    joints = np.concatenate([segs[0::2], segs[1::2]])
    return [(segs, cols, moderngl.LINES, 1.0),
            (joints, np.tile(JOINT_EDGE, (len(joints), 1)), moderngl.POINTS, 11.0),
            (joints, np.tile(JOINT, (len(joints), 1)), moderngl.POINTS, 7.0)]

"""A project's timeline: keyframes, their interpolation and the animation they make."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ebd import defaults
from ebd.errors import UserError
from ebd.io.values import number, point, whole
from ebd.solver.animation import INTERPOLATIONS, Keyframe, interpolate_targets
from ebd.solver.limits import MAX_FRAMES

#: Frame rates an export accepts, in frames per second.
FPS_RANGE = (0.1, 240.0)


@dataclass
class Timeline:
    """Frame rate, length and interpolation: what an animation's objects share."""

    fps: float = defaults.FPS
    frames: int = defaults.FRAMES
    interpolation: str = defaults.INTERPOLATION

    def to_json(self) -> dict:
        return {"fps": self.fps, "frames": self.frames, "interpolation": self.interpolation}


@dataclass
class Animation(Timeline):
    """A timeline and one track of keyframes per object (each at least one key)."""

    tracks: list[list[Keyframe]] = field(default_factory=list)

    def targets(self, frame: float) -> np.ndarray:
        """Every object's handle targets at a frame, in object order."""
        return np.concatenate([interpolate_targets(t, frame, self.interpolation)
                               for t in self.tracks]).reshape(-1, 2)


def keyframes_json(keys: list[Keyframe]) -> list[dict]:
    return [{"frame": int(k.frame), "targets": np.asarray(k.targets).tolist()}
            for k in sorted(keys, key=lambda k: k.frame)]


def parse_timeline(doc) -> Timeline:
    """Check a project's ``animation`` section (its keyframes aside); a UserError names
    any problem."""
    if not isinstance(doc, dict):
        raise UserError("the project's 'animation' must be an object")
    fps = number(doc.get("fps", defaults.FPS), "animation.fps")
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise UserError(f"animation.fps must be in {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} "
                        f"(got {fps:g})")
    frames = whole(doc.get("frames"), "animation.frames", 1, MAX_FRAMES,
                   default=defaults.FRAMES)
    mode = doc.get("interpolation", defaults.INTERPOLATION)
    if mode not in INTERPOLATIONS:
        raise UserError(f"unknown interpolation {mode!r} (choose from {', '.join(INTERPOLATIONS)})")
    return Timeline(fps, frames, mode)


def parse_keyframes(keys_doc, n_handles: int, frames: int, owner: str = "project"
                    ) -> list[Keyframe]:
    """Check one object's keyframes (one target per handle of the ``owner``, frames in
    0..frames-1)."""
    if not isinstance(keys_doc, list):
        raise UserError("keyframes must be a list")
    keys, seen = [], set()
    for i, k in enumerate(keys_doc):
        if not isinstance(k, dict) or "frame" not in k or "targets" not in k:
            raise UserError(f"keyframe {i + 1} must be an object with 'frame' and 'targets'")
        f = k["frame"]
        if not isinstance(f, int) or isinstance(f, bool) or not 0 <= f < frames:
            raise UserError(f"keyframe {i + 1}: frame {f!r} is outside 0..{frames - 1}")
        if f in seen:
            raise UserError(f"keyframe {i + 1}: frame {f} has two keyframes")
        seen.add(f)
        t = k["targets"]
        if not isinstance(t, list) or len(t) != n_handles:
            got = len(t) if isinstance(t, list) else "no"
            raise UserError(f"keyframe {i + 1} (frame {f}) has {got} targets; "
                            f"the {owner} has {n_handles} handles")
        pts = [point(p, f"keyframe {i + 1} target") for p in t]
        keys.append(Keyframe(f, np.asarray(pts, dtype=np.float64).reshape(-1, 2)))
    return sorted(keys, key=lambda k: k.frame)


def project_animation(project) -> Animation:
    """A project's animation; an object without keyframes holds its handle targets."""
    timeline = project.timeline or Timeline()
    tracks = [o.keyframes or [Keyframe(0, o.targets())] for o in project.objects]
    return Animation(timeline.fps, timeline.frames, timeline.interpolation, tracks)

"""Pinned handle angles (Puppet Warp's fixed pin rotation): turning vectors as seen on
screen (y down), the angle of a Jacobian's nearest rotation, and checked angle lists."""
from __future__ import annotations

import numpy as np

from .protocol import handle_floats


def screen_rotate(vectors: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """``vectors`` (M, 2) turned by ``degrees`` (M,) counter-clockwise as seen on screen
    (y down): by the matrices ``[[cos, sin], [-sin, cos]]``."""
    theta = np.radians(degrees)
    c, s = np.cos(theta), np.sin(theta)
    x, y = vectors[:, 0], vectors[:, 1]
    return np.stack([c * x + s * y, c * y - s * x], axis=1)


def screen_angle(a, b, c, d) -> np.ndarray:
    """The angle in degrees (counter-clockwise on screen, in (-180, 180]) of the nearest
    rotation of each Jacobian ``[[a, b], [c, d]]`` (that of its similarity part)."""
    return np.degrees(np.arctan2((np.asarray(b) - c) / 2, (np.asarray(a) + d) / 2))


def check_angles(angles, handles: int) -> np.ndarray:
    """Handle angles as an (H,) float array of degrees, NaN for none (all NaN for None);
    a ValueError for a wrong count or an infinite angle."""
    if angles is None:
        return np.full(handles, np.nan)
    out = handle_floats(angles, handles, "angles", " (degrees)")
    if np.isinf(out).any():
        raise ValueError("a handle angle is infinite")
    return out

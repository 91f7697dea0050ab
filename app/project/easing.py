"""Easing: how a key's value runs to the next key's, as pure functions of the time between.

A key's easing is one of :data:`EASINGS`. All but ``catmull-rom`` map the time ``t`` in
[0, 1] between two keys to a progress ``p`` and blend the keys as ``(1 - p) a + p b``:

- ``step``: p = 0 (the value holds until the next key);
- ``linear``: p = t;
- ``ease-in``: p = t^2; ``ease-out``: p = t (2 - t); ``ease-in-out``: p = t^2 (3 - 2 t)
  (smoothstep, what the whole-pose ``ease`` of older projects was);
- ``bezier``: the cubic Bezier from (0, 0) to (1, 1) through the key's control points
  (x1, y1) and (x2, y2), read at x = t; x1 and x2 lie in [0, 1], so x runs forward.

``catmull-rom`` runs a uniform Catmull-Rom spline through the channel's keys (the end
keys doubled), linear where a channel has only two keys.

Each easing is also a cubic Bezier in (time, value) (:func:`bezier_controls`), which is
how the Spine export writes it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ebd.errors import UserError
from ebd.io.values import number

EASINGS = ("step", "linear", "ease-in", "ease-out", "ease-in-out", "bezier", "catmull-rom")
#: The easing of each whole-pose interpolation of older projects.
LEGACY_EASINGS = {"linear": "linear", "ease": "ease-in-out", "catmull-rom": "catmull-rom"}
#: How far a Bezier easing's control points may overshoot in value (progress units).
MAX_OVERSHOOT = 10.0
#: Bisection steps that find a Bezier's parameter at a time: 2^-60 of the segment.
BEZIER_STEPS = 60


@dataclass(frozen=True)
class Easing:
    """A key's easing to the next key: its kind, and for ``bezier`` its control points
    (x1, y1, x2, y2)."""

    kind: str = "linear"
    curve: tuple[float, float, float, float] | None = None

    def to_json(self) -> dict:
        doc: dict = {"easing": self.kind}
        if self.curve is not None:
            doc["curve"] = list(self.curve)
        return doc


LINEAR = Easing()


def legacy_easing(interpolation: str) -> Easing:
    """The easing of an older project's one whole-pose ``interpolation``."""
    return Easing(LEGACY_EASINGS[interpolation])


def parse_easing(doc: dict, what: str) -> Easing:
    """A key's ``easing`` (and ``curve`` for a Bezier), checked; a UserError names any
    problem."""
    kind = doc.get("easing", "linear")
    if kind not in EASINGS:
        raise UserError(f"{what}: unknown easing {str(kind)[:40]!r} (choose from "
                        f"{', '.join(EASINGS)})")
    if kind != "bezier":
        if "curve" in doc:
            raise UserError(f"{what}: only a bezier easing has a 'curve'")
        return Easing(kind)
    curve = doc.get("curve")
    if not isinstance(curve, list) or len(curve) != 4:
        raise UserError(f"{what}: a bezier easing needs 'curve': [x1, y1, x2, y2]")
    x1, y1, x2, y2 = (number(v, f"{what} curve") for v in curve)
    if not (0.0 <= x1 <= 1.0 and 0.0 <= x2 <= 1.0):
        raise UserError(f"{what}: the curve's control points run backwards in time (x1 and "
                        f"x2 must lie in 0..1; got {x1:g} and {x2:g})")
    if not all(-MAX_OVERSHOOT <= y <= 1.0 + MAX_OVERSHOOT for y in (y1, y2)):
        raise UserError(f"{what}: the curve's y1 and y2 must lie in {-MAX_OVERSHOOT:g}.."
                        f"{1 + MAX_OVERSHOOT:g}")
    return Easing("bezier", (x1, y1, x2, y2))


def cubic(a: float, b: float, c: float, d: float, s: float) -> float:
    """The cubic Bezier of control values a, b, c, d at parameter ``s``."""
    r = 1.0 - s
    return r * r * r * a + 3.0 * r * r * s * b + 3.0 * r * s * s * c + s * s * s * d


def bezier_parameter(x1: float, x2: float, t: float) -> float:
    """The parameter s where the Bezier x(s) (0, x1, x2, 1) equals ``t`` in [0, 1]: found
    by bisection, which x's monotonicity (x1, x2 in [0, 1]) makes exact to 2^-60."""
    low, high = 0.0, 1.0
    for _ in range(BEZIER_STEPS):
        mid = 0.5 * (low + high)
        if cubic(0.0, x1, x2, 1.0, mid) < t:
            low = mid
        else:
            high = mid
    return 0.5 * (low + high)


def progress(easing: Easing, t: float) -> float:
    """The progress at time ``t`` in [0, 1] between two keys (``catmull-rom``: ``t``; the
    spline itself is :func:`ebd.solver.animation.catmull_rom`)."""
    kind = easing.kind
    if kind == "step":
        return 0.0
    if kind == "ease-in":
        return t * t
    if kind == "ease-out":
        return t * (2.0 - t)
    if kind == "ease-in-out":
        return t * t * (3.0 - 2.0 * t)
    if kind == "bezier":
        if t <= 0.0 or t >= 1.0:
            return 0.0 if t <= 0.0 else 1.0
        x1, y1, x2, y2 = easing.curve
        return cubic(0.0, y1, y2, 1.0, bezier_parameter(x1, x2, t))
    return t


def bezier_controls(easing: Easing, a: float, b: float, before: float | None = None,
                    after: float | None = None) -> tuple[float, float, float, float] | None:
    """The easing from value ``a`` to ``b`` as a cubic Bezier over the segment: its two
    control points (time fraction, value) (tx1, v1, tx2, v2); None for ``step`` (no
    curve). ``catmull-rom`` needs the values ``before`` ``a`` and ``after`` ``b`` (None:
    the segment is linear, as with only two keys)."""
    third = 1.0 / 3.0
    kind = easing.kind
    if kind == "step":
        return None
    if kind == "bezier":
        x1, y1, x2, y2 = easing.curve
        return x1, a + y1 * (b - a), x2, a + y2 * (b - a)
    if kind == "catmull-rom" and before is not None and after is not None:
        # a Hermite segment of tangents (b - before) / 2 and (after - a) / 2
        return third, a + (b - before) / 6.0, 2 * third, b - (after - a) / 6.0
    ys = {"ease-in": (0.0, third), "ease-out": (2 * third, 1.0), "ease-in-out": (0.0, 1.0)}
    y1, y2 = ys.get(kind, (third, 2 * third))
    return third, a + y1 * (b - a), 2 * third, a + y2 * (b - a)


def split_bezier(points: list[tuple[float, float]], s0: float, s1: float
                 ) -> list[tuple[float, float]]:
    """The part of a cubic Bezier (four (x, y) control points) from parameter ``s0`` to
    ``s1``, as its own four control points (de Casteljau)."""
    def at(s: float) -> tuple[float, float]:
        return tuple(cubic(*(p[i] for p in points), s) for i in range(2))

    def derivative(s: float) -> tuple[float, float]:
        r = 1.0 - s
        return tuple(3.0 * (r * r * (points[1][i] - points[0][i])
                            + 2.0 * r * s * (points[2][i] - points[1][i])
                            + s * s * (points[3][i] - points[2][i])) for i in range(2))

    start, end = at(s0), at(s1)
    d0, d1 = derivative(s0), derivative(s1)
    span = (s1 - s0) / 3.0
    return [start, tuple(start[i] + span * d0[i] for i in range(2)),
            tuple(end[i] - span * d1[i] for i in range(2)), end]


def shorter_turn(a: float, b: float) -> float:
    """``b`` moved by whole turns to within half a turn of ``a`` (as written when it is)."""
    if abs(b - a) <= 180.0:
        return b
    return a + math.remainder(b - a, 360.0)

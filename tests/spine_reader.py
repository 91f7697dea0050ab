"""A reader of Spine 4.x JSON skeletons and their atlases, written from Spine's documented
format alone (nothing of the writer's): a one-page atlas, bones in their setup pose,
rotate timelines (linear, stepped or Bezier ``[cx1, cy1, cx2, cy2]`` in seconds and
degrees between keys, the setup pose before the first key), the bones' world transforms
(rotation inherited, no scale or shear) and slots' mesh vertices with their deform keys
(linear between keys)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def read_atlas(path: Path) -> dict:
    """A one-page Spine 4 atlas: the page's name and fields, and its regions' fields."""
    lines = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    page, fields, regions, current = lines[0], {}, {}, None
    for line in lines[1:]:
        if ":" not in line:
            current = regions.setdefault(line, {})
            continue
        key, value = (part.strip() for part in line.split(":", 1))
        (fields if current is None else current)[key] = [v.strip() for v in value.split(",")]
    return {"page": page, "fields": fields, "regions": regions}


def spine_mesh_px(setup: list[float], height: float) -> np.ndarray:
    """Spine's vertices (x, y up) as image pixels."""
    xy = np.array(setup).reshape(-1, 2)
    return np.column_stack([xy[:, 0], height - xy[:, 1]])


def _cubic(a, b, c, d, s):
    r = 1 - s
    return r ** 3 * a + 3 * r * r * s * b + 3 * r * s * s * c + s ** 3 * d


def _bezier_at(t0, v0, curve, t1, v1, time):
    """The value at ``time`` of the Bezier from (t0, v0) to (t1, v1) through the curve's
    control points: the parameter whose time is ``time`` by bisection (time runs
    forward), then its value."""
    cx1, cy1, cx2, cy2 = curve
    low, high = 0.0, 1.0
    for _ in range(80):
        mid = (low + high) / 2
        if _cubic(t0, cx1, cx2, t1, mid) < time:
            low = mid
        else:
            high = mid
    return _cubic(v0, cy1, cy2, v1, (low + high) / 2)


def timeline_value(keys: list[dict], time: float, setup: float = 0.0) -> float:
    """A one-value timeline (a rotate timeline's ``value``) at ``time``: the setup value
    before the first key, the last key's after it, else by the key before's curve."""
    if not keys or time < keys[0].get("time", 0):
        return setup
    for k, nxt in zip(keys, keys[1:]):
        t0, t1 = k.get("time", 0), nxt.get("time", 0)
        if t0 <= time < t1:
            v0, v1 = k.get("value", 0), nxt.get("value", 0)
            curve = k.get("curve")
            if curve == "stepped":
                return v0
            if curve is None:
                return v0 + (v1 - v0) * (time - t0) / (t1 - t0)
            return _bezier_at(t0, v0, curve, t1, v1, time)
    return keys[-1].get("value", 0)


class Skeleton:
    """A skeleton's bones and their rotate timelines."""

    def __init__(self, doc: dict, animation: str = "animation"):
        self.doc = doc
        self.bones = {b["name"]: b for b in doc["bones"]}
        anim = doc.get("animations", {}).get(animation, {})
        self.rotates = {name: t.get("rotate", []) for name, t in anim.get("bones", {}).items()}

    def rotations(self, time: float) -> dict[str, float]:
        """Every bone's local rotation at ``time``: setup rotation plus its rotate value."""
        return {name: b.get("rotation", 0) + timeline_value(self.rotates.get(name, []), time)
                for name, b in self.bones.items()}

    def world(self, time: float) -> dict[str, tuple[np.ndarray, float]]:
        """Every bone's world position (its head, y up) and rotation at ``time``."""
        local = self.rotations(time)
        out: dict[str, tuple[np.ndarray, float]] = {}
        for b in self.doc["bones"]:  # Spine lists parents before children
            x, y = b.get("x", 0), b.get("y", 0)
            if "parent" not in b:
                out[b["name"]] = (np.array([x, y], float), local[b["name"]])
                continue
            head, turn = out[b["parent"]]
            a = math.radians(turn)
            offset = np.array([math.cos(a) * x - math.sin(a) * y,
                               math.sin(a) * x + math.cos(a) * y])
            out[b["name"]] = (head + offset, turn + local[b["name"]])
        return out

    def tip(self, name: str, time: float) -> np.ndarray:
        """A bone's world tail (its head plus its length along its rotation), y up."""
        head, turn = self.world(time)[name]
        length = self.bones[name].get("length", 0)
        return head + length * np.array([math.cos(math.radians(turn)),
                                         math.sin(math.radians(turn))])

    def mesh_vertices(self, slot: str, time: float) -> np.ndarray:
        """A slot's unweighted mesh vertices (y up, its bone's frame) with its deform
        keys applied at ``time``."""
        name = next(s["attachment"] for s in self.doc["slots"] if s["name"] == slot)
        skin = next(s for s in self.doc["skins"] if s["name"] == "default")
        setup = np.array(skin["attachments"][slot][name]["vertices"], float)
        keys = self.doc.get("animations", {}).get("animation", {}).get("attachments", {}).get(
            "default", {}).get(slot, {}).get(name, {}).get("deform", [])
        if not keys:  # a still: the setup pose
            return setup.reshape(-1, 2)

        def offsets(k):
            out = np.zeros_like(setup)
            values = k.get("vertices", [])
            out[k.get("offset", 0):k.get("offset", 0) + len(values)] = values
            return out
        times = [k.get("time", 0) for k in keys]
        if time <= times[0]:
            d = offsets(keys[0])
        elif time >= times[-1]:
            d = offsets(keys[-1])
        else:
            i = int(np.searchsorted(times, time, side="right")) - 1
            u = (time - times[i]) / (times[i + 1] - times[i])
            d = offsets(keys[i]) + u * (offsets(keys[i + 1]) - offsets(keys[i]))
        return (setup + d).reshape(-1, 2)

    def mesh_world(self, slot: str, time: float) -> np.ndarray:
        """A slot's unweighted mesh vertices in the world (y up) at ``time``: its bone's
        world transform (head and rotation) applied to :meth:`mesh_vertices`."""
        bone = next(s["bone"] for s in self.doc["slots"] if s["name"] == slot)
        head, turn = self.world(time)[bone]
        a = math.radians(turn)
        local = self.mesh_vertices(slot, time)
        return head + local @ np.array([[math.cos(a), math.sin(a)],
                                        [-math.sin(a), math.cos(a)]])

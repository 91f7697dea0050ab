"""JSON read with bounded numbers and nesting, and the one validator of the values in it.

Every reader of a project's JSON goes through :func:`read_json` and checks its
numbers with :func:`number`, :func:`whole` and :func:`point`; coordinates are
held near the image by :func:`check_near_image`. The caps live in
``solver/limits.py``.
"""
from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ebd.errors import UserError
from ebd.io.paths import input_file, shown
from ebd.solver.limits import (
    COORDINATE_MARGIN,
    MAX_JSON_DEPTH,
    MAX_JSON_NUMBER_CHARS,
    MAX_PROJECT_BYTES,
)

_STRING = re.compile(r'"(?:[^"\\]++|\\.)*+"')


def json_depth(text: str) -> int:
    """The deepest nesting of arrays and objects in a JSON text, found without parsing it."""
    skeleton = np.frombuffer(_STRING.sub("", text).encode("utf-8"), dtype=np.uint8)
    opens = (skeleton == ord("[")) | (skeleton == ord("{"))
    closes = (skeleton == ord("]")) | (skeleton == ord("}"))
    return int(np.cumsum(opens.astype(np.int64) - closes).max(initial=0))


def _parse_int(text: str) -> int:
    if len(text) > MAX_JSON_NUMBER_CHARS:
        raise UserError(f"a {len(text.lstrip('-'))}-digit number (at most "
                        f"{MAX_JSON_NUMBER_CHARS} characters)")
    return int(text)


def _parse_float(text: str) -> float:
    if len(text) > MAX_JSON_NUMBER_CHARS:
        raise UserError(f"a {len(text)}-character number (at most {MAX_JSON_NUMBER_CHARS})")
    value = float(text)
    if not math.isfinite(value):
        raise UserError(f"the number {text} is out of range (no NaN or infinity)")
    return value


def _parse_constant(text: str) -> float:
    raise UserError(f"{text} is not allowed (no NaN or infinity)")


def parse_json(text: str) -> Any:
    """A JSON document whose numbers are finite and short and whose nesting is shallow;
    a UserError (without the file's name) otherwise."""
    depth = json_depth(text)
    if depth > MAX_JSON_DEPTH:
        raise UserError(f"nested {depth} levels deep (at most {MAX_JSON_DEPTH})")
    try:
        return json.loads(text, parse_int=_parse_int, parse_float=_parse_float,
                          parse_constant=_parse_constant)
    except json.JSONDecodeError as exc:
        raise UserError(f"not valid JSON (line {exc.lineno}: {exc.msg})") from None


def read_json(path: str | Path, what: str) -> Any:
    """Read ``path`` as bounded JSON (:func:`parse_json`); errors name ``what`` and the path."""
    path = input_file(path, what)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_PROJECT_BYTES + 1)
    except OSError as exc:
        raise UserError(f"cannot read {what} {shown(path)}: {exc.strerror or exc}") from None
    if len(data) > MAX_PROJECT_BYTES:
        raise UserError(f"{what} {shown(path)} is over {MAX_PROJECT_BYTES} bytes, the most "
                        "that is read")
    try:
        return parse_json(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"{what} {shown(path)} is not a text file") from None
    except UserError as exc:
        raise UserError(f"{what} {shown(path)}: {exc}") from None


def number(value: Any, what: str, default: float | None = None, low: float = -math.inf,
           high: float = math.inf) -> float:
    """A JSON number in [low, high] as a float (``default`` when absent), else a UserError."""
    if value is None and default is not None:
        return default
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise UserError(f"{what} must be a finite number")
    if not low <= value <= high:
        raise UserError(f"{what} must be from {low:g} to {high:g} (got {value:g})")
    return float(value)


def whole(value: Any, what: str, low: int, high: int, default: int | None = None) -> int:
    """A JSON whole number in [low, high] (``default`` when absent), else a UserError."""
    if value is None and default is not None:
        return default
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise UserError(f"{what} must be a whole number from {low} to {high}")
    return value


def point(value: Any, what: str) -> tuple[float, float]:
    """A JSON pair of finite numbers [x, y], else a UserError."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise UserError(f"{what} must be a pair of numbers [x, y]")
    return number(value[0], what), number(value[1], what)


def check_near_image(points: np.ndarray, size: tuple[int, int], what: str,
                     labels: Sequence[str] | None = None) -> None:
    """Refuse a point more than ``COORDINATE_MARGIN`` image widths (x) or heights (y)
    outside a ``size`` = (W, H) image, naming the first one: ``what`` and its label (its
    number, counted from 1, without ``labels``)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    span = np.asarray(size, dtype=np.float64)
    far = ((pts < -COORDINATE_MARGIN * span) | (pts > (1 + COORDINATE_MARGIN) * span)).any(axis=1)
    if far.any():
        k = int(np.flatnonzero(far)[0])
        label = labels[k] if labels is not None else k + 1
        raise UserError(f"{what} {label} at ({pts[k, 0]:g}, {pts[k, 1]:g}) lies more than "
                        f"{COORDINATE_MARGIN:g} image sizes outside the {size[0]}x{size[1]} image")

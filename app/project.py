"""Project files (``*.ebd.json``): an image, a contour, handles and settings."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import defaults
from .errors import UserError
from .files import save_json


@dataclass
class Handle:
    """A control point: where it sits on the rest shape and where it is dragged."""

    rest: tuple[float, float]
    target: tuple[float, float]


@dataclass
class Project:
    """The contents of a project file; ``image`` is resolved against the file's folder."""

    image: Path
    contour: list[tuple[float, float]]
    handles: list[Handle] = field(default_factory=list)
    max_area: float = defaults.MAX_AREA
    saliency_enabled: bool = True
    lambda_s: float = defaults.LAMBDA_S
    lambda_r: float = defaults.LAMBDA_R
    eta: float = defaults.ETA
    extra: dict = field(default_factory=dict)

    def rest_points(self) -> np.ndarray:
        return np.array([h.rest for h in self.handles], dtype=np.float64).reshape(-1, 2)

    def targets(self) -> np.ndarray:
        return np.array([h.target for h in self.handles], dtype=np.float64).reshape(-1, 2)

    def to_json(self, path: Path) -> dict:
        """The document written to ``path`` (the image path made relative to it)."""
        try:
            image = Path(self.image).resolve().relative_to(path.resolve().parent)
        except ValueError:
            image = Path(self.image).resolve()
        doc = dict(self.extra)
        doc.update({
            "image": image.as_posix(),
            "contour": [list(map(float, p)) for p in self.contour],
            "handles": [{"rest": list(map(float, h.rest)), "target": list(map(float, h.target))}
                        for h in self.handles],
            "mesh": {"max_area": float(self.max_area)},
            "saliency": {"enabled": bool(self.saliency_enabled)},
            "params": {"lambda_s": self.lambda_s, "lambda_r": self.lambda_r, "eta": self.eta},
        })
        return doc

    def save(self, path: str | Path) -> None:
        """Write the project atomically."""
        path = Path(path)
        save_json(path, self.to_json(path))


def image_outside_project(project_path: str | Path, image_path: str | Path) -> bool:
    """Whether a project's image lies outside the project's folder once resolved: an
    absolute path elsewhere, a path that climbs out with "..", or a symlink leading out.
    ``image_path`` is read relative to the project's folder, as the project does."""
    folder = Path(project_path).parent.resolve()
    return not (folder / image_path).resolve().is_relative_to(folder)


def _point(value, what: str) -> tuple[float, float]:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise UserError(f"{what} must be a pair of numbers [x, y]")
    x, y = float(value[0]), float(value[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise UserError(f"{what} contains NaN or infinity")
    return x, y


def _number(value, what: str, default: float) -> float:
    if value is None:
        return default
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise UserError(f"{what} must be a finite number")
    return float(value)


def load_project(path: str | Path) -> Project:
    """Read and check a project file; a UserError names any problem."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"cannot read project {path}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
        doc = json.loads(text, parse_constant=lambda c: float("nan"))
    except UnicodeDecodeError:
        raise UserError(f"project {path} is not a text file") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"project {path} is not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(doc, dict):
        raise UserError(f"project {path} must hold a JSON object")
    for key in ("image", "contour"):
        if key not in doc:
            raise UserError(f"project {path} has no {key!r}")
    if not isinstance(doc["image"], str) or not doc["image"]:
        raise UserError("the project's 'image' must be a file path")
    if not isinstance(doc["contour"], list):
        raise UserError("the project's 'contour' must be a list of [x, y] points")
    contour = [_point(p, f"contour point {i + 1}") for i, p in enumerate(doc["contour"])]
    handles_doc = doc.get("handles", [])
    if not isinstance(handles_doc, list):
        raise UserError("the project's 'handles' must be a list")
    handles = []
    for i, h in enumerate(handles_doc):
        if not isinstance(h, dict) or "rest" not in h:
            raise UserError(f"handle {i + 1} must be an object with 'rest' and 'target'")
        rest = _point(h["rest"], f"handle {i + 1} rest")
        handles.append(Handle(rest, _point(h.get("target", h["rest"]), f"handle {i + 1} target")))
    mesh = doc.get("mesh") or {}
    sal = doc.get("saliency") or {}
    params = doc.get("params") or {}
    if not all(isinstance(v, dict) for v in (mesh, sal, params)):
        raise UserError("the project's 'mesh', 'saliency' and 'params' must be objects")
    max_area = _number(mesh.get("max_area"), "mesh.max_area", defaults.MAX_AREA)
    if max_area <= 0:
        raise UserError("mesh.max_area must be positive")
    extra = {k: v for k, v in doc.items()
             if k not in ("image", "contour", "handles", "mesh", "saliency", "params")}
    return Project(
        image=(path.parent / doc["image"]),
        contour=contour, handles=handles, max_area=max_area,
        saliency_enabled=bool(sal.get("enabled", True)),
        lambda_s=_number(params.get("lambda_s"), "params.lambda_s", defaults.LAMBDA_S),
        lambda_r=_number(params.get("lambda_r"), "params.lambda_r", defaults.LAMBDA_R),
        eta=_number(params.get("eta"), "params.eta", defaults.ETA),
        extra=extra,
    )

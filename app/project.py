"""Project files (``*.ebd.json``): an image, a contour, handles and settings."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ebd.solver.limits import MAX_CONTOUR_POINTS, MAX_HANDLES

from . import defaults
from .errors import UserError
from .files import save_json
from .values import check_near_image, number, point, read_json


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

    def check_targets(self, size: tuple[int, int]) -> None:
        """Refuse handle targets far outside the ``size`` = (W, H) image."""
        check_near_image(self.targets(), size, "handle target")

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


def load_project(path: str | Path) -> Project:
    """Read and check a project file; a UserError names any problem."""
    path = Path(path)
    doc = read_json(path, "project")
    if not isinstance(doc, dict):
        raise UserError(f"project {path} must hold a JSON object")
    for key in ("image", "contour"):
        if key not in doc:
            raise UserError(f"project {path} has no {key!r}")
    if not isinstance(doc["image"], str) or not doc["image"]:
        raise UserError("the project's 'image' must be a file path")
    if not isinstance(doc["contour"], list):
        raise UserError("the project's 'contour' must be a list of [x, y] points")
    if len(doc["contour"]) > MAX_CONTOUR_POINTS + 1:
        raise UserError(f"the contour has {len(doc['contour'])} points; at most "
                        f"{MAX_CONTOUR_POINTS} are allowed")
    contour = [point(p, f"contour point {i + 1}") for i, p in enumerate(doc["contour"])]
    handles_doc = doc.get("handles", [])
    if not isinstance(handles_doc, list):
        raise UserError("the project's 'handles' must be a list")
    if len(handles_doc) > MAX_HANDLES:
        raise UserError(f"the project has {len(handles_doc)} handles; at most {MAX_HANDLES} "
                        "are allowed")
    handles = []
    for i, h in enumerate(handles_doc):
        if not isinstance(h, dict) or "rest" not in h:
            raise UserError(f"handle {i + 1} must be an object with 'rest' and 'target'")
        rest = point(h["rest"], f"handle {i + 1} rest")
        handles.append(Handle(rest, point(h.get("target", h["rest"]), f"handle {i + 1} target")))
    mesh = doc.get("mesh") or {}
    sal = doc.get("saliency") or {}
    params = doc.get("params") or {}
    if not all(isinstance(v, dict) for v in (mesh, sal, params)):
        raise UserError("the project's 'mesh', 'saliency' and 'params' must be objects")
    max_area = number(mesh.get("max_area"), "mesh.max_area", defaults.MAX_AREA)
    if max_area <= 0:
        raise UserError("mesh.max_area must be positive")
    lambda_s = number(params.get("lambda_s"), "params.lambda_s", defaults.LAMBDA_S)
    lambda_r = number(params.get("lambda_r"), "params.lambda_r", defaults.LAMBDA_R)
    if not 0 < lambda_s < lambda_r <= 1:
        raise UserError(f"params need 0 < lambda_s < lambda_r <= 1 (got {lambda_s:g} and "
                        f"{lambda_r:g})")
    eta = number(params.get("eta"), "params.eta", defaults.ETA)
    if not eta > 0:
        raise UserError("params.eta must be positive")
    extra = {k: v for k, v in doc.items()
             if k not in ("image", "contour", "handles", "mesh", "saliency", "params")}
    return Project(
        image=(path.parent / doc["image"]),
        contour=contour, handles=handles, max_area=max_area,
        saliency_enabled=bool(sal.get("enabled", True)),
        lambda_s=lambda_s, lambda_r=lambda_r, eta=eta, extra=extra,
    )


def image_outside(project_path: str | Path, image: str | Path) -> bool:
    """Whether a project's image (``image`` as :attr:`Project.image` holds it, joined to the
    project's folder) lies outside that folder: an absolute or ``..`` path leading
    elsewhere, or a symlink (the file's or a folder's on the way) pointing elsewhere.
    Loading such an image needs the user's consent: a shared project could otherwise
    pull any file the user can read into its pictures."""
    return not Path(image).resolve().is_relative_to(Path(project_path).parent.resolve())

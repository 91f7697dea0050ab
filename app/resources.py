"""The shaders and sample assets, read through :mod:`importlib.resources` (the same
calls for an installed, an editable and a zipped install)."""
from __future__ import annotations

from importlib.resources import as_file, files
from importlib.resources.abc import Traversable
from pathlib import Path


def resource_dir(kind: str) -> Traversable:
    """The ``shaders`` or ``assets`` package's files."""
    return files(f"ebd.{kind}")


def shader_source(name: str) -> str:
    """The text of a GLSL file in ``shaders/``."""
    return resource_dir("shaders").joinpath(name).read_text(encoding="utf-8")


def asset_path(name: str) -> Path:
    """A file shipped in ``assets/``, as a path on disk (the samples are opened by path)."""
    with as_file(resource_dir("assets").joinpath(name)) as path:
        return Path(path)

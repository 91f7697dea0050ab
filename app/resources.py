"""Locating the shaders and sample assets, installed or in a source checkout."""
from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def resource_dir(kind: str) -> Path:
    """The ``shaders`` or ``assets`` folder: inside the installed package, else the checkout's."""
    for candidate in (_PACKAGE / kind, _PACKAGE.parent / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"the program's {kind} folder is missing")


def shader_source(name: str) -> str:
    """The text of a GLSL file in ``shaders/``."""
    return (resource_dir("shaders") / name).read_text(encoding="utf-8")


def asset_path(name: str) -> Path:
    """A file shipped in ``assets/``."""
    return resource_dir("assets") / name

"""The one dispatch of output kinds by an output's name, for the command line and the
editor alike: each caller says which kinds it takes, and an output of another kind is
refused in one line naming what it takes."""
from __future__ import annotations

import os
from pathlib import Path

from ebd.errors import UserError
from ebd.exports.frames import export_kind
from ebd.exports.mesh.motion import mesh_export_kind
from ebd.exports.openraster import is_openraster
from ebd.io.files import IMAGE_FORMATS, image_format

#: A picture (PNG or JPEG).
PICTURE = "picture"
#: OpenRaster: a layer per object and the background.
LAYERED = "layered"
#: The deformed mesh for engines: glTF (.glb, .gltf) or Spine JSON.
MESH = "mesh"
#: The MESH.json document.
MESH_JSON = "mesh-json"
#: An animation's frames: an animated GIF, an MP4, or a folder of PNG frames.
GIF, MP4, FRAMES = "gif", "mp4", "png"
#: The names that give each kind of still output.
SUFFIXES = {PICTURE: tuple(sorted(IMAGE_FORMATS)), LAYERED: (".ora",),
            MESH: (".glb", ".gltf", ".spine.json"), MESH_JSON: (".json",)}


def output_kind(path: str | os.PathLike, takes: tuple[str, ...]) -> str:
    """The kind of output ``path`` names, one of ``takes``; a UserError otherwise (the
    picture's or the frames' own message where the caller takes those)."""
    name = os.fspath(path)
    suffix = Path(name).suffix.lower()
    if mesh_export_kind(name) is not None:
        kind = MESH
    elif suffix == ".json" and not name.lower().endswith(".spine.json"):
        kind = MESH_JSON
    elif is_openraster(name):
        kind = LAYERED
    elif suffix in IMAGE_FORMATS:
        kind = PICTURE
    else:
        kind = None
    if kind in takes:
        return kind
    if {GIF, MP4, FRAMES} & set(takes):
        try:
            frames = export_kind(name)  # refuses what no frames export writes
        except UserError:
            if MESH_JSON not in takes:
                raise
            raise UserError(f"cannot write {name}: use a .gif, .mp4, .glb, .gltf, "
                            ".spine.json or .json (MESH.json) file, or a folder for PNG "
                            "frames") from None
        if frames in takes:
            return frames
    if PICTURE in takes:
        if os.path.isdir(name):
            raise UserError(f"cannot write {name}: it is a folder")
        if takes == (PICTURE,):
            image_format(name)  # refuses an unknown type, naming the picture types
        names = [n for kind in takes for n in SUFFIXES.get(kind, ())]
        raise UserError(f"cannot write {name}: unknown output type {suffix or '(none)'} "
                        f"(use {', '.join(names)})")
    raise UserError(f"cannot write {name}: not an output of this kind here (use "
                    f"{', '.join(takes)})")

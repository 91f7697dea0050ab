"""glTF 2.0 exports, written with pygltflib: ``.glb``, or ``.gltf`` with its ``.bin``.

One mesh (and node) per object: its rest vertices, its texture coordinates (the rest
vertices over the image's size) and the image as an embedded PNG texture with its
alpha, unlit (``KHR_materials_unlit``), both faces drawn, blended where the image has
transparency. An animation is one morph
target per frame (that frame's vertices minus the rest vertices) and one ``weights``
channel per object sampled at the frame rate: at frame f's time, f / fps, frame f's
target weighs 1 and every other 0, so a viewer shows exactly the solved frames, and
between two frames it blends the two linearly. A still is its pose as the mesh itself.

Coordinates: metres, :data:`METRES_PER_PIXEL` a pixel, x right, y up, z toward the
viewer; the canvas's bottom-left corner is the origin (:mod:`ebd.exports.mesh.motion`):
the image's, or a canvas grown to fit the deformed objects, with the image at its
offset and the offset recorded in the scene's ``extras``. Each
object's node stands at the centre of its rest vertices' bounding box (its vertices
are relative to it, so that float32 keeps them to 1e-5 px) and :data:`DEPTH_STEP` in
front of the object drawn before it.
"""
from __future__ import annotations

import os
from typing import Sequence
from urllib.parse import quote

import numpy as np
import pygltflib as gl

from ebd.exports.mesh.motion import ObjectMotion, Placement, export_files, png_bytes, y_up
from ebd.io.files import atomic_write_all

#: The size of an image pixel in metres: a 1000-pixel picture is 1 m wide.
METRES_PER_PIXEL = 0.001
#: How far (metres) each object's node stands in front of the one drawn before it: a
#: tenth of a pixel, so that viewers that sort transparent meshes by depth keep the
#: drawing order.
DEPTH_STEP = 1e-4
GENERATOR = "ebd-editor (pygltflib)"
_COMPONENTS = {np.dtype(np.float32): gl.FLOAT, np.dtype(np.uint32): gl.UNSIGNED_INT}


class _Buffer:
    """The one binary buffer of a document, laid out as views are added (each 4-byte
    aligned), and the accessors into it."""

    def __init__(self, doc: gl.GLTF2):
        self.doc = doc
        self.data = bytearray()

    def view(self, data: bytes, target: int | None = None) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        self.doc.bufferViews.append(gl.BufferView(buffer=0, byteOffset=len(self.data),
                                                  byteLength=len(data), target=target))
        self.data += data
        return len(self.doc.bufferViews) - 1

    def accessor(self, array: np.ndarray, kind: str, target: int | None = None,
                 bounds: bool = False) -> int:
        """An accessor of ``array`` (float32 or uint32; (N,) for SCALAR, (N, k) for a
        VECk), with its exact min and max where ``bounds``."""
        array = np.ascontiguousarray(array)
        acc = gl.Accessor(bufferView=self.view(array.tobytes(), target),
                          componentType=_COMPONENTS[array.dtype], count=len(array), type=kind)
        if bounds:
            acc.min = np.atleast_1d(array.min(axis=0)).tolist()
            acc.max = np.atleast_1d(array.max(axis=0)).tolist()
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def padded(self) -> bytes:
        """The buffer's bytes, padded to a multiple of 4."""
        return bytes(self.data) + b"\0" * (-len(self.data) % 4)

    def one_hot(self, n: int) -> int:
        """An accessor of n x n weights, row f of them one at f and zero elsewhere: a
        sparse accessor over zeros with the n ones."""
        indices = np.arange(n, dtype=np.uint32) * np.uint32(n + 1)
        sparse = gl.Sparse(
            count=n,
            indices=gl.AccessorSparseIndices(bufferView=self.view(indices.tobytes()),
                                             componentType=gl.UNSIGNED_INT),
            values=gl.AccessorSparseValues(bufferView=self.view(
                np.ones(n, dtype=np.float32).tobytes())))
        self.doc.accessors.append(gl.Accessor(bufferView=None, byteOffset=None,
                                              componentType=gl.FLOAT, count=n * n,
                                              type=gl.SCALAR, sparse=sparse))
        return len(self.doc.accessors) - 1


def _vec3(xy: np.ndarray) -> np.ndarray:
    """(..., 2) metres as float32 (N, 3) with z 0."""
    xy = xy.reshape(-1, 2)
    return np.column_stack([xy, np.zeros(len(xy))]).astype(np.float32)


def document(motions: Sequence[ObjectMotion], png: bytes, size: tuple[int, int],
             fps: float, still: bool, transparent: bool = True,
             place: Placement | None = None) -> tuple[gl.GLTF2, bytes]:
    """The glTF document of ``motions`` over a ``size`` (W, H) image given as ``png``
    (blended where ``transparent``, else opaque), on the canvas ``place`` (None: the
    image's), and its binary buffer. With ``still``, each object's first frame is its
    mesh."""
    w, h = size
    place = place or Placement(size)
    lift = np.array(place.lift(h), dtype=np.float64)
    doc = gl.GLTF2(asset=gl.Asset(version="2.0", generator=GENERATOR), scene=0)
    buf = _Buffer(doc)
    doc.images = [gl.Image(bufferView=buf.view(png), mimeType="image/png", name="image")]
    doc.samplers = [gl.Sampler(magFilter=gl.LINEAR, minFilter=gl.LINEAR,
                               wrapS=gl.CLAMP_TO_EDGE, wrapT=gl.CLAMP_TO_EDGE)]
    doc.textures = [gl.Texture(sampler=0, source=0)]
    doc.extensionsUsed = ["KHR_materials_unlit"]
    doc.materials = [gl.Material(
        name="image", doubleSided=True, alphaMode=gl.BLEND if transparent else gl.OPAQUE,
        pbrMetallicRoughness=gl.PbrMetallicRoughness(
            baseColorTexture=gl.TextureInfo(index=0), metallicFactor=0.0, roughnessFactor=1.0),
        extensions={"KHR_materials_unlit": {}})]
    frames = len(motions[0].frames)
    for k, m in enumerate(motions):
        rest = (y_up(m.rest, h) + lift) * METRES_PER_PIXEL
        poses = (y_up(m.frames, h) + lift) * METRES_PER_PIXEL
        centre = (rest.min(axis=0) + rest.max(axis=0)) / 2
        base = poses[0] if still else rest
        attributes = gl.Attributes(
            POSITION=buf.accessor(_vec3(base - centre), gl.VEC3, gl.ARRAY_BUFFER, bounds=True),
            TEXCOORD_0=buf.accessor((m.rest / np.array([w, h])).astype(np.float32), gl.VEC2,
                                    gl.ARRAY_BUFFER))
        targets = [] if still else [
            gl.Attributes(POSITION=buf.accessor(_vec3(pose - rest), gl.VEC3, gl.ARRAY_BUFFER,
                                                bounds=True)) for pose in poses]
        indices = buf.accessor(m.triangles.reshape(-1).astype(np.uint32), gl.SCALAR,
                               gl.ELEMENT_ARRAY_BUFFER)
        weights = [] if still else [1.0] + [0.0] * (frames - 1)
        doc.meshes.append(gl.Mesh(name=m.name, weights=weights, primitives=[gl.Primitive(
            attributes=attributes, indices=indices, material=0, targets=targets)]))
        doc.nodes.append(gl.Node(name=m.name, mesh=k,
                                 translation=[*map(float, centre), k * DEPTH_STEP]))
    doc.scenes = [gl.Scene(nodes=list(range(len(motions))))]
    if place.grown(size):  # where the image lies on the canvas, for readers that ask
        doc.scenes[0].extras = {"image_size": [w, h], "canvas_size": list(place.size),
                                "canvas_offset": list(place.offset)}
    if not still:
        times = buf.accessor((np.arange(frames) / fps).astype(np.float32), gl.SCALAR,
                             bounds=True)
        weights_out = buf.one_hot(frames)
        doc.animations = [gl.Animation(
            name="animation",
            samplers=[gl.AnimationSampler(input=times, output=weights_out,
                                          interpolation=gl.ANIM_LINEAR) for _ in motions],
            channels=[gl.AnimationChannel(sampler=k, target=gl.AnimationChannelTarget(
                node=k, path="weights")) for k in range(len(motions))])]
    blob = buf.padded()
    doc.buffers = [gl.Buffer(byteLength=len(blob))]
    return doc, blob


def save(path: str | os.PathLike, motions: Sequence[ObjectMotion], image: np.ndarray,
         fps: float, still: bool, place: Placement | None = None) -> None:
    """Write ``motions`` over ``image`` on the canvas ``place`` as a ``.glb``, or a
    ``.gltf`` and its ``.bin``, atomically (every file or none)."""
    h, w = image.shape[:2]
    doc, blob = document(motions, png_bytes(image), (w, h), fps, still,
                         transparent=bool((image[..., 3] < 255).any()), place=place)
    files = export_files(path)
    if len(files) == 1:
        doc.set_binary_blob(blob)
        atomic_write_all([(files[0], lambda tmp: doc.save_binary(str(tmp)))])
        return
    doc.buffers[0].uri = quote(os.fsencode(files[1].name))  # the name's bytes (RFC 3986)
    text = doc.gltf_to_json()
    atomic_write_all([(files[0], lambda tmp: tmp.write_text(text, encoding="utf-8")),
                      (files[1], lambda tmp: tmp.write_bytes(blob))])


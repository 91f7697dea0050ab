"""Objects' outlines made from pixels: traced from an alpha channel, proposed by GrabCut
from a rough selection, grown by some pixels; and the masks of outlines.

Coordinates are image pixels with pixel ``(x, y)`` covering ``[x, x + 1] x [y, y + 1]``,
its centre at ``(x + 0.5, y + 0.5)``: the renderer's texture coordinates. A pixel
belongs to a region when its centre does (:func:`region_mask`).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np
import shapely
from PIL import Image, ImageDraw

from ebd.errors import UserError
from ebd.solver.limits import MAX_GRABCUT_PIXELS
from ebd.solver.trimesh import ContourError, TriMesh, validate_contour, validate_holes

#: Opaque parts (after the tracing's dilation) smaller than this many pixels, away from
#: the object, are specks and left out; holes smaller than this are pinholes and filled.
MIN_AREA = 16.0
#: How far (px) :func:`trace_alpha` simplifies an outline by default.
TRACE_TOLERANCE = 0.6
#: The largest ``tolerance`` (px) :func:`trace_alpha` simplifies within.
MAX_TOLERANCE = 8.0
#: GrabCut's iterations: OpenCV's sample uses 5; each costs about as much as the first.
MAX_GRABCUT_ITERATIONS = 20
#: The margin (a fraction of the selection's larger side, and at least 16 px) around a
#: selection that GrabCut reads its background from.
GRABCUT_MARGIN = 0.25
#: The largest expansion (px).
MAX_EXPANSION = 100.0


def _frozen(points) -> np.ndarray:
    arr = np.array(points, dtype=np.float64).reshape(-1, 2)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Outline:
    """A shape: its ``contour`` (C, 2) and the ``holes`` it leaves out (each (K, 2)),
    read-only copies."""

    contour: np.ndarray
    holes: tuple[np.ndarray, ...] = field(default=())

    def __post_init__(self) -> None:
        object.__setattr__(self, "contour", _frozen(self.contour))
        object.__setattr__(self, "holes", tuple(_frozen(h) for h in self.holes))

    def polygon(self) -> shapely.Polygon:
        """The shape as a shapely polygon."""
        return shapely.Polygon(self.contour, list(self.holes))

    def scaled(self, factors) -> "Outline":
        """The outline with x and y scaled by ``factors`` (another image size)."""
        return Outline(self.contour * factors, tuple(h * factors for h in self.holes))


# --- masks ---------------------------------------------------------------------------------


def polygon_mask(contour: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Boolean mask (H, W) of the pixels whose centres lie inside a polygon."""
    return region_mask(contour, (), size)


def region_mask(contour: np.ndarray, holes, size: tuple[int, int]) -> np.ndarray:
    """Boolean mask (H, W) of the pixels of a ``size`` = (W, H) image whose centres lie
    inside ``contour`` or on it, and not inside one of its ``holes``: the pixels a mesh
    of the shape covers (a hole shows the background).

    Pillow fills the polygons first, which is off by up to a pixel at the edges (it
    rounds and fills the pixels its edges pass through); the pixels within 2 px of the
    filled edge are then decided by their centres (GEOS, through shapely).
    """
    im = Image.new("L", size, 0)
    draw = ImageDraw.Draw(im)
    draw.polygon(_shifted(contour), fill=255)
    for hole in holes:
        draw.polygon(_shifted(hole), fill=0)
    guess = np.array(im)
    near = np.ones((5, 5), np.uint8)
    ys, xs = np.nonzero(cv2.dilate(guess, near) != cv2.erode(guess, near))
    region = shapely.Polygon(np.asarray(contour, float), [np.asarray(h, float) for h in holes])
    shapely.prepare(region)
    mask = guess > 0
    mask[ys, xs] = shapely.intersects_xy(region, xs + 0.5, ys + 0.5)
    return mask


def _shifted(poly) -> list[tuple[float, float]]:
    """A polygon in Pillow's frame, where pixel (x, y) is the point (x, y)."""
    return [(float(x) - 0.5, float(y) - 0.5) for x, y in poly]


# --- alpha ---------------------------------------------------------------------------------


def alpha_channel(image: np.ndarray, has_alpha: bool = True) -> np.ndarray:
    """The (H, W) uint8 alpha of an (H, W, 4) image, or a UserError when it has none."""
    if not has_alpha or image.ndim != 3 or image.shape[2] != 4:
        raise UserError("the image has no alpha channel: an object from alpha needs a "
                        "cut-out with transparency (a PNG with alpha)")
    return image[..., 3]


def trace_alpha(alpha: np.ndarray, tolerance: float = TRACE_TOLERANCE) -> Outline:
    """The outline of an alpha channel's opaque region: every pixel with alpha > 0
    (anti-aliased edges included) of its largest part (the most such pixels, after the
    growing below, which joins parts closer than about 2 px), with its holes.

    The region is grown by ``k = floor(tolerance * sqrt(2)) + 1`` px (each pixel's four
    neighbours, k times) before it is traced through its border pixels' centres, which
    puts every pixel of the region at least ``k / sqrt(2)`` px inside the outline; the
    outline is then simplified within ``tolerance`` px (Douglas-Peucker, keeping it
    simple), so every such pixel's centre stays inside. A tolerance under 0.707 px grows
    the region by one pixel alone, close enough that meshes down to 5 px^2 triangles
    have no triangle over transparent pixels alone (grown by two, 1 px, they had dozens
    at 5 px^2; tests/test_outline.py counts both). Other parts smaller than ``MIN_AREA``
    (specks) are left out, and holes smaller than that (pinholes) filled. A UserError
    says when the alpha is empty or opaque everywhere.
    """
    alpha = np.asarray(alpha)
    if alpha.ndim != 2 or alpha.dtype != np.uint8 or alpha.size == 0:
        raise UserError("the alpha channel must be an (H, W) array of 8-bit values")
    if not 0.0 <= tolerance <= MAX_TOLERANCE:
        raise UserError(f"the tracing tolerance must be from 0 to {MAX_TOLERANCE:g} px")
    opaque = alpha > 0
    if not opaque.any():
        raise UserError("the image's alpha channel is empty (transparent everywhere): it "
                        "outlines no object")
    if opaque.all():
        raise UserError("the image is opaque everywhere: its alpha channel outlines no "
                        "object")
    return trace_mask(opaque, int(np.floor(tolerance * np.sqrt(2))) + 1, tolerance)


def trace_mask(mask: np.ndarray, grow: int, tolerance: float) -> Outline:
    """The outline of a boolean mask's largest part, with its holes: the mask grown by
    ``grow`` px (a diamond) first, its 8-connected part that holds the most of the
    mask's pixels traced and the outline simplified within
    ``tolerance`` px; clipped to the image (see :func:`trace_alpha`)."""
    h, w = mask.shape
    pad = grow + 2  # the grown region's outline may leave the image; clipped at the end
    region = np.pad(mask.astype(np.uint8), pad)
    if grow:
        region = cv2.dilate(region, cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)),
                            iterations=grow)
    n, labels = cv2.connectedComponents(region, connectivity=8)
    if n < 2:
        raise UserError("the mask outlines no object")
    # the part that holds the most of the mask's own pixels
    largest = 1 + int(np.argmax(np.bincount(labels[pad:pad + h, pad:pad + w][mask],
                                            minlength=n)[1:]))
    region = _no_diagonal_contacts((labels == largest).astype(np.uint8))
    chains, hierarchy = cv2.findContours(region, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    outer = [k for k in range(len(chains)) if hierarchy[0][k][3] < 0]
    if len(outer) != 1:
        raise UserError("the object's outline could not be traced")
    (top,) = outer
    rings = [chains[top][:, 0, :].astype(np.float64) + (0.5 - pad)]
    for k in range(len(chains)):
        if hierarchy[0][k][3] == top and cv2.contourArea(chains[k]) >= MIN_AREA:
            rings.append(chains[k][:, 0, :].astype(np.float64) + (0.5 - pad))
    shape = shapely.Polygon(rings[0], rings[1:])
    if tolerance > 0:
        shape = shapely.simplify(shape, tolerance, preserve_topology=True)
    return _outline_of(shapely.intersection(shape, shapely.box(0, 0, w, h)))


def _no_diagonal_contacts(region: np.ndarray) -> np.ndarray:
    """``region`` (uint8 0/1) with every 2x2 block whose two pixels meet only at a corner
    filled, so that its traced outline never touches itself."""
    region = region.copy()
    for _ in range(64):  # each round fills a few pixels; they rarely make new corners
        a, b = region[:-1, :-1], region[:-1, 1:]
        c, d = region[1:, :-1], region[1:, 1:]
        diagonal = (a & d & ~b & ~c & 1) | (b & c & ~a & ~d & 1)
        if not diagonal.any():
            return region
        fill = np.zeros_like(region)
        for dy in (0, 1):
            for dx in (0, 1):
                fill[dy:dy + diagonal.shape[0], dx:dx + diagonal.shape[1]] |= diagonal
        region |= fill
    raise UserError("the object's outline could not be traced")


def _outline_of(shape) -> Outline:
    """The largest polygon of a shapely geometry as an outline, its holes checked (one
    that Triangle could not use is filled)."""
    polygons = [g for g in shapely.get_parts(shape) if isinstance(g, shapely.Polygon)]
    polygons = [g for g in polygons if g.area > 0]
    if not polygons:
        raise UserError("the mask outlines no object")
    largest = max(polygons, key=lambda g: g.area)
    try:
        contour = validate_contour(np.asarray(largest.exterior.coords)[:-1])
    except ContourError as exc:
        raise UserError(f"the object's outline could not be traced: {exc}") from None
    holes = []
    for ring in largest.interiors:
        hole = shapely.Polygon(ring)
        if hole.area < MIN_AREA:
            continue
        try:
            holes.extend(validate_holes([np.asarray(ring.coords)[:-1]], contour))
        except ContourError:
            continue  # a hole the simplification made touch the contour: kept filled
    try:
        holes = list(validate_holes(holes, contour))
    except ContourError:  # two holes touching: both filled rather than a mesh refused
        holes = []
    return Outline(contour, tuple(holes))


# --- expansion ------------------------------------------------------------------------------


def expand(outline: Outline, pixels: float, size: tuple[int, int]) -> Outline:
    """The outline grown by ``pixels`` px on every side (a round buffer: its holes shrink,
    and vanish once closed), clipped to an image of ``size`` (W, H); the same outline for
    0. Every point within ``pixels`` of the shape is inside the result, within about
    0.3 px (its arcs are chords, 16 to a quarter circle, and the grown outline is
    simplified within 0.25 px to keep its point count down)."""
    if not 0.0 <= pixels <= MAX_EXPANSION:
        raise UserError(f"the expansion must be from 0 to {MAX_EXPANSION:g} px "
                        f"(got {pixels:g})")
    if pixels == 0:
        return outline
    w, h = size
    grown = shapely.buffer(outline.polygon(), pixels, quad_segs=16)
    grown = shapely.simplify(grown, 0.25, preserve_topology=True)
    return _outline_of(shapely.intersection(grown, shapely.box(0, 0, w, h)))


# --- GrabCut --------------------------------------------------------------------------------


def grabcut_outline(image: np.ndarray, rect: tuple | None = None,
                    lasso: np.ndarray | None = None, iterations: int = 5) -> Outline:
    """The outline of the object OpenCV's GrabCut finds in a rough selection of ``image``
    (H, W, 3 or 4, uint8): a rectangle ``rect`` = (x0, y0, x1, y1) around it, or a
    ``lasso`` polygon (K, 2) around it (outside it is background, inside probably the
    object).

    GrabCut runs on the selection and a margin around it, reduced to at most
    ``MAX_GRABCUT_PIXELS``; the object's mask is enlarged back, cleaned (opened and
    closed, its largest part) and traced (simplified within 1 px). A UserError says when
    the selection is unusable or nothing is found in it.
    """
    if (rect is None) == (lasso is None):
        raise UserError("select the object with a rectangle or a lasso")
    if not 1 <= iterations <= MAX_GRABCUT_ITERATIONS:
        raise UserError(f"GrabCut's iterations must be from 1 to {MAX_GRABCUT_ITERATIONS}")
    h, w = image.shape[:2]
    if lasso is not None:
        poly = np.asarray(lasso, dtype=np.float64).reshape(-1, 2)
        if len(poly) < 3 or not np.isfinite(poly).all():
            raise UserError("the lasso needs at least 3 points")
        (x0, y0), (x1, y1) = poly.min(axis=0), poly.max(axis=0)
    else:
        x0, y0, x1, y1 = (float(v) for v in rect)
        x0, x1 = sorted((x0, x1))
        y0, y1 = sorted((y0, y1))
        if not np.isfinite([x0, y0, x1, y1]).all():
            raise UserError("the selection has no finite corners")
    x0, y0 = max(0.0, x0), max(0.0, y0)
    x1, y1 = min(float(w), x1), min(float(h), y1)
    if x1 - x0 < 8 or y1 - y0 < 8:
        raise UserError("the selection is too small (or outside the image): draw it around "
                        "the object, at least 8 px each way")
    margin = max(16.0, GRABCUT_MARGIN * max(x1 - x0, y1 - y0))
    cx0, cy0 = int(max(0, np.floor(x0 - margin))), int(max(0, np.floor(y0 - margin)))
    cx1, cy1 = int(min(w, np.ceil(x1 + margin))), int(min(h, np.ceil(y1 + margin)))
    crop = np.ascontiguousarray(image[cy0:cy1, cx0:cx1, :3])
    scale = min(1.0, float(np.sqrt(MAX_GRABCUT_PIXELS / crop[..., 0].size)))
    small_size = (max(1, round(crop.shape[1] * scale)), max(1, round(crop.shape[0] * scale)))
    small = cv2.resize(crop, small_size, interpolation=cv2.INTER_AREA) if scale < 1 else crop
    sx, sy = small_size[0] / crop.shape[1], small_size[1] / crop.shape[0]
    mask = np.zeros(small.shape[:2], np.uint8)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    bgr = cv2.cvtColor(small, cv2.COLOR_RGB2BGR)
    cv2.setRNGSeed(0)  # GrabCut's k-means start: the same proposal for the same selection
    try:
        if lasso is not None:
            inside = polygon_mask((poly - (cx0, cy0)) * (sx, sy), small_size)
            mask[:] = cv2.GC_BGD
            mask[inside] = cv2.GC_PR_FGD
            if inside.all() or not inside.any():
                raise UserError("the lasso must leave some of the image outside it")
            cv2.grabCut(bgr, mask, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
        else:
            box = (int((x0 - cx0) * sx), int((y0 - cy0) * sy),
                   max(1, int((x1 - x0) * sx)), max(1, int((y1 - y0) * sy)))
            cv2.grabCut(bgr, mask, box, bgd, fgd, iterations, cv2.GC_INIT_WITH_RECT)
    except cv2.error as exc:
        raise UserError(f"GrabCut failed on this selection ({_cv2_reason(exc)}); draw it "
                        "around the object with some background inside") from None
    found = np.where((mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD), 255, 0).astype(np.uint8)
    if scale < 1:
        found = cv2.resize(found, (crop.shape[1], crop.shape[0]),
                           interpolation=cv2.INTER_LINEAR)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    found = cv2.morphologyEx(found, cv2.MORPH_OPEN, disc)
    found = cv2.morphologyEx(found, cv2.MORPH_CLOSE, disc) > 127
    if np.count_nonzero(found) < MIN_AREA:
        raise UserError("GrabCut found no object in the selection: draw it closer around "
                        "the object")
    whole = np.zeros((h, w), bool)
    whole[cy0:cy1, cx0:cx1] = found
    return trace_mask(whole, 0, 1.0)


def _cv2_reason(exc: Exception) -> str:
    """The one-line reason of an OpenCV error."""
    text = str(exc).strip().splitlines()
    return text[-1].strip() if text else "an OpenCV error"


# --- measurement ---------------------------------------------------------------------------


class Coverage(NamedTuple):
    """How well a mesh fits an alpha channel: ``empty_triangles``, the triangles that
    cover no pixel with alpha > 0, and ``uncovered_pixels``, the pixels with alpha > 0
    whose centres no triangle covers."""

    empty_triangles: int
    uncovered_pixels: int


def coverage(mesh: TriMesh, alpha: np.ndarray, step: float = 0.25) -> Coverage:
    """Count a mesh's empty triangles and the opaque pixels it leaves out (see
    :class:`Coverage`). A triangle covers the pixels that hold any of its points; it is
    sampled at points ``step`` px apart (vertices and edges included), which errs
    towards empty."""
    h, w = alpha.shape
    tri = mesh.points[mesh.triangles]  # (T, 3, 2)
    longest = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
    divisions = np.maximum(1, np.ceil(longest / step)).astype(int)
    empty = 0
    for n in np.unique(divisions):
        which = np.flatnonzero(divisions == n)
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n  # (S, 3)
        samples = np.einsum("sk,tkd->tsd", bary, tri[which])
        x = np.clip(np.floor(samples[..., 0]).astype(int), 0, w - 1)
        y = np.clip(np.floor(samples[..., 1]).astype(int), 0, h - 1)
        empty += int(np.count_nonzero((alpha[y, x] > 0).sum(axis=1) == 0))
    ys, xs = np.nonzero(alpha > 0)
    tree = shapely.STRtree(shapely.polygons(tri))
    hits = tree.query(shapely.points(xs + 0.5, ys + 0.5), predicate="intersects")
    uncovered = len(xs) - len(np.unique(hits[0]))
    return Coverage(empty, uncovered)


def trace_alpha_objects(project, image: np.ndarray, has_alpha: bool,
                        layer_alphas: Mapping | None = None) -> None:
    """Give each of ``project``'s objects whose contour is ``"alpha"`` the outline traced
    from ``image``'s alpha channel (:func:`trace_alpha`), or an object with a ``layer``
    the outline of that layer's alpha (``layer_alphas``: each layer's ``alpha`` and its
    ``origin`` on the image, by name), in place; a UserError when an alpha is not
    usable."""
    traced: dict[str | None, Outline] = {}
    for obj in project.objects:
        if not obj.from_alpha:
            continue
        if obj.layer not in traced:
            traced[obj.layer] = (trace_alpha(alpha_channel(image, has_alpha))
                                 if obj.layer is None else trace_layer(obj.layer,
                                                                       layer_alphas[obj.layer]))
        outline = traced[obj.layer]
        obj.contour = [tuple(map(float, p)) for p in outline.contour]
        obj.holes = [[tuple(map(float, p)) for p in h] for h in outline.holes]


def trace_layer(name: str, part) -> Outline:
    """The outline of a layer's alpha (``part``: its ``alpha`` and the ``origin`` of that
    on the image, :class:`ebd.psd.LayerAlpha`), on the image."""
    try:
        outline = trace_alpha(part.alpha)
    except UserError as exc:
        raise UserError(f"layer {name!r}: {exc}") from None
    return Outline(outline.contour + part.origin, tuple(h + part.origin for h in outline.holes))

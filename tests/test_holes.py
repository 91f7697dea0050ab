"""Meshes with holes (ebd.solver.trimesh): the region inside the contour and outside
its holes, the holes' checks, handles in holes, and meshes without holes unchanged."""
import hashlib

import numpy as np
import pytest
import shapely

from ebd.solver.conformal_start import coarse_mesh
from ebd.solver.deform import DeformSolver
from ebd.solver.trimesh import (
    ContourError,
    estimate_vertices,
    max_area_for_vertices,
    polygon_area,
    triangulate,
)


def _circle(r, cx=200.0, cy=150.0, n=64):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=1)


OUTER = _circle(120)
HOLE = _circle(40)[::-1]  # either orientation is accepted
SQUARE = np.array([(0, 0), (400, 0), (400, 300), (0, 300)], float)
TWO = (np.array([(50, 50), (150, 50), (150, 150), (50, 150)], float),
       _circle(50, 280, 150, 40))


def _digest(*arrays) -> str:
    return hashlib.sha256(b"".join(a.tobytes() for a in arrays)).hexdigest()[:16]


def test_meshes_without_holes_are_unchanged():
    """The meshes (and their coarse start) and estimates of before holes existed: the
    digests were taken from the code without holes."""
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    ellipse = np.stack([200 + 150 * np.cos(t), 120 + 80 * np.sin(t)], 1)
    cup = [(0, 0), (300, 0), (300, 60), (150, 30), (0, 60)]
    m = triangulate(ellipse, [(200, 120)], 40.0)
    assert (len(m.points), _digest(m.points, m.triangles, m.handles)) == (809, "6e6372eb91b10263")
    assert m.holes == ()
    m = triangulate(cup, [(10, 5)], 25.0)
    assert _digest(m.points, m.triangles, m.handles) == "12f2ccf12e38e632"
    m = triangulate(ellipse, [(200, 120)], 3.0)
    assert _digest(m.points, m.triangles, m.handles) == "7a263e8c9057e64d"
    c = coarse_mesh(m)
    assert _digest(c.points, c.triangles) == "016f210ece36ad62"
    assert estimate_vertices(ellipse, 40.0) == 794.820581647095
    assert max_area_for_vertices(np.asarray(cup, float), 1000) == 11.526509292137572


@pytest.mark.parametrize("outer, holes", [(OUTER, (HOLE,)), (SQUARE, TWO)])
def test_the_mesh_covers_the_region_outside_the_holes(outer, holes):
    mesh = triangulate(outer, [(200, 40)], 30.0, holes=holes)
    assert len(mesh.holes) == len(holes)
    region = shapely.Polygon(outer, [h for h in holes])
    area = mesh.areas()
    assert (area > 0).all()
    assert area.sum() == pytest.approx(region.area, rel=1e-8)  # coordinates snapped
    centroids = mesh.points[mesh.triangles].mean(axis=1)
    assert shapely.contains_xy(region, centroids[:, 0], centroids[:, 1]).all()
    for hole in holes:  # every hole vertex is a mesh vertex
        d = np.min(np.linalg.norm(mesh.points[:, None] - hole[None], axis=2), axis=0)
        assert d.max() < 1e-6


def test_the_estimate_counts_the_holes():
    holes = (_circle(90)[::-1],)
    for area in (5.0, 20.0):
        real = len(triangulate(OUTER, (), area, holes=holes).points)
        assert estimate_vertices(OUTER, area, holes=holes) == pytest.approx(real, rel=0.15)
        assert estimate_vertices(OUTER, area) > 1.5 * real  # without them: far more
    target = 2000
    area = max_area_for_vertices(OUTER, target, holes=holes)
    assert len(triangulate(OUTER, (), area, holes=holes).points) == pytest.approx(target, rel=0.15)
    ring = abs(polygon_area(OUTER)) - abs(polygon_area(holes[0]))
    assert max_area_for_vertices(OUTER, 3, holes=holes) == pytest.approx(ring)


@pytest.mark.parametrize("holes, message", [
    ((_circle(40, 400, 150),), "hole 1 is not inside the contour"),  # crosses it
    ((_circle(40, 800, 150),), "hole 1 is not inside the contour"),  # outside
    ((np.array([(80, 150), (200, 100), (200, 200)], float),), "hole 1 is not inside"),  # touches
    ((HOLE, _circle(30, 230, 150)), "holes 1 and 2 overlap or touch"),
    ((_circle(60), _circle(20)), "holes 1 and 2 overlap or touch"),  # nested
    ((HOLE, np.array([(160, 120), (240, 190), (240, 100), (160, 170)], float)),
     "hole 2 intersects itself"),
    ((np.array([(150, 100), (250, 100)], float),), "hole 1 has 2 points"),
    (([(150, 100), (250, 100), (np.nan, 5)],), "hole 1 contains NaN"),
    (5, "the holes must be a list"),
])
def test_bad_holes_are_refused(holes, message):
    with pytest.raises(ContourError, match=message):
        triangulate(OUTER, (), 30.0, holes=holes)


def test_handles_in_holes_are_refused():
    with pytest.raises(ContourError, match="handle 2 at \\(200, 150\\) lies in a hole"):
        triangulate(OUTER, [(200, 40), (200, 150)], 30.0, holes=(HOLE,))
    mesh = triangulate(OUTER, [(200, 40)], 30.0, holes=(HOLE,))
    with pytest.raises(ContourError, match="lies in a hole"):
        mesh.with_handles([(210, 160)])
    on_edge = mesh.with_handles([(240, 150), (200, 40)])  # on the hole's edge: allowed
    assert on_edge.holes is mesh.holes and on_edge.points is mesh.points


def test_a_solver_on_a_mesh_with_a_hole_keeps_it():
    mesh = triangulate(OUTER, [(200, 40), (200, 260)], 2.0, holes=(HOLE,))
    coarse = coarse_mesh(mesh)
    assert coarse is not None and len(coarse.holes) == 1
    centroids = coarse.points[coarse.triangles].mean(axis=1)
    assert not shapely.contains_xy(shapely.Polygon(HOLE), centroids[:, 0], centroids[:, 1]).any()
    solver = DeformSolver(mesh, None, "arap")
    result = solver.solve(np.array([(200, 40), (260, 260)], float))
    assert np.isfinite(result.vertices).all()

"""The mesh density's vertex figures: the estimate made before meshing, checked against
real meshes of shapes it was not fitted to, and its inverse, the editor's vertex budget."""
import numpy as np
import pytest

from ebd.solver.trimesh import (
    estimate_vertices,
    max_area_for_vertices,
    polygon_area,
    triangulate,
)


def _lasso(radius: float, step: float, seed: int, aspect: float = 1.0) -> np.ndarray:
    """A smooth freehand outline with a point every ``step`` px or so, as the lasso draws."""
    rng = np.random.default_rng(seed)
    phase = rng.random(3) * 6
    t = np.linspace(0, 2 * np.pi, 20_000, endpoint=False)
    r = radius * (1 + 0.2 * np.sin(2 * t + phase[0]) + 0.1 * np.sin(3 * t + phase[1])
                  + 0.05 * np.sin(5 * t + phase[2]))
    dense = np.stack([aspect * r * np.cos(t), r * np.sin(t)], axis=1)
    points = [dense[0]]
    for p in dense[1:]:
        if np.linalg.norm(p - points[-1]) >= step * (1 + 0.3 * rng.random()):
            points.append(p)
    return np.array(points) - dense.min(axis=0) + 5


def _clicked(radius: float, k: int, seed: int) -> np.ndarray:
    """A polygon of ``k`` clicked points around a blob."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, k, endpoint=False) + rng.normal(0, 0.3 / k, k)
    r = radius * (1 + 0.2 * np.sin(2 * t + rng.random() * 6)) * (1 + 0.1 * rng.normal(size=k))
    p = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    return p - p.min(axis=0) + 5


SHAPES = {
    "lasso on a photo": _lasso(1800, 25, 11),
    "dense lasso": _lasso(250, 4, 12, 1.4),
    "flat lasso": _lasso(900, 15, 13, 0.35),
    "clicked polygon": _clicked(700, 9, 14),
    "clicked blob": _clicked(2500, 35, 15),
    "rectangle": np.array([[3, 3], [1203, 3], [1203, 803], [3, 803]], float),
    "L shape": np.array([[0, 0], [900, 0], [900, 150], [150, 150], [150, 700], [0, 700]],
                        float) + 4,
}


@pytest.mark.parametrize("name", SHAPES)
@pytest.mark.parametrize("target", [3_000, 10_000, 40_000])
def test_the_estimate_and_its_inverse_match_real_meshes(name, target):
    # the lassos' points alone make 800-1,400 vertices: every target is above that
    poly = SHAPES[name]
    max_area = max_area_for_vertices(poly, target)
    assert estimate_vertices(poly, max_area) == pytest.approx(target, rel=1e-6)
    real = len(triangulate(poly, (), max_area).points)
    assert real == pytest.approx(target, rel=0.12), (name, max_area, real)


def test_a_sparse_outline_at_a_thousand_vertices():
    poly = SHAPES["clicked polygon"]
    real = len(triangulate(poly, (), max_area_for_vertices(poly, 1_000)).points)
    assert real == pytest.approx(1_000, rel=0.12)


def test_the_estimate_is_no_longer_a_third_too_high():
    # the old rule (1.1 vertices per max_area) said about 11,100 where Triangle makes 8,000
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    ellipse = np.stack([305 + 300 * np.cos(t), 205 + 200 * np.sin(t)], axis=1)
    max_area = abs(polygon_area(ellipse)) / 10_000
    real = len(triangulate(ellipse, (), max_area).points)
    assert abs(estimate_vertices(ellipse, max_area) / real - 1) < 0.05


def test_the_fewest_vertices_a_shape_can_have():
    poly = SHAPES["dense lasso"]  # its 478 points alone make 1,413 vertices
    area = abs(polygon_area(poly))
    assert max_area_for_vertices(poly, 10) == area
    fewest = len(triangulate(poly, (), area).points)
    assert abs(estimate_vertices(poly, area) / fewest - 1) < 0.25

"""Pin depth: the interpolated per-vertex depth, the draw order, and what the renderers
show where objects, or one object, overlap."""
import cv2
import numpy as np
import pytest

from ebd.render.cpu_renderer import CpuRenderer
from ebd.render.renderer import MeshRenderer
from ebd.solver.deform import DeformSolver
from ebd.solver.depth import (
    DEPTH_TIE_BREAK,
    draw_order,
    interpolated_depth,
    scene_draw_order,
    tie_share,
    vertex_depth,
)
from ebd.solver.trimesh import triangulate

STRIP = [(10, 90), (250, 90), (250, 110), (10, 110)]
RED, BLUE = (255, 0, 0, 255), (0, 0, 255, 255)


@pytest.fixture(params=["gpu", "cpu"])
def renderer(request, gl_context):
    return MeshRenderer(gl_context) if request.param == "gpu" else CpuRenderer()


def rect(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def coverage(points, triangles, size):
    """Pixels whose centres the triangles at ``points`` cover (rasterised by OpenCV)."""
    mask = np.zeros((size[1], size[0]), np.uint8)
    for tri in np.rint((points[triangles] - 0.5) * 16).astype(np.int32):
        cv2.fillConvexPoly(mask, tri, 1, lineType=cv2.LINE_8, shift=4)
    return mask


def inner(mask):
    """The mask less a 3-pixel border (no outline pixel)."""
    return cv2.erode(mask, np.ones((7, 7), np.uint8)).astype(bool)


def test_one_handle_gives_its_depth_and_none_gives_zeros():
    m = triangulate(STRIP, [(20, 100)], 60)
    s = DeformSolver(m, None, "ebd")
    assert np.array_equal(interpolated_depth(s, [2.5]), np.full(len(m.points), 2.5))
    assert np.array_equal(vertex_depth(DeformSolver(triangulate(STRIP, [], 60)), []),
                          np.zeros(len(m.points)))
    with pytest.raises(ValueError, match="2 handle depths for 1"):
        vertex_depth(s, [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        vertex_depth(s, [np.nan])


@pytest.mark.parametrize("method", ["ebd", "arap", "mls"])
def test_the_depth_is_harmonic_against_a_dense_solve(method):
    m = triangulate(STRIP, [(20, 100), (240, 100), (130, 95)], 60)
    s = DeformSolver(m, None, method)
    d = np.array([1.0, -2.0, 4.0])
    z = interpolated_depth(s, d)
    L = s.L.toarray()
    free = np.setdiff1d(np.arange(len(m.points)), m.handles)
    dense = np.empty(len(m.points))
    dense[m.handles] = d
    dense[free] = np.linalg.solve(L[np.ix_(free, free)], -L[np.ix_(free, m.handles)] @ d)
    assert np.abs(z - np.clip(dense, -2, 4)).max() < 1e-9
    assert z.min() >= -2 and z.max() <= 4


def test_an_angled_handles_ring_shares_its_depth():
    m = triangulate(STRIP, [(20, 100), (240, 100)], 60)
    s = DeformSolver(m, None, "ebd", angles=[np.nan, 45.0])
    z = interpolated_depth(s, [0.0, 3.0])
    assert np.array_equal(z[s.ring_vertices], np.full(len(s.ring_vertices), 3.0))


def test_the_tie_break_is_bounded_and_grows_away_from_the_frontmost_handle():
    m = triangulate(STRIP, [(20, 100), (240, 100)], 60)
    s = DeformSolver(m, None, "ebd")
    for d in ([5.0, 5.0], [0.0, 1.0], [1e6, -3.0]):
        z, ours = interpolated_depth(s, d), vertex_depth(s, d)
        bound = DEPTH_TIE_BREAK * max(1.0, np.abs(d).max())
        assert (z - ours >= 0).all() and (z - ours < bound).all()
    share = tie_share(s, [5.0, 5.0])  # equal: the first handle is the frontmost
    assert share[m.handles[0]] == 0 and np.isclose(share.max(), 1.0)
    assert np.corrcoef(share, m.points[:, 0])[0, 1] > 0.99
    assert tie_share(s, [0.0, 1.0])[m.handles[1]] == 0


def test_the_draw_order_is_a_stable_sort_of_the_triangles_depths():
    tris = np.array([[0, 1, 2], [1, 2, 3], [2, 3, 4], [0, 3, 4]])
    z = np.array([1.0, 1.0, 1.0, 0.0, 3.0])
    order = draw_order(tris, z)
    mean = z[tris].mean(axis=1)
    assert (np.diff(mean[order]) >= 0).all()
    assert list(order) == [1, 0, 2, 3]  # 2/3, 1, then 4/3 twice in their given order


def test_the_scene_order_puts_the_later_of_equal_objects_in_front():
    a = DeformSolver(triangulate(rect(0, 0, 50, 20), [(5, 10), (45, 10)], 50), None, "ebd")
    b = DeformSolver(triangulate(rect(0, 0, 50, 20), [(45, 10), (5, 10)], 50), None, "ebd")
    order = scene_draw_order([a, b], [[1.0, 1.0], [1.0, 1.0]])
    owner = np.concatenate([np.zeros(len(a.triangles)), np.ones(len(b.triangles))])[order]
    assert (np.diff(owner) >= 0).all()  # all of a, then all of b: not interleaved
    owner = np.concatenate([np.zeros(len(a.triangles)), np.ones(len(b.triangles))])[
        scene_draw_order([a, b], [[2.0, 2.0], [1.0, 1.0]])]
    assert (np.diff(owner) <= 0).all()
    with pytest.raises(ValueError, match="1 depth lists for 2"):
        scene_draw_order([a, b], [[1.0, 1.0]])


def crossing_objects():
    """A red strip and a blue strip above it whose middle is bent down across it."""
    size = (200, 140)
    image = np.zeros((size[1], size[0], 4), np.uint8)
    image[85:115, :] = RED
    image[15:45, :] = BLUE
    red = triangulate(rect(20, 90, 180, 110), [(25, 100), (175, 100)], 30)
    blue = triangulate(rect(20, 20, 180, 40), [(25, 30), (175, 30), (100, 30)], 30)
    solvers = [DeformSolver(red, None, "arap"), DeformSolver(blue, None, "arap")]
    deformed = [solvers[0].solve(red.handle_points).vertices,
                solvers[1].solve([(25, 30), (175, 30), (100, 100)]).vertices]
    return image, size, solvers, deformed


@pytest.mark.parametrize("depths, front", [([[1.0, 1.0], [0.0, 0.0, 0.0]], RED),
                                           ([[0.0, 0.0], [1.0, 1.0, 1.0]], BLUE),
                                           ([[0.0, 0.0], [0.0, 0.0, 0.0]], BLUE),
                                           ([[2.0, 2.0], [0.0, 3.0, 1.0]], RED)])
def test_crossing_objects_show_the_one_of_higher_depth(renderer, depths, front):
    image, size, solvers, deformed = crossing_objects()
    rest = np.concatenate([s.rest for s in solvers])
    triangles = np.concatenate([solvers[0].triangles,
                                solvers[1].triangles + len(solvers[0].rest)])
    vertices = np.concatenate(deformed)
    overlap = inner(coverage(deformed[0], solvers[0].triangles, size)
                    & coverage(deformed[1], solvers[1].triangles, size))
    assert overlap.sum() > 200
    renderer.set_image(image)
    renderer.set_mesh(rest, triangles[scene_draw_order(solvers, depths)], vertices)
    shown = renderer.render(size)[overlap].astype(int)
    assert (np.abs(shown - front).max(axis=1) <= 2).all()


def folded_strip():
    """A strip held at its left end and middle, its right end turned about and dragged
    back over the middle: the end's part lies over the left part."""
    mesh = triangulate(STRIP, [(15, 100), (245, 100), (130, 100)], 30)
    solver = DeformSolver(mesh, None, "arap", angles=[0.0, 180.0, np.nan])
    return solver, solver.solve([(15, 100), (80, 100), (130, 100)]).vertices


@pytest.mark.parametrize("depths, left_in_front", [([1.0, 0.0, 0.5], True),
                                                   ([0.0, 1.0, 0.5], False),
                                                   ([0.0, 0.0, 0.0], True),
                                                   ([3.0, 3.0, 3.0], True),
                                                   ([0.0, 1.0, 1.0], False)])
def test_a_folded_strip_shows_the_part_nearer_its_frontmost_handle(renderer, depths,
                                                                   left_in_front):
    solver, vertices = folded_strip()
    size = (260, 200)
    image = np.zeros((size[1], size[0], 4), np.uint8)
    image[:, :130] = BLUE  # the left part
    image[:, 130:] = RED  # the right part, with the end
    centre = solver.rest[solver.triangles].mean(axis=1)[:, 0]
    left = coverage(vertices, solver.triangles[centre < 125], size)
    right = coverage(vertices, solver.triangles[centre > 135], size)
    overlap = inner(left & right)
    assert overlap.sum() > 300
    renderer.set_image(image)
    renderer.set_mesh(solver.rest, solver.triangles[scene_draw_order([solver], [depths])],
                      vertices)
    shown = renderer.render(size)[overlap].astype(int)
    assert (np.abs(shown - (BLUE if left_in_front else RED)).max(axis=1) <= 2).all()
    # the one-object order of vertex_depth agrees
    single = draw_order(solver.triangles, vertex_depth(solver, depths))
    renderer.set_mesh(solver.rest, solver.triangles[single], vertices)
    assert np.array_equal(renderer.render(size)[overlap].astype(int), shown)

"""Gestures that fold ARAP: flipped triangles, settle time and rigidity per method.

    .venv/bin/python -m benchmarks.bench_gestures [--quick] [--repeats N] [--scale S]
        [--only TEXT] [--methods M,...]

Gestures: bends of 90 and 180 degrees of a bar; pinned rotations of 30, 90 and 180 degrees
at the end of a bar and in its middle; a limb pulled through a body; the samples
(assets/*.ebd.json); a cartoon cactus, its head dragged and pinned; an ellipse pulled
and twisted by four handles. Methods: ``ebd-before`` (``ebd``'s local-global first stage
alone, without the fold-free stage), ``ebd``, ``arap``, ``ebd-paper``, and
libigl's SLIM (symmetric Dirichlet from the rest mesh, the handles as soft constraints,
100 iterations) where libigl is installed. Rigidity is the area-weighted mean of
``(sigma - 1)^2`` over the most detailed 30% of the triangles. Each row's settle time is
a median; ``--quick`` uses coarse meshes and one repeat; ``--scale`` multiplies the
generated meshes' largest triangle area (0.2: about 5,000 vertices on the bar, 0.1: 9,000
on the cactus); ``--only`` keeps the gestures whose name holds the text.
"""
from __future__ import annotations

import argparse
import importlib.util
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ebd.solver.deform import DeformSolver
from ebd.solver.deform_local import signed_svd
from ebd.solver.trimesh import TriMesh, flipped_triangles, triangulate

ROOT = Path(__file__).resolve().parent.parent
METHODS = ("ebd-before", "ebd", "arap", "ebd-paper", "slim")
INSTALL_LIBIGL = 'SLIM needs libigl: .venv/bin/pip install "libigl>=2.5"'


@dataclass
class Gesture:
    """A mesh, its saliency, handle targets and angles (NaN for none)."""

    name: str
    mesh: TriMesh
    saliency: np.ndarray
    targets: np.ndarray
    angles: np.ndarray


def _saliency(mesh: TriMesh) -> np.ndarray:
    return np.random.default_rng(0).random(len(mesh.triangles))


def _gesture(name, contour, handles, targets, angles, max_area) -> Gesture:
    mesh = triangulate(np.asarray(contour, float), handles, max_area)
    return Gesture(name, mesh, _saliency(mesh), np.asarray(targets, float),
                   np.asarray(angles, float))


BAR = [(100, 270), (500, 270), (500, 330), (100, 330)]


def bend(degrees: float, scale: float) -> Gesture:
    """A 400x60 bar held at its left end, its right end moved and turned along an arc."""
    theta = np.radians(degrees)
    radius = 400 / theta
    tip = (100 + radius * np.sin(theta), 300 - radius * (1 - np.cos(theta)))
    return _gesture(f"bend {degrees:g}", BAR, [(102, 272), (102, 328), (497, 300)],
                    [(102, 272), (102, 328), tip], [np.nan, np.nan, degrees], 20 * scale)


def pin_end(degrees: float, scale: float) -> Gesture:
    """The bar held at its left end, its right end pinned and turned in place."""
    return _gesture(f"pin {degrees:g} at an end", BAR, [(102, 272), (102, 328), (497, 300)],
                    [(102, 272), (102, 328), (497, 300)], [np.nan, np.nan, degrees],
                    20 * scale)


def pin_middle(degrees: float, scale: float) -> Gesture:
    """The bar held at both ends, its middle pinned and turned in place."""
    return _gesture(f"pin {degrees:g} in the middle", BAR,
                    [(102, 300), (497, 300), (300, 300)],
                    [(102, 300), (497, 300), (300, 300)], [np.nan, np.nan, degrees], 20 * scale)


def limb_through_body(scale: float) -> Gesture:
    """A body disc with an arm; the body held, the hand pulled through it."""
    theta = np.linspace(0.15, 2 * np.pi - 0.15, 48)
    disc = np.stack([300 + 120 * np.cos(theta), 300 + 120 * np.sin(theta)], 1)
    contour = np.concatenate([disc, [(600, 282), (600, 318)]])
    return _gesture("limb through body", contour, [(300, 300), (590, 300)],
                    [(300, 300), (120, 300)], [np.nan, np.nan], 25 * scale)


CACTUS = [(180, 460), (180, 300), (100, 300), (100, 160), (140, 160), (140, 260), (180, 260),
          (180, 80), (200, 60), (240, 60), (260, 80), (260, 200), (300, 200), (300, 120),
          (340, 120), (340, 240), (260, 240), (260, 460)]


def cactus_drag(scale: float) -> Gesture:
    """A cartoon cactus held at its foot, its head dragged 360 px down to the left."""
    return _gesture("cactus head dragged", CACTUS, [(220, 450), (220, 75)],
                    [(220, 450), (220 - 330, 75 + 145)], [np.nan, np.nan], 40 * scale)


def cactus_pin(degrees: float, scale: float) -> Gesture:
    """The cactus held at its foot, its head pinned and turned."""
    return _gesture(f"cactus head pin {degrees:g}", CACTUS, [(220, 450), (220, 75)],
                    [(220, 450), (220, 75)], [np.nan, degrees], 40 * scale)


def ellipse_twist(scale: float) -> Gesture:
    """An ellipse held by four handles, pulled out and twisted: the pair on its long axis
    turned 60 degrees one way about the centre, the pair on its short axis the other."""
    theta = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    contour = np.stack([300 + 150 * np.cos(theta), 300 + 100 * np.sin(theta)], 1)
    rest = np.array([(180, 300), (420, 300), (300, 220), (300, 380)], float)
    turn = np.radians([60, 60, -60, -60])
    offset = (rest - 300) * 1.3
    c, s = np.cos(turn), np.sin(turn)
    targets = 300 + np.stack([c * offset[:, 0] - s * offset[:, 1],
                              s * offset[:, 0] + c * offset[:, 1]], 1)
    return _gesture("ellipse pulled and twisted", contour, rest, targets, [np.nan] * 4,
                    25 * scale)


def generated(scale: float = 1.0) -> list[Gesture]:
    """Every generated gesture (``scale`` multiplies the meshes' largest triangle area)."""
    return ([bend(90, scale), bend(180, scale)]
            + [pin(d, scale) for pin in (pin_end, pin_middle) for d in (30, 90, 180)]
            + [limb_through_body(scale), cactus_drag(scale)]
            + [cactus_pin(d, scale) for d in (90, 180)] + [ellipse_twist(scale)])


def samples(quick: bool) -> list[Gesture]:
    """The sample projects, as their own meshes and saliency (the first object's)."""
    from ebd.jobs import deforming
    from ebd.project.document import load_project

    out = []
    for path in sorted((ROOT / "assets").glob("*.ebd.json")):
        project = load_project(path)
        if len(project.objects) != 1:
            continue
        job = deforming.prepare_project(project, "ebd")
        if quick and len(job.mesh.points) > 1500:
            continue
        out.append(Gesture(path.name, job.mesh, job.saliency,
                           np.asarray(project.targets(), float), np.asarray(job.solver.angles)))
    return out


def rigidity(mesh: TriMesh, saliency: np.ndarray, vertices: np.ndarray) -> float:
    """Area-weighted mean of ``(sigma - 1)^2`` on the most detailed 30% of the triangles."""
    from ebd.solver.trimesh import gradient_operators

    Dx, Dy = gradient_operators(mesh.points, mesh.triangles)
    _, s1, s2, _ = signed_svd(np.stack([Dx @ vertices, Dy @ vertices], axis=2))
    area = mesh.areas()
    top = saliency >= np.quantile(saliency, 0.7)
    return float(area[top] @ (((s1 - 1) ** 2 + (s2 - 1) ** 2) / 2)[top] / area[top].sum())


def solve(g: Gesture, method: str) -> tuple[np.ndarray, float]:
    """The settled vertices of a gesture by a method, and the solve's time."""
    if method == "slim":
        return slim(g)
    solver = DeformSolver(g.mesh, g.saliency, method.removesuffix("-before"), angles=g.angles)
    solver.unfolds = solver.unfolds and not method.endswith("-before")
    res = solver.solve(g.targets)
    return res.vertices, res.solve_time


def slim(g: Gesture) -> tuple[np.ndarray, float]:
    """libigl's SLIM (symmetric Dirichlet) from the rest mesh, the handles' vertices and the
    angled handles' turned one-rings as soft constraints, 100 iterations."""
    import igl

    solver = DeformSolver(g.mesh, g.saliency, "arap", angles=g.angles)
    held = solver.fixed_values(solver.vertex_targets(g.targets))
    t0 = time.perf_counter()
    data = igl.slim_precompute(np.asfortranarray(g.mesh.points, dtype=np.float64),
                               np.asfortranarray(g.mesh.triangles, dtype=np.int32),
                               np.asfortranarray(g.mesh.points, dtype=np.float64),
                               igl.MappingEnergyType.SYMMETRIC_DIRICHLET,
                               solver.fixed.astype(np.int32),
                               np.asfortranarray(held, dtype=np.float64), 1e5)
    out = igl.slim_solve(data, 100)
    return np.asarray(out)[:, :2], time.perf_counter() - t0


def libigl_installed() -> bool:
    return importlib.util.find_spec("igl") is not None


def measure(g: Gesture, method: str, repeats: int) -> tuple[int, float, float]:
    """Flipped triangles, median settle time (ms) and detail rigidity."""
    times = []
    for _ in range(repeats):
        vertices, seconds = solve(g, method)
        times.append(seconds)
    return (flipped_triangles(vertices, g.mesh.triangles), 1e3 * float(np.median(times)),
            rigidity(g.mesh, g.saliency, vertices))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="coarse meshes, one repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scale", type=float, default=None)
    parser.add_argument("--only", default="")
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    methods = [m for m in args.methods.split(",") if m in METHODS]
    if "slim" in methods and not libigl_installed():
        methods.remove("slim")
        print(INSTALL_LIBIGL)
    scale = args.scale if args.scale is not None else 4.0 if args.quick else 1.0
    gestures = [g for g in generated(scale) + samples(args.quick) if args.only in g.name]
    print("| gesture | vertices | " + " | ".join(f"{m}: flips, ms, rigidity" for m in methods)
          + " |")
    print("|---|---|" + "---|" * len(methods))
    for g in gestures:
        cells = []
        for m in methods:
            flips, ms, rigid = measure(g, m, repeats)
            cells.append(f"{flips}, {ms:.0f}, {rigid:.4f}")
        print(f"| {g.name} | {len(g.mesh.points)} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

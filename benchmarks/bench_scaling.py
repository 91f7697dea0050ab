"""Deformation cost against mesh size, with libigl's ARAP on the same meshes as the anchor.

For meshes of about 1k, 5k, 20k, 100k and 250k vertices prints a Markdown table of
medians: the precompute (``DeformSolver``), one local-global iteration, a drag event
(what the editor's solver thread does per mouse move: a start extrapolated from the
last two poses, then its 4 preview iterations), the settle (a cold solve from LSCM to
the default rule), a render of the deformed mesh at the image's size (the headless
renderer, 4x multisampling) and peak memory. Each size runs in its own process, so its
peak resident memory is its own; the increment is over the bare import, with the peak
before the render in brackets.

The shape is the coffee cup of the editor's tests, with four handles, scaled (with the
photograph under it) so that triangles of at most 25 px^2 give the vertex count: 1k
vertices is a 394x263 image, 250k a 6379x4252 one (27 megapixels). The saliency is the
photograph's own, sampled at the scaled mesh. libigl's ARAP (``igl.arap_precomputation``,
the elements energy, and ``igl.arap_solve`` with ``max_iter = 1`` repeated) runs in the
same process, after ebd, on the same mesh, handles and start; ``pip install -e ".[bench]"``
installs it. Sizes the mesh limits refuse are skipped with a note.

    .venv/bin/python -m benchmarks.bench_scaling [--sizes 1k,5k,20k] [--repeats N] [--steps N]
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from benchmarks.timing import median_time, peak_rss_mb
from ebd.errors import UserError
from ebd.model.prepare import mesh_saliency
from ebd.render.platform import check_output_size, headless_renderer
from ebd.solver.deform import DeformSolver
from ebd.solver.trimesh import ContourError, TriMesh, triangulate

ROOT = Path(__file__).resolve().parent.parent
PHOTO = ROOT / "assets" / "coffee.jpg"
SIZES = "1k,5k,20k,100k,250k"
#: The editor tests' coffee cup on the photograph, its handles, a bend of two of them
#: and one mouse move of a drag (all at scale 1, in the photograph's pixels).
CUP = np.array([(180, 80), (420, 80), (470, 180), (430, 330), (200, 330), (150, 200)], float)
HANDLES = np.array([(230, 200), (400, 200), (310, 120), (310, 290)], float)
BEND = np.array([(0, 0), (20, -10), (10, 0), (0, 0)], float)
DRAG_STEP = np.array([(0, 0), (1.5, 0.75), (0, 0), (0, 0)])
#: Largest triangle area, px^2, at every scale.
MAX_AREA = 25.0
#: Iterations per drag event: the editor's ``ITERATIONS_PER_EVENT`` (in its Qt module),
#: the first one shown at once.
PREVIEW_ITERATIONS = 4
INSTALL_LIBIGL = ('libigl is not installed, so its columns are empty: pip install -e ".[bench]" '
                  '(or pip install "libigl>=2.5")')
GOAL = ("goal: faster than libigl's ARAP per iteration at every size (iteration ratio < 1), "
        "within 1.5x of it on precompute (precompute ratio <= 1.5)")


def vertex_count(label: str) -> int:
    """``"250k"`` or ``"250000"`` as 250000."""
    return int(float(label[:-1]) * 1000) if label.endswith("k") else int(label)


def libigl_installed() -> bool:
    """Whether libigl's Python module can be imported here."""
    return importlib.util.find_spec("igl") is not None


def cup_mesh(scale: float) -> TriMesh:
    """The cup and its handles, scaled, meshed at ``MAX_AREA`` (ContourError if refused)."""
    return triangulate(CUP * scale, HANDLES * scale, MAX_AREA)


def cup_scale(vertices: int) -> float:
    """The scale at which the cup's mesh has about ``vertices`` vertices: the count is
    fitted as ``a s^2 + b s`` (interior and boundary) from the meshes at scales 1 and 2."""
    n1, n2 = (len(cup_mesh(s).points) for s in (1, 2))
    a = (n2 - 2 * n1) / 2
    b = n1 - a
    return (-b + math.sqrt(b * b + 4 * a * vertices)) / (2 * a)


def preview(solver: DeformSolver, targets: np.ndarray, start: np.ndarray, iterations: int,
            measure_last: bool = True):
    """A capped solve as the editor's solver thread runs it: the default rule capped at
    ``iterations``, with no reference energy to compute."""
    stop = dataclasses.replace(solver.default_stop(targets), max_iterations=iterations,
                               reference_energy=np.inf)
    return solver.solve(targets, start, stop=stop, measure_last=measure_last)


def measure(vertices: int, repeats: int, steps: int, libigl: bool) -> dict:
    """One size's row, measured in this process (a fresh one per size)."""
    import_mb = peak_rss_mb()
    scale = cup_scale(vertices)
    try:
        mesh = cup_mesh(scale)
    except ContourError as exc:
        return {"refused": str(exc)}
    photo = Image.open(PHOTO).convert("RGBA")
    size = (round(photo.width * scale), round(photo.height * scale))
    unscaled = TriMesh(mesh.points / scale, mesh.triangles, mesh.handles, mesh.contour / scale,
                       mesh.handle_points / scale)
    saliency = mesh_saliency(np.asarray(photo), unscaled)
    row = {"vertices": len(mesh.points), "triangles": len(mesh.triangles), "image": size}

    row["precompute_ms"], solver = median_time(lambda: DeformSolver(mesh, saliency, "ebd"),
                                               repeats)
    targets = mesh.handle_points + BEND * scale
    at_vertices = solver.vertex_targets(targets)  # where the handles put their vertices
    start = solver.lscm(at_vertices)
    pose = start

    def iteration() -> None:
        nonlocal pose
        pose = solver.global_step(solver.local(pose)[0], at_vertices)
    row["iteration_ms"], _ = median_time(iteration, steps)

    row["settle_ms"], settled = median_time(lambda: solver.solve(targets), repeats)
    row["settle_iterations"] = settled.iterations
    history = [(targets, settled.vertices)]
    drag = targets

    def drag_event() -> None:
        nonlocal history, drag
        drag = drag + DRAG_STEP * scale
        first = preview(solver, drag, solver.predict(history, drag), 1, measure_last=False)
        rest = preview(solver, drag, first.vertices, PREVIEW_ITERATIONS - 1)
        history = [history[-1], (drag, rest.vertices)]
    row["drag_ms"], _ = median_time(drag_event, steps)
    row["before_render_mb"] = peak_rss_mb() - import_mb

    try:
        check_output_size(size, "the image")
        renderer = headless_renderer()
        renderer.set_image(np.asarray(photo.resize(size, Image.BICUBIC)))

        def render() -> None:
            renderer.set_mesh(mesh.points, mesh.triangles, settled.vertices)
            renderer.render(size, samples=4)
        row["render_ms"], _ = median_time(render, repeats)
    except UserError as exc:
        row["render_note"] = str(exc)
    row["peak_mb"] = peak_rss_mb()
    row["over_import_mb"] = row["peak_mb"] - import_mb

    if libigl:
        import igl

        V, F, b = mesh.points, mesh.triangles, mesh.handles.astype(np.int32)

        def precompute() -> igl.ARAPData:
            data = igl.ARAPData()
            igl.arap_precomputation(V, F, 2, b, data)
            return data
        row["libigl_precompute_ms"], data = median_time(precompute, repeats)
        data.max_iter = 1
        pose = start

        def libigl_iteration() -> None:
            nonlocal pose
            pose = igl.arap_solve(at_vertices, data, pose)
        row["libigl_iteration_ms"], _ = median_time(libigl_iteration, steps)
    return row


def table_row(label: str, r: dict) -> str:
    """A measured size as a Markdown table row."""
    w, h = r["image"]
    render = f"{r['render_ms']:.0f}" if "render_ms" in r else "-"
    cells = [f"{r['vertices']}", f"{r['triangles']}", f"{w}x{h}", f"{r['precompute_ms']:.0f}",
             f"{r['iteration_ms']:.2f}", f"{r['drag_ms']:.1f}",
             f"{r['settle_ms']:.0f} ({r['settle_iterations']})", render,
             f"{r['peak_mb']:.0f}", f"{r['over_import_mb']:.0f} ({r['before_render_mb']:.0f})"]
    if "libigl_precompute_ms" in r:
        pre, it = r["libigl_precompute_ms"], r["libigl_iteration_ms"]
        cells += [f"{pre:.0f}", f"{it:.2f}", f"{r['precompute_ms'] / pre:.2f}",
                  f"{r['iteration_ms'] / it:.2f}"]
    else:
        cells += ["-"] * 4
    return f"| {label} | " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default=SIZES,
                        help=f"vertex counts, comma-separated (default {SIZES})")
    parser.add_argument("--repeats", type=int, default=5,
                        help="runs of the precompute, settle and render (default 5)")
    parser.add_argument("--steps", type=int, default=20,
                        help="iterations and drag events timed (default 20)")
    # what each size's own process is given
    parser.add_argument("--measure", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--libigl", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.measure is not None:
        print(json.dumps(measure(args.measure, args.repeats, args.steps, args.libigl)))
        return 0
    libigl = libigl_installed()
    if not libigl:
        print(INSTALL_LIBIGL)
    header = ("| size | vertices | triangles | image | precompute ms | iteration ms | "
              f"drag event ms ({PREVIEW_ITERATIONS} it.) | settle ms (iterations) | "
              "render ms | peak RSS MB | over import MB (before the render) | "
              "libigl precompute ms | libigl iteration ms | precompute ebd / libigl | "
              "iteration ebd / libigl |")
    print(header)
    print("|" + "---|" * (header.count("|") - 1), flush=True)
    notes = []
    for label in args.sizes.split(","):
        command = [sys.executable, "-m", "benchmarks.bench_scaling", "--measure",
                   str(vertex_count(label)), "--repeats", str(args.repeats),
                   "--steps", str(args.steps)] + (["--libigl"] if libigl else [])
        done = subprocess.run(command, stdout=subprocess.PIPE, text=True,
                              cwd=Path(__file__).resolve().parent.parent)
        if done.returncode != 0:
            notes.append(f"about {label} vertices: the measuring process failed "
                         f"(exit code {done.returncode})")
            continue
        row = json.loads(done.stdout.splitlines()[-1])
        if "refused" in row:
            notes.append(f"about {label} vertices skipped, the mesh is refused: {row['refused']}")
            continue
        print(table_row(label, row), flush=True)
        if "render_note" in row:
            notes.append(f"about {label} vertices: no render, {row['render_note']}")
    print()
    for note in notes:
        print(note)
    print(GOAL)
    return 0


if __name__ == "__main__":
    sys.exit(main())

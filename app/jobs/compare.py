"""Methods side by side: solve every method on the same input, a labelled figure, a table.

Solving and drawing are separate, so the command line draws on a headless
context and the editor on its own canvas.
"""
from __future__ import annotations

import csv
import io
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ebd import defaults
from ebd.jobs import resizing
from ebd.model.prepare import prepare_methods
from ebd.model.problems import ResizeProblem, SceneProblem
from ebd.project.document import Project
from ebd.solver.metrics import salient_distortion

RESIZE_METHODS = ("uniform", "seam", "oss", "ebd-global", "ebd")
DEFORM_COMPARE = ("lscm", "arap-imh05", "arap", "mls", "ebd-paper", "ebd")
#: The table's columns, in order: ``distortion`` is the saliency-weighted deviation of the
#: Jacobians from a similarity, ``rigidity`` (deformations) from a rotation.
COLUMNS = ("input", "method", "output", "foldovers", "iterations", "time_s", "distortion",
           "rigidity")


@dataclass
class Entry:
    """One method's result on one input."""

    input: str
    method: str
    output_size: tuple[int, int]
    vertices: np.ndarray | None  # on the shared mesh; None for seam carving
    image: np.ndarray | None = None  # seam carving's output
    metrics: dict = field(default_factory=dict)


@dataclass
class Comparison:
    """Every method on one input, on one shared mesh."""

    name: str
    kind: str  # "resize" or "deform"
    image: np.ndarray
    rest: np.ndarray
    triangles: np.ndarray
    saliency: np.ndarray  # per triangle
    background: np.ndarray | None
    entries: list[Entry]


def compare_resize(name: str, rgba: np.ndarray, out_size: tuple[int, int],
                   methods=RESIZE_METHODS, cell: float = defaults.CELL,
                   gamma: float = defaults.GAMMA,
                   protect: np.ndarray | None = None) -> Comparison:
    """Resize one image by every method to ``out_size``."""
    entries, grid, sal = [], None, None
    for method in methods:
        t0 = time.perf_counter()
        job = resizing.solve_resize(ResizeProblem(rgba, protect, cell, gamma, method=method),
                                    out_size)
        elapsed = time.perf_counter() - t0
        res = job.result
        metrics = {"time_s": elapsed, "foldovers": None, "iterations": None, "distortion": None}
        if job.solver is None:
            entries.append(Entry(name, method, tuple(out_size), None, job.carved, metrics))
            continue
        if grid is None:
            grid = job.solver.grid
            sal = np.concatenate([job.solver.saliency, job.solver.saliency])  # two per quad
        tris = grid.triangles()
        metrics.update(foldovers=res.flipped, iterations=res.iterations,
                       distortion=salient_distortion(grid.rest, res.vertices, tris, sal))
        entries.append(Entry(name, method, tuple(out_size), res.vertices, None, metrics))
    if grid is None:
        raise ValueError("at least one grid-based method is needed")
    return Comparison(name, "resize", rgba, grid.rest, grid.triangles(), sal, None, entries)


def compare_deform(name: str, project: Project, image: np.ndarray,
                   methods=DEFORM_COMPARE, backdrop: np.ndarray | None = None) -> Comparison:
    """Deform one project's objects (their outlines traced) by every method, on one mesh
    each, over ``backdrop`` (a layered picture's other layers) if given."""
    if not methods:
        raise ValueError("at least one method is needed")
    h, w = image.shape[:2]
    project.check_targets((w, h))
    entries = []
    problem = SceneProblem.from_project(project, image, backdrop=backdrop)
    for prepared in prepare_methods(problem, methods):
        res = prepared.solve(project.targets())
        mesh, sal = prepared.mesh, prepared.solver.saliency
        args = (mesh.points, res.vertices, mesh.triangles, sal)
        metrics = {"time_s": prepared.solver.precompute_time + res.solve_time,
                   "foldovers": int(res.flipped), "iterations": int(res.iterations),
                   "distortion": salient_distortion(*args),
                   "rigidity": salient_distortion(*args, rigid=True)}
        entries.append(Entry(name, prepared.problem.method, (w, h), res.vertices, None,
                             metrics))
    order = prepared.draw_order
    return Comparison(name, "deform", image, mesh.points, mesh.triangles[order], sal[order],
                      prepared.background, entries)


def render_comparison(comp: Comparison, render: Callable[[Comparison, Entry], np.ndarray]
                      ) -> list[np.ndarray]:
    """Each entry's picture: seam carving's image, or ``render(comp, entry)``."""
    return [e.image if e.vertices is None else render(comp, e) for e in comp.entries]


def entry_renderer(renderer) -> Callable[[Comparison, Entry], np.ndarray]:
    """Draw entries with ``renderer`` (a headless one: :func:`ebd.render.platform.own_renderer`)."""
    current = {}

    def render(comp: Comparison, entry: Entry) -> np.ndarray:
        if current.get("comp") is not comp:
            renderer.set_image(comp.image)
            renderer.set_mesh(comp.rest, comp.triangles)
            current["comp"] = comp
        renderer.update_positions(entry.vertices)
        out = renderer.render(entry.output_size, background=comp.background,
                              samples=4 if comp.kind == "deform" else 0)
        out[..., 3] = 255
        return out
    return render


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow before 10.1 has one bitmap size
        return ImageFont.load_default()


def caption(entry: Entry) -> str:
    m = entry.metrics
    if m.get("distortion") is None:
        return f"{m['time_s'] * 1e3:.0f} ms"
    text = f"folds {m['foldovers']} \u00b7 it {m['iterations']} \u00b7 dist {m['distortion']:.3f}"
    if m.get("rigidity") is not None:
        text += f" \u00b7 rigid {m['rigidity']:.3f}"
    return text


def figure(rows: list[tuple[str, list[tuple[str, np.ndarray, str]]]],
           cell_height: int = 200) -> Image.Image:
    """A grid like the paper's Figures 3-5: one row per input, one column per method,
    a label over each column and each row, a caption under each picture."""
    label_w, head_h, cap_h, pad = 150, 30, 22, 8
    scaled_rows, col_w = [], {}
    for name, cells in rows:
        scaled = []
        for j, (method, img, text) in enumerate(cells):
            im = Image.fromarray(np.ascontiguousarray(img[..., :3]))
            w = max(1, round(im.width * cell_height / im.height))
            scaled.append((method, im.resize((w, cell_height), Image.LANCZOS), text))
            col_w[j] = max(col_w.get(j, 0), w)
        scaled_rows.append((name, scaled))
    n_cols = max(len(c) for _, c in rows)
    width = label_w + sum(col_w[j] + pad for j in range(n_cols)) + pad
    height = head_h + len(rows) * (cell_height + cap_h + pad) + pad
    out = Image.new("RGB", (width, height), (250, 250, 250))
    draw = ImageDraw.Draw(out)
    big, small = _font(18), _font(13)
    x = label_w
    for j in range(n_cols):
        method = scaled_rows[0][1][j][0]
        draw.text((x + col_w[j] / 2, head_h / 2), method, fill=(0, 0, 0), font=big, anchor="mm")
        x += col_w[j] + pad
    y = head_h
    for name, cells in scaled_rows:
        draw.text((pad, y + cell_height / 2), name, fill=(0, 0, 0), font=big, anchor="lm")
        x = label_w
        for j, (_, im, text) in enumerate(cells):
            out.paste(im, (int(x + (col_w[j] - im.width) / 2), y))
            draw.text((x + col_w[j] / 2, y + cell_height + cap_h / 2), text, fill=(60, 60, 60),
                      font=small, anchor="mm")
            x += col_w[j] + pad
        y += cell_height + cap_h + pad
    return out


def table_rows(comps: list[Comparison]) -> list[dict]:
    rows = []
    for comp in comps:
        for e in comp.entries:
            m = e.metrics
            rows.append({"input": e.input, "method": e.method,
                         "output": f"{e.output_size[0]}x{e.output_size[1]}",
                         "foldovers": m["foldovers"], "iterations": m["iterations"],
                         "time_s": round(m["time_s"], 4),
                         "distortion": None if m["distortion"] is None
                         else round(m["distortion"], 4),
                         "rigidity": None if m.get("rigidity") is None
                         else round(m["rigidity"], 4)})
    return rows


def markdown_table(rows: list[dict]) -> str:
    def cell(v):
        return "n/a" if v is None else str(v)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(cell(r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def csv_table(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({c: "" if r[c] is None else r[c] for c in COLUMNS})
    return buf.getvalue()


def input_kind(paths: list[str | Path]) -> str:
    """``deform`` when every input is a project, ``resize`` when every input is an image."""
    projects = [str(p).endswith(".json") for p in paths]
    if all(projects):
        return "deform"
    if not any(projects):
        return "resize"
    from ebd.errors import UserError
    raise UserError("give either images (to compare resizing) or projects (to compare "
                    "deformations), not both")

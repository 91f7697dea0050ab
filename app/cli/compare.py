"""``ebd compare``: every method side by side."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ebd.cli.options import (
    add_allow_outside,
    load_checked_project,
    positive_float,
    read_project_inputs,
)
from ebd.errors import UserError


def add_compare(sub) -> None:
    from ebd import defaults

    p = sub.add_parser("compare", help="compare the methods side by side",
                       description="Run every method on the same inputs: images (resizing: "
                                   "uniform, seam, oss, ebd-global, ebd) or projects "
                                   "(deformation: lscm, arap-imh05, arap, mls, ebd-paper, ebd). "
                                   "Writes a figure (one row per input, one column per method) "
                                   "and a table of foldovers, iterations, time and the "
                                   "saliency-weighted distortion of the salient parts.")
    p.add_argument("inputs", nargs="+", metavar="IMAGE|PROJECT")
    p.add_argument("-o", "--output", required=True, metavar="FIGURE.png",
                   help="the figure (PNG or JPEG)")
    p.add_argument("--scale", default="2.4x1", metavar="SXxSY",
                   help="resizing: width and height factors (default 2.4x1, Figure 3's)")
    p.add_argument("--methods", metavar="A,B,...", help="a subset of the methods, in order")
    p.add_argument("--cell", type=positive_float, default=defaults.CELL, metavar="PX")
    p.add_argument("--thumb-height", type=int, default=200, metavar="PX",
                   help="height of each picture in the figure (default 200)")
    p.add_argument("--table", metavar="TABLE.md", help="write the metrics as Markdown")
    p.add_argument("--csv", metavar="TABLE.csv", help="write the metrics as CSV")
    add_allow_outside(p)
    p.set_defaults(run=_run_compare)


def _scale(text: str) -> tuple[float, float]:
    try:
        sx, sy = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"bad --scale {text!r}: expected SXxSY, for example 2.4x1") from None
    if not (0.05 <= sx <= 20 and 0.05 <= sy <= 20):
        raise UserError(f"--scale {text}: factors must be between 0.05 and 20")
    return sx, sy


def _run_compare(args: argparse.Namespace) -> None:
    import numpy as np

    from ebd.io.files import atomic_write, image_format, load_image, save_image
    from ebd.io.outputs import OutputPlan
    from ebd.jobs import compare, deforming
    from ebd.model.prepare import check_grid_parameters
    from ebd.model.problems import ResizeProblem
    from ebd.render.platform import own_renderer

    image_format(args.output)
    plan = OutputPlan()
    plan.write("-o", args.output)
    plan.write("--table", args.table)
    plan.write("--csv", args.csv)
    plan.check()  # the outputs alone first, before the inputs are read
    kind = compare.input_kind(args.inputs)
    for path in args.inputs:
        if kind == "deform":
            read_project_inputs(plan, path, load_checked_project(path, args.allow_outside))
        else:
            plan.read("the input", path)
    plan.check()
    known = compare.DEFORM_COMPARE if kind == "deform" else compare.RESIZE_METHODS
    methods = tuple(args.methods.split(",")) if args.methods else known
    unknown = [m for m in methods if m not in known]
    if unknown:
        raise UserError(f"unknown {kind} method {unknown[0]!r} (choose from {', '.join(known)})")
    sx, sy = _scale(args.scale)
    if not 16 <= args.thumb_height <= 2000:
        raise UserError("--thumb-height must be between 16 and 2000")
    with own_renderer() as renderer:
        render = compare.entry_renderer(renderer)
        comps, rows = [], []
        for path in args.inputs:
            name = (Path(path).name.removesuffix(".ebd.json") if kind == "deform"
                    else Path(path).stem)
            if kind == "deform":
                project = load_checked_project(path, args.allow_outside)
                pictures = deforming.load_traced(project)
                comp = compare.compare_deform(name, project, pictures.image, methods,
                                              pictures.backdrop)
            else:
                image, _ = load_image(path)
                h, w = image.shape[:2]
                out = (max(1, round(w * sx)), max(1, round(h * sy)))
                check_grid_parameters(w, h, ResizeProblem(image, cell=args.cell))
                comp = compare.compare_resize(name, image, out, methods, args.cell)
            comps.append(comp)
            pictures = compare.render_comparison(comp, render)
            rows.append((name, [(e.method, pic, compare.caption(e))
                                for e, pic in zip(comp.entries, pictures)]))
            print(f"{name}: {', '.join(e.method for e in comp.entries)}", file=sys.stderr)
    fig = compare.figure(rows, cell_height=args.thumb_height)
    save_image(args.output, np.dstack([np.asarray(fig), np.full(fig.size[::-1], 255, np.uint8)]))
    table = compare.table_rows(comps)
    markdown = compare.markdown_table(table)
    if args.table:
        atomic_write(args.table, lambda tmp: tmp.write_text(markdown, encoding="utf-8"))
    if args.csv:
        text = compare.csv_table(table)
        atomic_write(args.csv, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    plan.remember()
    print(markdown, end="")

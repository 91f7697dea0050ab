"""``ebd deform``: a project's objects deformed by their handles."""
from __future__ import annotations

import argparse
import time

from ebd.cli.options import (
    add_allow_outside,
    add_canvas,
    add_fill,
    add_jpeg_background,
    add_replace_side_files,
    load_checked_project,
    note_angles,
    note_folds,
    note_overlaps,
    output_plan,
    read_project_inputs,
    save_output_picture,
    write_documents,
)


def add_deform(sub) -> None:
    from ebd import defaults
    from ebd.jobs.deforming import BACKGROUNDS
    from ebd.solver.deform import METHOD_NAMES

    p = sub.add_parser("deform", help="deform the object of a project by its handles",
                       description="Deform the object drawn in PROJECT.json so that its "
                                   "handles reach their targets (Section 4 of the paper).")
    p.add_argument("project", metavar="PROJECT.json")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output PNG or JPEG; OpenRaster (.ora: a layer per object and the "
                        "background); or the deformed mesh as glTF (.glb, or .gltf with its "
                        ".bin) or Spine JSON (.spine.json with its .atlas and .spine.png)")
    p.add_argument("--method", default=defaults.DEFORM_METHOD, choices=METHOD_NAMES,
                   help="ebd-fold-free is another name of ebd")
    p.add_argument("--background", default="transparent", choices=BACKGROUNDS,
                   help="transparent (RGBA) or the original image with the vacated area filled "
                        "(in an .ora file the background layer is there either way, hidden "
                        "with transparent)")
    add_canvas(p)
    add_fill(p)
    p.add_argument("--mesh-out", metavar="MESH.json", help="write the mesh before and after")
    p.add_argument("--report", metavar="REPORT.json", help="write iterations, energies, times")
    add_jpeg_background(p)
    add_allow_outside(p)
    add_replace_side_files(p)
    p.set_defaults(run=_run_deform)


def _run_deform(args: argparse.Namespace) -> None:
    from ebd.exports import kinds
    from ebd.exports.mesh import save
    from ebd.exports.openraster import write_openraster
    from ebd.jobs import deforming

    plan, kind = output_plan(args, (kinds.PICTURE, kinds.LAYERED, kinds.MESH))
    plan.check()  # the outputs alone first, before the project is read
    project = load_checked_project(args.project, args.allow_outside)
    read_project_inputs(plan, args.project, project)
    plan.check()
    as_mesh = kind == kinds.MESH
    job = deforming.solve_project(project, args.method, fill=args.fill)
    # a mesh is in the image's coordinates unless told: its canvas is a picture's frame
    job.fit(args.canvas or ("image" if as_mesh else deforming.default_canvas(
        args.background, job.prepared.problem)))
    note_angles(project, job)
    if as_mesh:
        save.save_mesh_export(args.output, job.prepared, job.image, [job.result.vertices],
                              canvas=job.frame)
    elif kind == kinds.LAYERED:
        layers, merged = deforming.render_layers(job, args.background)
        t0 = time.perf_counter()
        write_openraster(args.output, layers, merged)
        job.times["save"] = time.perf_counter() - t0
    else:
        out = deforming.render_deformation(job, args.background)
        save_output_picture(args, out, deforming.output_has_alpha(job, args.background), job.times)
    write_documents(args, deforming.mesh_document, deforming.report_document, job)
    plan.remember()
    res = job.result
    print(f"{args.output}: {res.method}, {len(job.mesh.points)} vertices, {res.iterations} "
          f"iterations ({'converged' if res.converged else 'not converged'}), "
          f"{res.flipped} flipped triangles")
    note_folds(int(res.fold_free is False), res.flipped)
    if not res.flipped:
        note_overlaps(job.prepared.overlapping(res.vertices), len(job.prepared.objects))

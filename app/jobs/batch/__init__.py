"""``ebd batch``: a set of images and videos resized by one rule, in parallel on Dask.

The inputs are folders (walked, hidden entries left out), globs, CSV manifests (a
``path`` and optionally a ``size`` and an ``output`` per row) or files, local paths or
fsspec URLs (:mod:`~ebd.jobs.batch.inputs`, :mod:`~ebd.jobs.batch.places`). Each image is
one Dask task, :func:`~ebd.jobs.batch.worker.run_item`, which resizes it exactly as
``ebd resize`` does (:func:`ebd.jobs.resizing.resize_file`), on a local cluster of
processes or on the cluster of ``--scheduler`` (:mod:`~ebd.jobs.batch.cluster`). Each
worker keeps its renderer, and its grids' operators
(:func:`ebd.solver.resize_grid.grid_operators`), for its next images. A task never raises: it
returns a row (:data:`~ebd.jobs.batch.results.RESULT_FIELDS`), and a failed image is a row
with its error. An input kind is resized by its function in
:data:`~ebd.jobs.batch.worker.RESIZERS`. The output folder holds a lock and a state file
(:mod:`~ebd.jobs.batch.outdir`).

A video is split by shots: its first task finds them on a worker and returns a
:class:`~ebd.jobs.batch.worker.VideoPlan` in its row;
:func:`~ebd.jobs.batch.cluster.run_batch` then submits one task per shot
(:func:`ebd.jobs.video.solve_shot`) and one that joins their grids and writes the video
(:func:`~ebd.jobs.batch.worker.write_video_item`), with the shots' futures as its
arguments, so that the scheduler starts it once they are done. Its row is the video's.
"""

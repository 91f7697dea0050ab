"""Running a batch on a Dask cluster: the client, the tasks in flight, and a video's
shot tasks and its writing task."""
from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import uuid
from dataclasses import dataclass
from typing import Callable

from ebd.errors import UserError
from ebd.jobs import video
from ebd.jobs.batch.inputs import BatchItem, BatchSettings, Collected
from ebd.jobs.batch.places import URL
from ebd.jobs.batch.results import STATUSES, ResultsFile, result_row
from ebd.jobs.batch.worker import VideoPlan, failure, run_item, write_video_item

#: How long a ``--scheduler`` has to answer.
CONNECT_TIMEOUT = "3s"
#: The prefixes of the keys of a video's shot tasks and of its writing task, as the
#: scheduler's task stream and dashboard show them (a shot's key is followed by its
#: first frame, the frame after its last and a token: ``resize_shot-0-18-…``).
SHOT_TASK, WRITE_TASK = "resize_shot", "write_video"


def _submit_video(client, item: BatchItem, plan: VideoPlan, seconds: float):
    """Submit a task per shot of ``plan`` and the one that joins their grids and writes
    the video (the scheduler starts it once the shots are done); its future."""
    token = uuid.uuid4().hex
    shots = [client.submit(video.solve_shot, item.source, shot, plan.options,
                           key=f"{SHOT_TASK}-{shot.start}-{shot.stop}-{token}")
             for shot in plan.shots]
    return client.submit(write_video_item, item, plan, shots, seconds, key=f"{WRITE_TASK}-{token}")


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A Dask client of the cluster at ``scheduler``, or of a local cluster of ``workers``
    processes (default: one per core), closed on exit."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise UserError('ebd batch needs Dask: pip install "ebd-editor[batch]"') from None
    logging.getLogger("distributed").setLevel(logging.ERROR)
    cluster = None
    if scheduler is not None:
        if not URL.match(scheduler):
            raise UserError(f"bad --scheduler {scheduler!r}: expected an address such as "
                            "tcp://HOST:PORT")
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    else:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@dataclass
class Summary:
    """How a batch ended: its rows by status, and why it stopped early, if it did."""

    counts: dict[str, int]
    seconds: float
    stopped: str | None = None


def run_batch(client, collected: Collected, settings: BatchSettings,
              results: ResultsFile | None = None, progress: bool = False,
              report: Callable[[dict], None] | None = None) -> Summary:
    """Run every item on ``client``'s cluster, twice as many in flight as it has threads,
    and record each row (in ``results``, and through ``report``) as it comes. A video's
    first row holds its plan: its shots' tasks are submitted then, and its row is that of
    its last task. A fatal row (a full disk) stops the batch once the running items are
    done (a video not yet past its first task is not started)."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    t0 = time.perf_counter()
    counts = dict.fromkeys(STATUSES, 0)
    items, total = iter(collected.items), len(collected.items)
    stop: str | None = None

    def record(row: dict) -> None:
        counts[row["status"]] += 1
        if results is not None:
            results.write(row)
        if report is not None:
            report(row)

    for row in collected.refused:
        record(row)
    in_flight = max(2, 2 * sum(client.nthreads().values()))
    running = as_completed()
    bar = tqdm(total=total, unit="image", file=sys.stderr, disable=not progress,
               dynamic_ncols=True, smoothing=0.1)

    pending: dict[str, BatchItem] = {}  # by future key: the items submitted, not done

    def submit() -> bool:
        item = next(items, None)
        if item is not None:
            future = client.submit(run_item, item, settings, pure=False)
            pending[future.key] = item
            running.add(future)
        return item is not None

    done = 0
    try:
        for _ in range(in_flight):
            if not submit():
                break
        for future in running:
            item = pending.pop(future.key)
            try:
                row = future.result()
            except Exception as exc:  # a shot's error, a dead worker (KilledWorker), no cluster
                error, fatal = failure(exc, internal="")
                row = result_row(item.source, item.output, "failed", error=error, fatal=fatal)
            plan = row.pop("plan", None)
            if plan is not None:
                if stop is None:
                    follow = _submit_video(client, item, plan, row["time_s"])
                    pending[follow.key] = item
                    running.add(follow)
                continue
            fatal = row.pop("fatal", False)
            done += 1
            record(row)
            bar.update(1)
            if fatal and stop is None:
                stop = (f"stopped after {done} of {total} images: {row['error']}; the outputs "
                        "written are kept (rerun to resume)")
            if stop is None:
                submit()
    except KeyboardInterrupt:
        client.cancel(list(running.futures))
        raise
    finally:
        bar.close()
    if stop is not None:
        record(result_row("", "", "stopped", error=stop))
    return Summary(counts, time.perf_counter() - t0, stop)

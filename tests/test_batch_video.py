"""``ebd batch`` over videos: split by shots on a real two-process Dask cluster, the same
videos as ``ebd resize``, one row per video (bad ones included), resumed.

Outputs are read back with imageio's FFMPEG plugin (``decoded``) and imageio-ffmpeg's
frame count, not with ebd's own reader."""
from __future__ import annotations

import csv
import json
import shutil

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from ebd.jobs import video, video_files
from ebd.jobs.batch.cluster import SHOT_TASK, WRITE_TASK
from ebd.jobs.batch.inputs import collect_items
from ebd.jobs.batch.outdir import OUTPUTS_FILE, STATE_FILE
from ebd.jobs.resizing import SizeRule

from .conftest import decoded, ffmpeg, run_cli

distributed = pytest.importorskip("distributed", reason="ebd batch needs the batch extra")

RULE = ("--aspect", "16:9", "--cell", "8")
SIZE, CUT_FRAMES, CUT, STILL_FRAMES = (64, 48), 24, 14, 20


def _rows(path) -> dict[str, dict]:
    """The last row of each input of a results CSV, by the input's file name."""
    with open(path, newline="", encoding="utf-8") as f:
        return {r["input"].rsplit("/", 1)[-1]: r for r in csv.DictReader(f)}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, clips_module):
    """A folder of a clip with a hard cut and a tone, one without a cut, an image, a file
    without a video stream and an empty .mp4."""
    folder = tmp_path_factory.mktemp("videos") / "in"
    folder.mkdir()
    clips_module.moving_object_clip(folder / "cut.mp4", SIZE, CUT_FRAMES, CUT, tone=True)
    clips_module.moving_object_clip(folder / "still.mp4", SIZE, STILL_FRAMES, None)
    rng = np.random.default_rng(3)
    Image.fromarray(rng.integers(0, 255, (48, 64, 3), np.uint8)).save(folder / "photo.png")
    ffmpeg("-f", "lavfi", "-i", "sine=frequency=440", "-t", "0.5", "-c:a", "aac",
           folder / "tone.mp4")
    (folder / "empty.mp4").write_bytes(b"")
    return folder


def _task_keys(stream: list[dict], prefix: str) -> list[str]:
    return sorted(t["key"] for t in stream if str(t["key"]).startswith(prefix + "-"))


@pytest.fixture(scope="module")
def batched(inputs, cluster):
    """The batch of ``inputs`` on the two-process cluster: its exit code, stderr, output
    folder, results and the keys of the shot and write tasks the scheduler ran."""
    out, results = inputs.parent / "out", inputs.parent / "results.csv"
    with distributed.Client(cluster, set_as_default=False) as client:
        with distributed.get_task_stream(client) as stream:
            code, err = run_cli("batch", inputs, "-o", out, *RULE, "--results", results,
                                "--scheduler", cluster.scheduler_address)
    return code, err, out, results, stream.data


@pytest.fixture(scope="module")
def singles(inputs, tmp_path_factory):
    """``ebd resize`` of each video and the image, one by one, with their reports."""
    folder = tmp_path_factory.mktemp("single")
    for name in ("cut.mp4", "still.mp4", "photo.png"):
        report = () if name.endswith(".png") else ("--report", folder / f"{name}.json")
        code, err = run_cli("resize", inputs / name, "-o", folder / name, *RULE, *report)
        assert code == 0, err
    return folder


def test_videos_are_split_by_shots_over_the_workers(batched, cluster):
    code, err, out, results, stream = batched
    assert code == 1, err  # the two bad files failed
    shots = sorted(tuple(int(n) for n in key.split("-")[1:3])
                   for key in _task_keys(stream, SHOT_TASK))
    # one task per shot: the clip with a cut gives two, the other one
    assert shots == sorted([(0, CUT), (CUT, CUT_FRAMES), (0, STILL_FRAMES)])
    assert len(_task_keys(stream, WRITE_TASK)) == 2
    assert len(_task_keys(stream, "run_item")) == 5  # each input's first task: shots found there
    workers = {t["worker"] for t in stream if str(t["key"]).startswith(SHOT_TASK)}
    assert workers and workers <= set(cluster.scheduler_info["workers"])


def test_batched_videos_equal_ebd_resize(batched, singles):
    code, err, out, results, stream = batched
    rows = _rows(results)
    for name in ("cut.mp4", "still.mp4"):
        row = rows[name]
        assert row["status"] == "ok", row
        frames = decoded(out / name)
        assert np.array_equal(frames, decoded(singles / name)), name
        assert (out / name).read_bytes() == (singles / name).read_bytes(), name
        report = json.loads((singles / f"{name}.json").read_text())
        assert (frames.shape[2], frames.shape[1]) == (int(row["width"]), int(row["height"]))
        assert int(row["iterations"]) == sum(report["iterations"])  # the total of its frames
        shots = len(report["shots"])
        assert f"{report['frames']} frames in {shots} shot" in row["note"]
    assert len(json.loads((singles / "cut.mp4.json").read_text())["shots"]) == 2
    assert rows["photo.png"]["status"] == "ok"
    assert (out / "photo.png").read_bytes() == (singles / "photo.png").read_bytes()


def test_bad_videos_are_rows_with_their_errors(batched):
    code, err, out, results, stream = batched
    rows = _rows(results)
    assert set(rows) == {"cut.mp4", "still.mp4", "photo.png", "tone.mp4", "empty.mp4"}
    assert rows["tone.mp4"]["status"] == "failed"
    assert "no video stream" in rows["tone.mp4"]["error"]
    assert rows["empty.mp4"]["status"] == "failed" and "empty.mp4" in rows["empty.mp4"]["error"]
    for name in ("tone.mp4", "empty.mp4"):
        assert "\n" not in rows[name]["error"] and not (out / name).exists()
    assert sorted(p.name for p in out.iterdir()) == [OUTPUTS_FILE, STATE_FILE, "cut.mp4",
                                                    "photo.png", "still.mp4"]


def test_a_rerun_skips_complete_videos_and_redoes_a_damaged_one(batched, cluster, tmp_path):
    code, err, out, results, stream = batched
    again = tmp_path / "out"
    shutil.copytree(out, again)
    whole = (out / "still.mp4").read_bytes()
    (again / "still.mp4").write_bytes(whole[: len(whole) // 2])  # no longer a whole video
    rerun = tmp_path / "rerun.csv"
    with distributed.Client(cluster, set_as_default=False) as client:
        with distributed.get_task_stream(client) as tasks:
            code, err = run_cli("batch", out.parent / "in", "-o", again, *RULE, "--results",
                                rerun, "--scheduler", cluster.scheduler_address)
    assert code == 1, err
    rows = _rows(rerun)
    assert rows["cut.mp4"]["status"] == "skipped" and rows["photo.png"]["status"] == "skipped"
    assert rows["still.mp4"]["status"] == "ok"
    assert (again / "still.mp4").read_bytes() == whole
    assert (again / "cut.mp4").read_bytes() == (out / "cut.mp4").read_bytes()
    shots = [key.split("-")[1:3] for key in _task_keys(tasks.data, SHOT_TASK)]
    assert shots == [["0", str(STILL_FRAMES)]]  # the skipped video's shots were not redone
    assert imageio_ffmpeg.count_frames_and_secs(str(again / "still.mp4"))[0] == STILL_FRAMES


def test_video_options_reach_videos_and_image_only_ones_are_noted(inputs, cluster, tmp_path):
    """--temporal-weight reaches the video (its output is ebd resize's with it), and
    --protect-faces is noted in the video's row; a method videos lack fails that row."""
    code, err = run_cli("batch", inputs / "still.mp4", inputs / "photo.png", "-o",
                        tmp_path / "out", *RULE, "--temporal-weight", "2",
                        "--protect-faces", "--results", tmp_path / "r.csv",
                        "--scheduler", cluster.scheduler_address)
    assert code == 0, err
    row = _rows(tmp_path / "r.csv")["still.mp4"]
    assert "not applied to a video: --protect-faces" in row["note"]
    assert run_cli("resize", inputs / "still.mp4", "-o", tmp_path / "single.mp4", *RULE,
                   "--temporal-weight", "2")[0] == 0
    assert (tmp_path / "out" / "still.mp4").read_bytes() == (tmp_path / "single.mp4").read_bytes()
    code, err = run_cli("batch", inputs / "still.mp4", inputs / "photo.png", "-o",
                        tmp_path / "oss", *RULE, "--method", "oss", "--results",
                        tmp_path / "oss.csv", "--scheduler", cluster.scheduler_address)
    assert code == 1, err
    rows = _rows(tmp_path / "oss.csv")
    assert rows["still.mp4"]["status"] == "failed"
    assert "ebd or uniform" in rows["still.mp4"]["error"]
    assert rows["photo.png"]["status"] == "ok"


def test_a_video_too_long_to_join_is_one_line(inputs, thread_cluster, monkeypatch, tmp_path):
    monkeypatch.setattr("ebd.jobs.batch.worker.MAX_BATCH_VIDEO_GRID_BYTES", 10_000)
    code, err = run_cli("batch", inputs / "still.mp4", "-o", tmp_path / "out", *RULE,
                        "--results", tmp_path / "r.csv", "--scheduler",
                        thread_cluster.scheduler_address)
    assert code == 1, err
    row = _rows(tmp_path / "r.csv")["still.mp4"]
    assert row["status"] == "failed" and "grids of the video" in row["error"]
    assert f"{STILL_FRAMES} frames" in row["error"] and "\n" not in row["error"]
    assert not (tmp_path / "out" / "still.mp4").exists()


def test_a_shot_too_long_is_refused_before_it_is_solved(inputs, monkeypatch):
    monkeypatch.setattr(video, "MAX_SHOT_GRID_BYTES", 10_000)
    options = video.VideoOptions(SizeRule(aspect="16:9"), cell=8)
    with pytest.raises(video.UserError, match="one shot.*larger cell"):
        video.solve_shot(inputs / "still.mp4", video_files.Shot(0, STILL_FRAMES), options)


def test_a_video_output_is_an_mp4_whatever_the_format(tmp_path):
    for name in ("a.mov", "b.mkv", "c.png", "a.mp4"):
        (tmp_path / name).write_bytes(b"")
    collected = collect_items([str(tmp_path)], str(tmp_path / "out"), SizeRule(width=8),
                              output_format="jpg")
    outputs = {item.source.rsplit("/", 1)[-1]: (item.kind, item.output.rsplit("/", 1)[-1])
               for item in collected.items}
    assert outputs == {"a.mov": ("video", "a.mp4"), "b.mkv": ("video", "b.mp4"),
                       "c.png": ("image", "c.jpg")}
    assert len(collected.refused) == 1 and "a.mp4" in collected.refused[0]["input"]


def test_a_video_at_a_url_is_a_row_with_its_error(inputs, thread_cluster, tmp_path):
    """ffmpeg reads paths: a video in an fsspec file system fails its row, in one line."""
    import fsspec

    fs = fsspec.filesystem("memory")
    fs.pipe_file("/batch-videos/still.mp4", (inputs / "still.mp4").read_bytes())
    try:
        code, err = run_cli("batch", "memory://batch-videos", "-o", tmp_path / "out", *RULE,
                            "--results", tmp_path / "r.csv", "--scheduler",
                            thread_cluster.scheduler_address)
    finally:
        fs.rm("/batch-videos", recursive=True)
    assert code == 1, err
    row = _rows(tmp_path / "r.csv")["still.mp4"]
    assert row["status"] == "failed" and "not URLs" in row["error"]
    assert not (tmp_path / "out" / "still.mp4").exists()

"""``ebd batch``: the same pictures as ``ebd resize`` on a real Dask cluster, resumable
after a kill, one row per bad image, a full disk, an unreachable scheduler."""
from __future__ import annotations

import csv
import errno
import json
import os
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.jobs.batch.outdir import OUTPUTS_FILE, STATE_FILE
from ebd.jobs.resizing import SizeRule

from .conftest import group_running, one_line_error, run_cli, wait_for

pytest.importorskip("distributed", reason="ebd batch needs the batch extra")

RULE = ("--aspect", "16:9", "--cell", "8")


def _images(folder, count: int, seed: int = 0, size=(64, 48)) -> list:
    """``count`` generated images of a few sizes and kinds (RGB, RGBA, grey; PNG, JPEG)."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = []
    for i in range(count):
        w, h = size[0] + 8 * (i % 3), size[1] + 4 * (i % 2)
        smooth = np.asarray(Image.fromarray(rng.integers(0, 255, (h // 4, w // 4, 3), np.uint8))
                            .resize((w, h), Image.BICUBIC))
        if i % 5 == 1:
            picture = Image.fromarray(np.dstack([smooth, rng.integers(0, 255, (h, w), np.uint8)]))
        elif i % 5 == 2:
            picture = Image.fromarray(smooth[..., 0])
        else:
            picture = Image.fromarray(smooth)
        path = folder / f"img{i:02d}.{'jpg' if i % 5 == 3 else 'png'}"
        picture.save(path)
        paths.append(path)
    return paths


def _size(path) -> tuple[int, int]:
    with Image.open(path) as im:
        return im.size


def _rows(path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_batch_on_a_cluster_equals_resize_bit_for_bit(tmp_path, cluster):
    """30 images through ``ebd batch`` on two worker processes give the same bytes as
    ``ebd resize`` of each, protect masks found by their pattern included."""
    paths = _images(tmp_path / "in", 30)
    for path in paths[:3]:
        mask = np.zeros(_size(path)[::-1], np.uint8)
        mask[:, : mask.shape[1] // 3] = 255
        Image.fromarray(mask).save(path.with_name(f"{path.stem}.mask.png"))
    results = tmp_path / "results.csv"
    code, err = run_cli("batch", tmp_path / "in", "-o", tmp_path / "out", *RULE,
                        "--protect", "{stem}.mask.png", "--results", results,
                        "--scheduler", cluster.scheduler_address)
    assert code == 0, err
    rows = _rows(results)
    assert len(rows) == 30 and {r["status"] for r in rows} == {"ok"}  # masks are no inputs
    for path in paths:
        mask = path.with_name(f"{path.stem}.mask.png")
        single = tmp_path / "single" / path.name
        single.parent.mkdir(exist_ok=True)
        code, err = run_cli("resize", path, "-o", single, *RULE,
                            *(("--protect", mask) if mask.exists() else ()))
        assert code == 0, err
        batched = tmp_path / "out" / path.name
        assert batched.read_bytes() == single.read_bytes(), path.name
    for row in rows:
        with Image.open(row["output"]) as im:
            assert im.size == (int(row["width"]), int(row["height"]))
            assert abs(im.size[0] / im.size[1] - 16 / 9) < 0.03
        assert int(row["foldovers"]) == 0 and int(row["iterations"]) >= 1


def test_resume_after_a_kill(tmp_path):
    """SIGKILL to a running batch (and its workers), then a rerun: every output once,
    whole, and the same as an uninterrupted resize; no temporary file left."""
    paths = _images(tmp_path / "in", 16, seed=1, size=(160, 120))
    out, results = tmp_path / "out", tmp_path / "results.jsonl"
    command = [sys.executable, "-m", "ebd", "batch", str(tmp_path / "in"), "-o", str(out),
               *RULE, "--workers", "2", "--results", str(results)]
    proc = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: proc.poll() is not None or out.is_dir() and len(
            [p for p in out.iterdir() if not p.name.startswith(".")]) >= 3, "three outputs")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the batch and its worker processes
        proc.wait()
    wait_for(lambda: not group_running(proc.pid), "the killed workers to stop", timeout=10)
    done_before = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    assert 3 <= len(done_before) < len(paths), "the kill came too late to test a resume"
    first = [json.loads(line) for line in results.read_text().splitlines() if line.strip()]
    code, err = run_cli(*command[3:])
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([OUTPUTS_FILE, STATE_FILE] + [p.name for p in paths])  # no .part left
    second = [json.loads(line) for line in results.read_text().splitlines()[len(first):]]
    assert sorted(r["input"] for r in second) == sorted(str(p) for p in paths)
    skipped = {os.path.basename(r["output"]) for r in second if r["status"] == "skipped"}
    assert skipped == done_before
    assert {r["status"] for r in second} <= {"ok", "skipped"}
    for path in paths:
        single = tmp_path / "single" / path.name
        single.parent.mkdir(exist_ok=True)
        assert run_cli("resize", path, "-o", single, *RULE)[0] == 0
        assert (out / path.name).read_bytes() == single.read_bytes(), path.name


def test_files_of_the_users_in_the_output_folder_are_kept(tmp_path, thread_cluster):
    """Files in OUTDIR that no batch wrote, where outputs would go, are failed rows and
    kept byte for byte, even a picture of the output's size (which a rerun had taken for
    a complete output); the other inputs are resized. A rerun keeps refusing them and
    skips the batch's own output, and --overwrite replaces them."""
    paths = _images(tmp_path / "in", 3)
    out, results = tmp_path / "out", tmp_path / "r.jsonl"
    cluster = ("--scheduler", thread_cluster.scheduler_address, "--results", results)
    out.mkdir()
    single = tmp_path / "single.png"
    assert run_cli("resize", paths[1], "-o", single, *RULE)[0] == 0
    Image.open(single).convert("L").save(out / paths[1].name)  # the output's size
    (out / paths[0].name).write_bytes(b"a note, not a picture")
    mine = {n: (out / n).read_bytes() for n in (paths[0].name, paths[1].name)}
    for expected in ({"failed", "ok"}, {"failed", "skipped"}):
        results.unlink(missing_ok=True)
        code, err = run_cli("batch", tmp_path / "in", "-o", out, *RULE, *cluster)
        rows = [json.loads(line) for line in results.read_text().splitlines()]
        assert code == 1 and {r["status"] for r in rows} == expected, err
        assert sum("exists, and no batch wrote it there" in (r["error"] or "")
                   for r in rows) == 2, rows
        assert {n: (out / n).read_bytes() for n in mine} == mine
    results.unlink()
    code, err = run_cli("batch", tmp_path / "in", "-o", out, *RULE, "--overwrite", *cluster)
    assert code == 0, err
    assert (out / paths[1].name).read_bytes() == single.read_bytes()


def test_bad_files_are_rows_with_their_errors(tmp_path, thread_cluster):
    paths = _images(tmp_path / "in", 2)
    (tmp_path / "in" / "notes.txt").write_text("not an image")
    (tmp_path / "in" / "empty.png").write_bytes(b"")
    (tmp_path / "in" / "cut.png").write_bytes(paths[0].read_bytes()[:200])
    (tmp_path / "in" / "gone.png").symlink_to(tmp_path / "nowhere.png")
    locked = tmp_path / "in" / "locked.png"
    locked.write_bytes(paths[1].read_bytes())
    locked.chmod(0)
    unreadable = not os.access(locked, os.R_OK)  # root reads it anyway
    results = tmp_path / "r.csv"
    code, err = run_cli("batch", tmp_path / "in", "-o", tmp_path / "out", "--width", "50",
                        "--cell", "8", "--results", results, "--scheduler",
                        thread_cluster.scheduler_address)
    assert code == 1, err
    rows = {os.path.basename(r["input"]): r for r in _rows(results)}
    assert set(rows) == {"img00.png", "img01.png", "notes.txt", "empty.png", "cut.png",
                         "gone.png", "locked.png"}
    bad = {"notes.txt", "empty.png", "cut.png", "gone.png"} | ({"locked.png"} if unreadable
                                                               else set())
    for name, row in rows.items():
        assert row["status"] == ("failed" if name in bad else "ok"), row
        assert bool(row["error"]) == (name in bad) and "\n" not in row["error"]
    assert "corrupt or truncated" in rows["cut.png"]["error"]
    assert "no such file" in rows["gone.png"]["error"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir() if p.suffix == ".png") == sorted(
        name for name in rows if name not in bad)


def test_an_unreachable_scheduler_is_one_line(tmp_path):
    _images(tmp_path / "in", 1)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed once the block ends: nothing answers there
    code, err = run_cli("batch", tmp_path / "in", "-o", tmp_path / "out", "--width", "50",
                        "--scheduler", f"tcp://127.0.0.1:{port}", "--results",
                        tmp_path / "r.csv")
    one_line_error(code, err, "scheduler", str(port))
    assert not (tmp_path / "out").exists() and not (tmp_path / "r.csv").exists()


def test_an_output_folder_inside_the_input_folder_is_not_read(tmp_path, thread_cluster):
    _images(tmp_path / "in", 3)
    out = tmp_path / "in" / "out"
    for overwrite in ((), ("--overwrite",)):
        code, err = run_cli("batch", tmp_path / "in", "-o", out, "--width", "50", "--cell",
                            "8", "--results", tmp_path / "in" / "r.csv", *overwrite,
                            "--scheduler", thread_cluster.scheduler_address)
        assert code == 0, err
    assert "3 files inside the output folder" in err
    rows = _rows(tmp_path / "in" / "r.csv")
    assert len(rows) == 6 and all(os.path.dirname(r["input"]) == str(tmp_path / "in")
                                  for r in rows)
    assert sorted(p.name for p in out.iterdir()) == [OUTPUTS_FILE, STATE_FILE, "img00.png",
                                                     "img01.png", "img02.png"]


def test_a_full_disk_stops_the_batch_and_keeps_what_is_done(tmp_path, monkeypatch,
                                                            thread_cluster):
    """The third write fails with ENOSPC after writing part of its file: the two done
    are kept, the partial one is removed, no more are started, the results say where
    the batch stopped, and the command ends with one line and code 2."""
    import ebd.io.files

    paths = _images(tmp_path / "in", 8)
    real, calls = ebd.io.files.encode_image, []

    def encode(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 3:
            with open(path, "wb") as f:
                f.write(b"\x89PNG partial")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(ebd.io.files, "encode_image", encode)
    results = tmp_path / "r.csv"
    code, err = run_cli("batch", tmp_path / "in", "-o", tmp_path / "out", "--width", "50",
                        "--cell", "8", "--results", results, "--scheduler",
                        thread_cluster.scheduler_address)
    line = one_line_error(code, err, "no space left", "stopped", "rerun")
    rows = _rows(results)
    assert rows[-1]["status"] == "stopped" and rows[-1]["error"] in line
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1 and "No space left" in failed[0]["error"]
    assert 2 <= len(ok) < len(paths) - 1  # at most the one in flight finished after it
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == sorted([OUTPUTS_FILE, STATE_FILE]
                             + [os.path.basename(r["output"]) for r in ok])
    for r in ok:
        with Image.open(r["output"]) as im:
            im.load()


def test_a_manifest_gives_each_image_its_size(tmp_path, thread_cluster):
    paths = _images(tmp_path / "in", 3)
    manifest = tmp_path / "in" / "list.csv"
    manifest.write_text("path,size,output\n"
                        f"{paths[0].name},40x60,\n"
                        f"{paths[1].name},,renamed/b.png\n"
                        f"{paths[2].name},0x5,\n"
                        "missing.png,30x30,\n", encoding="utf-8")
    results = tmp_path / "r.jsonl"
    code, err = run_cli("batch", manifest, "-o", tmp_path / "out", "--scale", "0.5",
                        "--cell", "8", "--results", results, "--scheduler",
                        thread_cluster.scheduler_address)
    assert code == 1, err
    rows = {os.path.basename(r["input"]): r for r in
            map(json.loads, results.read_text().splitlines())}
    assert _size(tmp_path / "out" / paths[0].name) == (40, 60)
    assert _size(tmp_path / "out" / "renamed" / "b.png") == (36, 26)  # 72x52 halved
    assert rows[paths[2].name]["status"] == "failed" and "positive" in rows[paths[2].name]["error"]
    assert rows["missing.png"]["status"] == "failed"


def test_urls_through_fsspec(tmp_path, thread_cluster):
    """Inputs and outputs in an fsspec file system (memory://, shared by this process's
    worker thread) give the same bytes as ``ebd resize``."""
    import fsspec

    fs = fsspec.filesystem("memory")
    paths = _images(tmp_path / "in", 3)
    for path in paths:
        fs.pipe_file(f"/batch-in/{path.name}", path.read_bytes())
    try:
        code, err = run_cli("batch", "memory://batch-in", "-o", "memory://batch-out", *RULE,
                            "--scheduler", thread_cluster.scheduler_address)
        assert code == 0, err
        for path in paths:
            single = tmp_path / path.name
            assert run_cli("resize", path, "-o", single, *RULE)[0] == 0
            assert fs.cat_file(f"/batch-out/{path.name}") == single.read_bytes()
    finally:
        fs.rm("/batch-in", recursive=True)
        fs.rm("/batch-out", recursive=True)


def test_other_options_in_the_same_folder_are_refused(tmp_path, thread_cluster):
    _images(tmp_path / "in", 1)
    args = ("batch", tmp_path / "in", "-o", tmp_path / "out", "--width", "50", "--cell", "8",
            "--scheduler", thread_cluster.scheduler_address)
    assert run_cli(*args)[0] == 0
    one_line_error(*run_cli(*args[:-2], "--method", "uniform", *args[-2:]), "method",
                   "--overwrite")
    assert run_cli(*args[:-2], "--method", "uniform", "--overwrite", *args[-2:])[0] == 0


@pytest.mark.parametrize("rule, size", [
    (SizeRule(aspect="16:9"), (1600, 900)), (SizeRule(aspect="16:9", fit="shrink"), (1200, 675)),
    (SizeRule(aspect="1:2"), (1200, 2400)), (SizeRule(aspect="1:2", fit="shrink"), (450, 900)),
    (SizeRule(scale=0.5), (600, 450)), (SizeRule(width=700), (700, 900)),
    (SizeRule(size="10x20"), (10, 20))])
def test_size_rules(rule, size):
    assert rule.output_size(1200, 900) == size


@given(st.text(max_size=12), st.sampled_from(["grow", "shrink"]),
       st.integers(1, 20_000), st.integers(1, 20_000))
def test_aspect_texts_give_a_size_or_one_line(text, fit, w, h):
    try:
        out = SizeRule(aspect=text, fit=fit).output_size(w, h)
    except UserError as exc:
        assert "\n" not in str(exc)
    else:
        assert min(out) >= 1 and (out[0] == w or out[1] == h)


@given(st.lists(st.lists(st.text(max_size=8), max_size=4), max_size=6))
def test_manifests_give_items_or_rows_or_one_line(tmp_path_factory, table):
    from ebd.jobs.batch.inputs import collect_items

    folder = tmp_path_factory.mktemp("manifest")
    manifest = folder / "m.csv"
    with open(manifest, "w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows(table)
    try:
        collected = collect_items([str(manifest)], str(folder / "out"), SizeRule(width=10))
    except UserError as exc:
        assert "\n" not in str(exc)
    else:
        for item in collected.items:
            assert os.path.commonpath([item.output, str(folder / "out")]) == str(folder / "out")
        for row in collected.refused:  # a bad row is a failed row, its error one line
            assert row["status"] == "failed" and "\n" not in row["error"]


def test_a_glob_keeps_the_folders_below_its_base(tmp_path, thread_cluster):
    _images(tmp_path / "in" / "a", 1)
    _images(tmp_path / "in" / "b" / "c", 1)
    (tmp_path / "in" / "skip.jpg").write_bytes(b"")  # the pattern names PNGs only
    code, err = run_cli("batch", f"{tmp_path}/in/**/*.png", "-o", tmp_path / "out",
                        "--height", "30", "--cell", "8", "--format", "jpg", "--progress",
                        "--scheduler", thread_cluster.scheduler_address)
    assert code == 0, err
    assert "2/2" in err and "image/s" in err  # the bar's count and rate
    assert _size(tmp_path / "out" / "a" / "img00.jpg") == (64, 30)  # the width kept
    assert _size(tmp_path / "out" / "b" / "c" / "img00.jpg") == (64, 30)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [OUTPUTS_FILE, STATE_FILE,
                                                                    "a", "b"]

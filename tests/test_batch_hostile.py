"""``ebd batch`` on hostile folders and manifests: symlinks leading out of the output
folder, results onto inputs, repeated and bad manifest rows, special files, a second
batch on one folder, names that are not UTF-8, and a state file nested too deep."""
from __future__ import annotations

import contextlib
import csv
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import fsspec
import numpy as np
import pytest
from PIL import Image

from ebd.errors import UserError
from ebd.jobs.batch.inputs import BatchSettings, collect_items
from ebd.jobs.batch.outdir import (
    LOCK_FILE,
    OUTPUTS_FILE,
    STATE_FILE,
    Written,
    listed_outputs,
    outdir_lock,
)
from ebd.jobs.batch.worker import run_item
from ebd.jobs.resizing import ResizeOptions, SizeRule

from .conftest import one_line_error, run_cli
from .test_batch import _images, _rows

distributed = pytest.importorskip("distributed", reason="ebd batch needs the batch extra")

RULE = ("--width", "40", "--cell", "8")


@pytest.fixture(scope="module")
def threads():
    """A one-worker Dask cluster in this process, shared by this module's tests."""
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                                  dashboard_address=":0") as local:
        yield local


def _batch(threads, *args) -> tuple[int, str]:
    return run_cli("batch", *args, "--scheduler", threads.scheduler_address)


@contextlib.contextmanager
def _fifo(path: Path):
    """A FIFO at ``path``, with a writer waiting on it: code that wrongly reads it gets an
    empty file (and so another error than the one expected) instead of blocking."""
    os.mkfifo(path)
    writer = threading.Thread(target=lambda: open(path, "wb").close(), daemon=True)
    writer.start()
    try:
        yield
    finally:  # a reader of our own, held open until the writer has opened and closed its end
        reader = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        writer.join()
        os.close(reader)


def _listed(out: Path) -> dict[str, bool]:
    """The outputs the folder's list claims, each with whether a batch wrote it."""
    listed = listed_outputs(open(out / OUTPUTS_FILE, "rb"), str(out / OUTPUTS_FILE))
    return {name: source is not None for name, source in listed.items()}


def test_a_symlinked_subfolder_of_the_output_folder_is_a_failed_row(tmp_path, threads):
    """IN/sub/photo.png with OUT/sub a symlink to another folder: that folder's photo.png
    is kept, the row fails naming the symlink, the other image is written."""
    _images(tmp_path / "in" / "sub", 1)
    _images(tmp_path / "in", 1)
    elsewhere = tmp_path / "elsewhere"
    _images(elsewhere, 1, seed=5)
    before = (elsewhere / "img00.png").read_bytes()
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "sub").symlink_to(elsewhere, target_is_directory=True)
    results = tmp_path / "r.csv"
    code, err = _batch(threads, tmp_path / "in", "-o", tmp_path / "out", *RULE,
                       "--results", results)
    assert code == 1, err
    rows = {os.path.relpath(r["input"], tmp_path / "in"): r for r in _rows(results)}
    assert rows["img00.png"]["status"] == "ok"
    assert rows["sub/img00.png"]["status"] == "failed"
    assert "leads out of" in rows["sub/img00.png"]["error"]
    assert (elsewhere / "img00.png").read_bytes() == before
    assert sorted(p.name for p in elsewhere.iterdir()) == ["img00.png"]


def test_the_worker_checks_the_output_folder_again(tmp_path):
    """A symlink made after the items were collected still fails the row, on the worker."""
    _images(tmp_path / "in" / "sub", 1)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    collected = collect_items([str(tmp_path / "in")], str(tmp_path / "out"),
                              SizeRule(width=20))
    assert not collected.refused
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "sub").symlink_to(elsewhere, target_is_directory=True)
    settings = BatchSettings(ResizeOptions())
    row = run_item(collected.items[0], settings)
    assert row["status"] == "failed" and "leads out of" in row["error"], row
    assert not any(elsewhere.iterdir())


def _manifest(path: Path, rows: list[list[str]], header=("path", "size", "output")) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows([list(header), *rows])
    return path


@pytest.mark.parametrize("link", ["same", "symlink", "hardlink"])
def test_results_onto_the_manifest_are_refused(tmp_path, link):
    paths = _images(tmp_path / "in", 1)
    manifest = _manifest(tmp_path / "in" / "list.csv", [[paths[0].name, "", ""]])
    before = manifest.read_bytes()
    results = manifest if link == "same" else tmp_path / "r.csv"
    if link == "symlink":
        results.symlink_to(manifest)
    elif link == "hardlink":
        os.link(manifest, results)
    code, err = run_cli("batch", manifest, "-o", tmp_path / "out", *RULE, "--results", results)
    one_line_error(code, err, "--results", "manifest")
    assert manifest.read_bytes() == before and not (tmp_path / "out").exists()


def test_results_onto_a_file_that_is_no_results_are_refused(tmp_path):
    """An image (hard-linked under a .csv name) or another CSV is never appended to."""
    paths = _images(tmp_path / "in", 1)
    image = tmp_path / "image.csv"
    os.link(paths[0], image)
    other = tmp_path / "other.jsonl"
    other.write_text('{"a": 1}\n')
    for results in (image, other):
        before = results.read_bytes()
        code, err = run_cli("batch", tmp_path / "in", "-o", tmp_path / "out", *RULE,
                            "--results", results)
        one_line_error(code, err, "not the results of a batch")
        assert results.read_bytes() == before and not (tmp_path / "out").exists()


def test_an_output_onto_a_mask_is_a_failed_row(tmp_path, threads):
    """A manifest's output onto the file that --protect names for every image (outputs
    are images: they cannot fall on the results or a manifest, .csv files)."""
    out = tmp_path / "out"
    paths = _images(tmp_path / "in", 2)
    manifest = _manifest(tmp_path / "in" / "list.csv", [[paths[0].name, "", "m.png"],
                                                        [paths[1].name, "", ""]])
    results = tmp_path / "r.csv"
    code, err = _batch(threads, manifest, "-o", out, *RULE, "--protect", out / "m.png",
                       "--results", results)
    assert code == 1, err
    rows = {os.path.basename(r["input"]): r for r in _rows(results)}
    assert [rows[p.name]["status"] for p in paths] == ["failed", "ok"]
    assert "would replace mask" in rows[paths[0].name]["error"]
    assert not (out / "m.png").exists()


def test_repeated_rows_get_a_note_with_their_count(tmp_path, threads):
    """31 rows naming 13 files (through two spellings too): 13 rows, and a note of 18."""
    (tmp_path / "in").mkdir()
    names = [f"f{i:02d}.txt" for i in range(13)]  # not images: each fails at once
    for name in names:
        (tmp_path / "in" / name).write_text("not an image")
    rows = [[name, "", ""] for name in names] + [[names[i % 13], "", ""] for i in range(9)]
    rows += [[f"./{names[i]}", "", ""] for i in range(9)]
    manifest = _manifest(tmp_path / "in" / "list.csv", rows)
    results = tmp_path / "r.csv"
    code, err = _batch(threads, manifest, "-o", tmp_path / "out", *RULE, "--results", results)
    assert code == 1, err
    assert len(_rows(results)) == 13
    notes = [line for line in err.splitlines() if "named again" in line]
    assert len(notes) == 1 and "18 inputs" in notes[0], err


def test_bad_manifest_rows_are_failed_rows(tmp_path, threads):
    paths = _images(tmp_path / "in", 1)
    manifest = _manifest(tmp_path / "in" / "list.csv", [
        [paths[0].name, "", ""], [paths[0].name, "", "../up.png"],
        [paths[0].name, "", "/abs.png"], [paths[0].name, "", ".ebd-batch.json"],
        ["", "", "x.png"], ["nul\x00.png", "", ""], ["x" * 300 + ".png", "", ""]])
    results = tmp_path / "r.jsonl"
    code, err = _batch(threads, manifest, "-o", tmp_path / "out", *RULE, "--results", results)
    assert code == 1, err
    rows = [json.loads(line) for line in results.read_text().splitlines()]
    assert [r["status"] for r in rows].count("ok") == 1 and len(rows) == 7
    errors = " | ".join(r["error"] for r in rows if r["status"] == "failed")
    for words in ("must be a name inside", "hidden", "no path", "NUL", "bytes, over the"):
        assert words in errors, errors
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [OUTPUTS_FILE, STATE_FILE,
                                                                    paths[0].name]


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_manifest_must_be_a_regular_file(tmp_path, kind):
    _images(tmp_path / "in", 1)
    manifest = tmp_path / "list.csv"
    with _fifo(manifest) if kind == "fifo" else contextlib.nullcontext():
        if kind == "device":
            manifest.symlink_to("/dev/null")
        code, err = run_cli("batch", manifest, "-o", tmp_path / "out", *RULE)
    one_line_error(code, err, "manifest", "regular file")
    assert not (tmp_path / "out").exists()


def test_a_fifo_in_a_folder_is_a_failed_row(tmp_path, threads):
    _images(tmp_path / "in", 1)
    results = tmp_path / "r.csv"
    with _fifo(tmp_path / "in" / "pipe.png"):
        code, err = _batch(threads, tmp_path / "in", "-o", tmp_path / "out", *RULE,
                           "--results", results)
    assert code == 1, err
    rows = {os.path.basename(r["input"]): r for r in _rows(results)}
    assert rows["img00.png"]["status"] == "ok"
    assert rows["pipe.png"]["status"] == "failed" and "a FIFO" in rows["pipe.png"]["error"]


def test_a_second_batch_on_one_folder_is_refused(tmp_path, threads):
    """While the lock is held (here, by the test, with the batch's own lock), a real
    second ``ebd batch`` process refuses at once in one line, naming the folder."""
    _images(tmp_path / "in", 1)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "ebd", "batch", str(tmp_path / "in"), "-o", str(out),
               *RULE, "--workers", "1"]
    with outdir_lock(str(out)):
        proc = subprocess.run(command, capture_output=True, text=True, timeout=120)
    one_line_error(proc.returncode, proc.stderr, "another ebd batch", str(out))
    assert not out.exists()  # the lock's folder, made for it and empty, is removed again
    code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [OUTPUTS_FILE, STATE_FILE, "img00.png"]


def test_the_lock_refuses_in_process_too(tmp_path):
    out = tmp_path / "out"
    with outdir_lock(str(out)):
        with pytest.raises(UserError, match="another ebd batch .* one batch at a time"):
            with outdir_lock(str(out)):
                pass
        assert (out / LOCK_FILE).is_file()
    with outdir_lock(str(out)):  # free again
        pass


def test_an_output_folder_through_a_symlink(tmp_path):
    """OUTDIR a symlink to a folder is that folder; a symlink to nothing is one line that
    says so (it was "cannot make ...: File exists"), and nothing is made through it."""
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with outdir_lock(str(tmp_path / "link")):
        assert (tmp_path / "real" / LOCK_FILE).is_file()
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    with pytest.raises(UserError, match="dangling: it is a symlink to nothing .*nowhere"):
        with outdir_lock(str(tmp_path / "dangling")):
            pass
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize("suffix", [".csv", ".jsonl"])
def test_names_that_are_not_utf8_are_written_with_surrogateescape(tmp_path, threads, suffix):
    """7 images, one of them named by bytes that are not UTF-8: the batch completes, and
    its row names the file as its bytes (CSV) or as \\udcXX escapes (JSON Lines)."""
    paths = _images(tmp_path / "in", 7)
    odd = os.fsdecode(os.fsencode(str(tmp_path / "in")) + b"/caf\xe9.png")
    os.rename(paths[0], odd)
    results = tmp_path / f"r{suffix}"
    code, err = _batch(threads, tmp_path / "in", "-o", tmp_path / "out", *RULE,
                       "--results", results)
    assert code == 0, err
    if suffix == ".csv":
        with open(results, newline="", encoding="utf-8", errors="surrogateescape") as f:
            rows = list(csv.DictReader(f))
        assert b"caf\xe9.png" in results.read_bytes()
    else:
        rows = [json.loads(line) for line in results.read_text(encoding="ascii").splitlines()]
    assert len(rows) == 7 and {r["status"] for r in rows} == {"ok"}
    assert odd in {r["input"] for r in rows}
    assert os.path.isfile(os.fsencode(str(tmp_path / "out")) + b"/caf\xe9.png")


def test_a_state_file_nested_too_deep_is_one_line(tmp_path, threads):
    """100,000 nested brackets in .ebd-batch.json: one line (not RecursionError) that
    names the file and --overwrite, which then redoes the folder."""
    _images(tmp_path / "in", 1)
    out = tmp_path / "out"
    out.mkdir()
    (out / STATE_FILE).write_text("[" * 100_000 + "]" * 100_000)
    code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE)
    one_line_error(code, err, STATE_FILE, "nested", "--overwrite")
    assert not (out / "img00.png").exists()
    code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE, "--overwrite")
    assert code == 0, err
    assert json.loads((out / STATE_FILE).read_text())["version"] == 1


@pytest.mark.parametrize("content", [b"x" * 30_000, b'"img00.png"\n' + b"\xff" * 30_000])
def test_a_list_of_outputs_that_is_none_is_one_line(tmp_path, threads, content):
    """A list of claimed outputs with a line too long for any name: one line naming it
    and --overwrite (read a line at a time, never whole), which starts the list again;
    lines that are no name are left out of a list that is one."""
    _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0
    (out / OUTPUTS_FILE).write_bytes(content)
    code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE)
    one_line_error(code, err, OUTPUTS_FILE, "--overwrite")
    code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE, "--overwrite")
    assert code == 0, err
    assert _listed(out) == {"img00.png": True, "img01.png": True}
    (out / OUTPUTS_FILE).write_bytes(b'"img00.png"\n{not json\n\xff\xfe\n"img01.png"\n')
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0  # both still ours


def test_a_state_file_that_is_a_fifo_is_one_line(tmp_path, threads):
    _images(tmp_path / "in", 1)
    out = tmp_path / "out"
    out.mkdir()
    with _fifo(out / STATE_FILE):
        code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE, "--overwrite")
    one_line_error(code, err, STATE_FILE, "a FIFO")
    assert not (out / "img00.png").exists()


def test_a_file_put_where_a_failed_row_claimed_its_output_is_kept(tmp_path, threads):
    """An input that fails leaves its output claimed but unwritten; a file the user puts
    there afterwards is neither replaced nor taken for the output when the input is
    mended (a batch writes outputs whole, so one that is not this input's picture is not
    its output), and --overwrite replaces it."""
    paths = _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    good = paths[1].read_bytes()
    paths[1].write_bytes(b"not a picture")
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 1
    assert not (out / paths[1].name).exists()
    assert _listed(out) == {paths[0].name: True, paths[1].name: False}
    _images(tmp_path / "mine", 1, size=(90, 70))[0].rename(out / paths[1].name)
    mine = (out / paths[1].name).read_bytes()
    paths[1].write_bytes(good)
    code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE)
    assert code == 1 and "exists and is not this input's resized picture" in err, err
    assert paths[1].name in err and "--overwrite" in err
    assert (out / paths[1].name).read_bytes() == mine
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE, "--overwrite")[0] == 0
    assert (out / paths[1].name).read_bytes() != mine


def test_a_folder_of_a_batch_that_kept_no_list_keeps_trusting_what_it_holds(tmp_path,
                                                                            threads):
    """A folder with a state file and no list (an older batch's): its first run claims
    every file it holds, not only its own inputs' outputs, so a later run over all the
    inputs skips them all; each skip records its input's stamp, so that an input edited
    after that is redone."""
    paths = _images(tmp_path / "in", 3)
    out = tmp_path / "out"
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0
    (out / OUTPUTS_FILE).unlink()
    assert _batch(threads, paths[0], "-o", out, *RULE)[0] == 0
    results = tmp_path / "r.jsonl"

    def statuses() -> list[str]:
        results.unlink(missing_ok=True)
        code, err = _batch(threads, tmp_path / "in", "-o", out, *RULE, "--results", results)
        assert code == 0, err
        return [json.loads(line)["status"] for line in results.read_text().splitlines()]

    assert statuses() == ["skipped"] * 3
    listed = listed_outputs(open(out / OUTPUTS_FILE, "rb"), "list")
    assert all(w.stamp and w.input == os.path.realpath(tmp_path / "in" / n)
               for n, w in listed.items())
    Image.open(paths[1]).transpose(Image.Transpose.FLIP_LEFT_RIGHT).save(paths[1])
    assert statuses() == ["skipped", "ok", "skipped"]


@pytest.mark.parametrize("spelling", ["./a.png", "sub//a.png", "sub/./a.png"])
def test_an_output_named_in_another_spelling_is_the_same_claim(tmp_path, threads, spelling):
    _images(tmp_path, 1)[0].rename(tmp_path / "a.png")
    plain = spelling.replace("//", "/").replace("/./", "/").removeprefix("./")
    out = tmp_path / "out"
    for output in (spelling, plain):
        code, err = _batch(threads, _manifest(tmp_path / "m.csv", [["a.png", "", output]]),
                           "-o", out, *RULE)
        assert code == 0, err
    assert _listed(out) == {plain: True}


@pytest.mark.parametrize("kind", ["folder", "fifo"])
@pytest.mark.parametrize("name", [OUTPUTS_FILE, STATE_FILE])
def test_the_batchs_files_of_a_url_folder_that_are_no_files_are_one_line(tmp_path, threads,
                                                                       kind, name):
    _images(tmp_path / "in", 1)
    out = tmp_path / "out"
    out.mkdir()
    if kind == "folder":
        (out / name).mkdir()
        code, err = _batch(threads, tmp_path / "in", "-o", f"local://{out}", *RULE)
    else:
        with _fifo(out / name):
            code, err = _batch(threads, tmp_path / "in", "-o", f"local://{out}", *RULE)
    one_line_error(code, err, name, "not a regular file")
    assert not (out / "img00.png").exists()


def test_a_url_folder_not_yet_made_is_made_and_lists_what_was_written(tmp_path, threads):
    _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    for _ in range(2):
        code, err = _batch(threads, tmp_path / "in", "-o", f"local://{out}", *RULE)
        assert code == 0, err
    assert _listed(out) == {"img00.png": True, "img01.png": True}


def test_a_list_of_outputs_that_links_to_a_users_file_leaves_it_as_it_was(tmp_path,
                                                                         threads):
    """The list read through a link to a file outside: the batch replaces the link with a
    list of its own, and records what it writes there, never in the user's file."""
    _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0
    mine = tmp_path / "notes.txt"
    mine.write_text('"img00.png"\n"img01.png"\n')
    (out / OUTPUTS_FILE).unlink()
    (out / OUTPUTS_FILE).symlink_to(mine)
    (out / "img01.png").unlink()
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0
    assert mine.read_text() == '"img00.png"\n"img01.png"\n'
    assert not (out / OUTPUTS_FILE).is_symlink()
    assert _listed(out) == {"img00.png": True, "img01.png": True}  # img00: its skip's stamp


def test_the_list_of_outputs_is_read_within_its_bounds(monkeypatch):
    """A name's claim and its write are two lines; the lines are bounded at twice the
    names, the names at the batch's items, and a line that cannot be a claim is passed
    over without being parsed."""
    import io

    import ebd.jobs.batch.outdir as outdir

    monkeypatch.setattr(outdir, "MAX_BATCH_ITEMS", 3)
    parsed = []
    real = outdir.parse_json
    monkeypatch.setattr(outdir, "parse_json", lambda text: parsed.append(text) or real(text))

    def read(lines: list[str]) -> dict[str, Written | None]:
        return listed_outputs(io.BytesIO("".join(f"{x}\n" for x in lines).encode()), "list")

    both = [line for n in "abc" for line in (json.dumps(n), json.dumps({"written": n}))]
    assert read(both) == {"a": Written(""), "b": Written(""), "c": Written("")}
    assert read(['{"written": 3}', "[1]", '"x"', "0", "junk"]) == {"x": None}
    assert len(parsed) == 6 + 2  # "[1]", "0" and "junk" are never parsed
    assert read(['{"written": "y", "stamp": 5}', '{"written": "z", "input": "/i", "stamp": '
                 '"1:2:3"}']) == {"y": Written(""), "z": Written("/i", "1:2:3")}
    for lines in (["0"] * 7, ['"a"', '"b"', '"c"', '"d"']):
        with pytest.raises(UserError, match="is not one"):
            read(lines)


def test_an_output_written_from_another_input_is_redone(tmp_path, threads):
    """Two manifests send inputs of one size to one output: the second's is no rerun of
    the first's (which had been skipped as complete), so it is written, and a rerun of it
    skips it; the list records each output's input, in one spelling."""
    pictures = _images(tmp_path / "in", 3, size=(64, 48))
    red, blue = pictures[0], pictures[2].rename(tmp_path / "in" / "blue.png")
    out = tmp_path / "out"
    single = tmp_path / "single.png"
    for source, expected in ((red, "ok"), (blue, "ok"), (blue, "skipped")):
        results = tmp_path / "r.jsonl"
        results.unlink(missing_ok=True)
        manifest = _manifest(tmp_path / "in" / "m.csv", [[source.name, "", "out.png"]])
        code, err = _batch(threads, manifest, "-o", out, *RULE, "--results", results)
        assert code == 0, err
        rows = [json.loads(line) for line in results.read_text().splitlines()]
        assert [r["status"] for r in rows] == [expected]
        assert run_cli("resize", source, "-o", single, *RULE)[0] == 0
        assert (out / "out.png").read_bytes() == single.read_bytes()
    listed = listed_outputs(open(out / OUTPUTS_FILE, "rb"), "list")
    assert listed.keys() == {"out.png"} and listed["out.png"].input == os.path.realpath(blue)


def test_claims_of_files_that_are_gone_leave_the_list(tmp_path, threads):
    """The list keeps the names whose files are there and the batch's own, so it does
    not grow with every name ever claimed; a name in another spelling is the same."""
    _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0
    with open(out / OUTPUTS_FILE, "a") as f:
        f.write('"./gone.png"\n"img00.png"\n  {"written": "./kept.png"}\n')
    (out / "kept.png").write_bytes(b"an earlier batch's")
    (out / "img01.png").unlink()
    assert _batch(threads, tmp_path / "in" / "img00.png", "-o", out, *RULE)[0] == 0
    assert _listed(out) == {"img00.png": True, "kept.png": True}


def test_a_legacy_folder_over_the_item_limit_is_redone_with_overwrite(tmp_path, threads,
                                                                     monkeypatch):
    import ebd.jobs.batch.outdir as outdir

    _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0
    (out / OUTPUTS_FILE).unlink()
    for i in range(4):
        (out / f"other{i}.txt").write_text("an older batch's")
    monkeypatch.setattr(outdir, "MAX_BATCH_ITEMS", 3)
    one_line_error(*_batch(threads, tmp_path / "in", "-o", out, *RULE), "more than 3 files",
                   "--overwrite")
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE, "--overwrite")[0] == 0


def test_a_url_folder_redoes_a_claimed_upload_that_is_not_whole(tmp_path, threads):
    """An upload is not whole until it ends (a full disk, a kill): in a URL folder a
    claimed output that is not whole is redone."""
    paths = _images(tmp_path / "in", 2)
    out = tmp_path / "out"
    assert _batch(threads, paths[0], "-o", f"local://{out}", *RULE)[0] == 0
    (out / OUTPUTS_FILE).write_text('"img00.png"\n"img01.png"\n')  # stopped in its upload
    (out / "img01.png").write_bytes(b"\x89PNG cut short")
    assert _batch(threads, tmp_path / "in", "-o", f"local://{out}", *RULE)[0] == 0
    with Image.open(out / "img01.png") as im:
        im.load()


def test_a_url_folder_on_this_machine_needs_the_folder_it_is_in(tmp_path, threads,
                                                               monkeypatch):
    _images(tmp_path / "in", 1)
    monkeypatch.chdir(tmp_path)
    one_line_error(*_batch(threads, tmp_path / "in", "-o", "local://no/such/out", *RULE),
                   "cannot make the output folder", "No such file")
    assert not (tmp_path / "no").exists()


def test_a_url_folders_list_records_writes_as_the_batch_goes(tmp_path, threads,
                                                              monkeypatch):
    """A URL's list is rewritten every few writes, not only at the end, so a killed
    batch (its end never reached) leaves most of its writes with their inputs; each time
    beside it, then moved over it (a kill in a write straight to it left it empty)."""
    from fsspec.implementations.local import LocalFileSystem

    import ebd.jobs.batch.outdir as outdir

    monkeypatch.setattr(outdir.Claims, "URL_RECORDS", 4)
    monkeypatch.setattr(outdir.Claims, "close", lambda self: None)  # killed before it
    written, pipe = [], LocalFileSystem.pipe_file
    monkeypatch.setattr(LocalFileSystem, "pipe_file",
                        lambda fs, path, *a, **k: written.append(path) or pipe(fs, path, *a, **k))
    _images(tmp_path / "in", 9)
    out = tmp_path / "out"
    assert _batch(threads, tmp_path / "in", "-o", f"local://{out}", *RULE)[0] == 0
    listed = listed_outputs(open(out / OUTPUTS_FILE, "rb"), "list")
    assert len(listed) == 9 and sum(source is not None for source in listed.values()) == 8
    lists = [p for p in written if OUTPUTS_FILE in p]  # each written beside, then moved
    assert len(lists) == 3 and all(p.endswith(".part") for p in lists)
    assert not (out / (OUTPUTS_FILE + ".part")).exists()
    states = [p for p in written if STATE_FILE in p]  # the state file, too: never emptied
    assert len(states) == 1 and states[0].endswith(".part") and (out / STATE_FILE).is_file()


def test_one_input_spelled_as_a_path_or_a_local_url_is_one_input(tmp_path, threads):
    """The same file named as a path and as a ``local://`` URL, turn about: skipped, not
    redone each time; a list grown past twice its lines is written again, whole."""
    _images(tmp_path / "in", 1)
    out, results = tmp_path / "out", tmp_path / "r.jsonl"
    for source in (tmp_path / "in" / "img00.png", f"local://{tmp_path}/in/img00.png") * 2:
        results.unlink(missing_ok=True)
        assert _batch(threads, source, "-o", out, *RULE, "--results", results)[0] == 0
    rows = [json.loads(line) for line in results.read_text().splitlines()]
    assert [r["status"] for r in rows] == ["skipped"]
    with open(out / OUTPUTS_FILE, "a") as f:
        f.write('"img00.png"\n' * 50)
    assert _batch(threads, tmp_path / "in", "-o", out, *RULE)[0] == 0
    assert len((out / OUTPUTS_FILE).read_text().splitlines()) == 1


def test_an_input_or_mask_changed_since_its_output_was_written_is_redone(tmp_path, threads):
    """A rerun skips the outputs whose inputs are as they were, and redoes the one whose
    picture was edited in place (same path, same size) and the one whose protect mask
    changed: each equals ``ebd resize`` of its inputs as they are now."""
    a, b, c = _images(tmp_path / "in", 3)
    mask = tmp_path / "in" / f"{c.stem}.mask.png"
    Image.new("L", Image.open(c).size, 0).save(mask)
    out = tmp_path / "out"
    args = ("-o", out, *RULE, "--protect", "{stem}.mask.png")

    def run() -> dict[str, str]:
        results = tmp_path / "r.jsonl"
        results.unlink(missing_ok=True)
        code, err = _batch(threads, *(p for p in (a, b, c)), *args, "--results", results)
        assert code == 0, err
        return {Path(r["input"]).name: r["status"]
                for r in map(json.loads, results.read_text().splitlines())}

    assert set(run().values()) == {"ok"}
    edited = np.asarray(Image.open(a).convert("RGB"))[::-1].copy()  # same size, upside down
    Image.fromarray(edited).save(a)
    protected = np.zeros(Image.open(c).size[::-1], np.uint8)
    protected[:, : protected.shape[1] // 2] = 255  # the left half kept from squeezing
    Image.fromarray(protected).save(mask)
    assert run() == {a.name: "ok", b.name: "skipped", c.name: "ok"}
    single = tmp_path / "single.png"
    for picture, extra in ((a, ()), (c, ("--protect", mask))):
        assert run_cli("resize", picture, "-o", single, *RULE, *extra)[0] == 0
        assert (out / picture.name).read_bytes() == single.read_bytes(), picture.name
    assert set(run().values()) == {"skipped"}
    stamps = {n: w.stamp for n, w in listed_outputs(open(out / OUTPUTS_FILE, "rb"), "l").items()}
    assert all(stamps.values()) and len(set(stamps.values())) == 3


def test_an_output_whose_record_a_kill_lost_gets_its_stamp_when_skipped(tmp_path, threads):
    """A kill between an output's write and its record leaves only the claim: the rerun
    skips the complete output and records its input's stamp, so a later edit is redone."""
    (picture,) = _images(tmp_path / "in", 1)
    out = tmp_path / "out"
    assert _batch(threads, picture, "-o", out, *RULE)[0] == 0
    (out / OUTPUTS_FILE).write_text(json.dumps(picture.name) + "\n")  # the claim alone
    results = tmp_path / "r.jsonl"
    for expected in ("skipped", "ok"):
        results.unlink(missing_ok=True)
        assert _batch(threads, picture, "-o", out, *RULE, "--results", results)[0] == 0
        assert json.loads(results.read_text())["status"] == expected
        Image.open(picture).transpose(Image.Transpose.FLIP_LEFT_RIGHT).save(picture)


def test_stamps_see_same_size_edits_and_leave_out_what_is_not_read(tmp_path):
    """A same-size rewrite whose time of change is put back is seen (by its ctime); a
    video's stamp leaves out the masks videos do not use; a store that gives no version
    (a zip's member) is stamped by all it says of the file (its checksum)."""
    import zipfile

    from ebd.jobs.batch.inputs import BatchItem
    from ebd.jobs.batch.worker import input_stamp

    (picture,) = _images(tmp_path, 1)
    item = BatchItem(str(picture), str(tmp_path / "o.png"), None)
    before, st = input_stamp(item), picture.stat()
    picture.write_bytes(picture.read_bytes()[::-1])
    os.utime(picture, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert picture.stat().st_mtime_ns == st.st_mtime_ns and input_stamp(item) != before
    mask = tmp_path / "m.png"
    video = BatchItem(str(picture), str(tmp_path / "o.mp4"), None, protect=str(mask),
                      kind="video")
    unmasked = input_stamp(video)
    mask.write_bytes(b"mask")
    assert input_stamp(video) == unmasked and "|" not in unmasked
    stamps = []
    for body in (b"one", b"two"):
        with zipfile.ZipFile(tmp_path / "a.zip", "w") as z:
            z.writestr(zipfile.ZipInfo("in.png", (2020, 1, 1, 0, 0, 0)), body)
        stamps.append(input_stamp(BatchItem(f"zip://in.png::{tmp_path}/a.zip", "o", None)))
    assert stamps[0] != stamps[1] and "-" not in stamps[0]


def test_a_url_inputs_stamp_changes_with_its_bytes(tmp_path):
    from ebd.jobs.batch.inputs import BatchItem
    from ebd.jobs.batch.worker import input_stamp

    (picture,) = _images(tmp_path, 1)
    item = BatchItem(f"local://{picture}", str(tmp_path / "o.png"), None,
                     protect=f"local://{tmp_path}/none.png")
    before = input_stamp(item)
    picture.write_bytes(picture.read_bytes() + b"\0")
    assert before.endswith("|-") and input_stamp(item) != before
    fs = fsspec.filesystem("memory")  # a store that is no local folder: by what it says
    fs.pipe_file("/stamp/in.png", b"one")
    item = BatchItem("memory://stamp/in.png", "memory://stamp/o.png", None)
    before = input_stamp(item)
    fs.pipe_file("/stamp/in.png", b"other")
    assert before != input_stamp(item) and before.startswith("3:")


@pytest.mark.parametrize("spelling", ["folder", "glob"])
def test_a_local_url_folders_files_keep_their_names_and_the_inputs(tmp_path, threads,
                                                                   monkeypatch, spelling):
    """A ``local://`` folder (or glob) of inputs into a ``local://`` OUTDIR, run from /:
    its files' names had been taken relative to the working directory
    (``../../tmp/…/in/a.png``), so the outputs went outside OUTDIR, and from / onto the
    inputs themselves, which ``--overwrite`` then replaced."""
    pictures = _images(tmp_path / "in", 2)
    before = {p: p.read_bytes() for p in pictures}
    monkeypatch.chdir("/")
    source = f"local://{tmp_path}/in" + ("/*.png" if spelling == "glob" else "")
    for extra in ((), ("--overwrite",)):
        code, err = _batch(threads, source, "-o", f"local://{tmp_path}/out", *RULE, *extra)
        assert code == 0, err
    assert {p: p.read_bytes() for p in pictures} == before
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == [p.name for p in pictures]
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.png")) == [
        *(f"in/{p.name}" for p in pictures), *(f"out/{p.name}" for p in pictures)]


def test_an_output_onto_an_input_through_a_linked_subfolder_is_refused_by_name(tmp_path,
                                                                              threads):
    """A manifest row whose output goes through OUT/sub, a link to the inputs' folder, onto
    its own input: refused before any work, naming the input, and the input kept."""
    (picture,) = _images(tmp_path / "in", 1)
    before = picture.read_bytes()
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "sub").symlink_to(tmp_path / "in")
    manifest = _manifest(tmp_path / "in" / "m.csv", [[picture.name, "", f"sub/{picture.name}"]])
    results = tmp_path / "r.jsonl"
    code, err = _batch(threads, manifest, "-o", tmp_path / "out", *RULE, "--overwrite",
                       "--results", results)
    assert code == 1, err
    (row,) = [json.loads(line) for line in results.read_text().splitlines()]
    assert row["status"] == "failed" and f"would replace input {picture}" in row["error"]
    assert picture.read_bytes() == before

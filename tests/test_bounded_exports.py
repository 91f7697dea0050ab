"""Exports stream their frames: a GIF is written a frame at a time, an MP4's frames go to
ffmpeg as they come, no list of frame results grows with the frames, and an export that
cannot fit in the machine's memory is refused before any work."""
from __future__ import annotations

import gc
import io
import json
import math
import os
import weakref
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image, ImageSequence

from ebd import errors
from ebd.exports import frames as exports_frames
from ebd.jobs import animating
from ebd.render import platform
from ebd.solver.limits import MAX_FRAMES

from .conftest import run_cli
from .test_editor import SWAY, dialogs, editor  # noqa: F401 - the editor's fixtures
from .test_outputs import small_project


def moving_frames(count: int, repeats: set[int] = frozenset(), size=(40, 30)) -> list:
    """``count`` RGB frames of noise with a square that moves (a frame in ``repeats``
    repeats the one before)."""
    w, h = size
    base = np.random.default_rng(1).integers(0, 255, (h, w, 3), dtype=np.uint8)
    frames = []
    for i in range(count):
        if i in repeats and frames:
            frames.append(frames[-1].copy())
            continue
        f = base.copy()
        x, y = (3 * i) % (w - 8), (2 * i) % (h - 8)
        f[y:y + 8, x:x + 8] = (40 * i) % 256
        frames.append(f)
    return frames


def read_gif(data: bytes) -> tuple[list[np.ndarray], list[int], int | None]:
    """A GIF's frames as shown (RGB), their durations (ms) and its loop count."""
    im = Image.open(io.BytesIO(data))
    shown = [(np.asarray(f.convert("RGB")).copy(), f.info.get("duration"))
             for f in ImageSequence.Iterator(im)]
    return [s[0] for s in shown], [s[1] for s in shown], im.info.get("loop")


def pillow_gif(frames: list, fps: float) -> bytes:
    """The GIF Pillow's multi-frame save makes of the frames (each quantised to the first
    frame's palette): what the exports wrote before they streamed."""
    rgb = [Image.fromarray(f) for f in frames]
    palette = rgb[0].quantize(255, method=Image.Quantize.MEDIANCUT)
    quantised = [r.quantize(palette=palette, dither=Image.Dither.NONE) for r in rgb]
    out = io.BytesIO()
    quantised[0].save(out, format="GIF", save_all=True, append_images=quantised[1:], loop=0,
                      duration=[exports_frames.gif_delay_ms(n, fps) for n in range(len(rgb))],
                      disposal=1)
    return out.getvalue()


def streamed_gif(frames: list, fps: float) -> bytes:
    out = io.BytesIO()
    stream = exports_frames.GifStream(out, fps)
    for f in frames:
        stream.add(Image.fromarray(f))
    stream.close()
    return out.getvalue()


@given(count=st.integers(1, 12), repeats=st.sets(st.integers(0, 11), max_size=6),
       fps=st.sampled_from([1.0, 10.0, 24.0, 50.0]))
def test_a_streamed_gif_shows_what_pillows_save_showed(count, repeats, fps):
    frames = moving_frames(count, repeats)
    expected, streamed = pillow_gif(frames, fps), streamed_gif(frames, fps)
    want_frames, want_durations, want_loop = read_gif(expected)
    got_frames, got_durations, got_loop = read_gif(streamed)
    assert got_durations == want_durations and got_loop == want_loop == 0
    assert len(got_frames) == len(want_frames)
    assert all(np.array_equal(a, b) for a, b in zip(got_frames, want_frames))
    assert iio.imread(streamed, index=None, extension=".gif").shape == \
        iio.imread(expected, index=None, extension=".gif").shape


@given(count=st.integers(1, 500), fps=st.floats(0.1, 50.0))
def test_a_gifs_delays_add_up_to_its_length_at_any_rate(count, fps):
    """Each frame shows for a whole number of hundredths within one of 1/fps, and the
    delays add up to the animation's length, rounded to a hundredth: at 24 fps 48 frames
    last 2 s (each frame's 4/100 s had made 1.92 s), at 30 fps 1.6 s (not 1.44 s)."""
    delays = [exports_frames.gif_delay_ms(n, fps) for n in range(count)]
    assert all(d % 10 == 0 and abs(d - 1000 / fps) <= 10 for d in delays)
    assert sum(delays) == 10 * math.floor(100 * count / fps + 0.5)
    assert sum(exports_frames.gif_delay_ms(n, 24.0) for n in range(48)) == 2000
    assert sum(exports_frames.gif_delay_ms(n, 30.0) for n in range(48)) == 1600


def test_a_hold_longer_than_a_gifs_longest_delay_goes_on_in_a_frame_that_changes_nothing():
    """70 equal frames at 0.1 fps hold 700 s, over a GIF delay's 655.35 s (Pillow had
    raised OverflowError): the GIF reads back as the same picture for 700 s."""
    frames = moving_frames(2, set())
    still = [frames[0]] * 70 + [frames[1]]
    data = streamed_gif(still, 0.1)
    shown, durations, loop = read_gif(data)
    assert sum(durations) == 710_000 and max(durations) <= exports_frames.MAX_GIF_DELAY_MS
    first, second = read_gif(pillow_gif(frames, 1.0))[0]  # Pillow's pictures of the two
    assert len(shown) == 3 and loop == 0
    assert all(np.array_equal(a, b) for a, b in zip(shown, (first, first, second)))


def test_an_animated_gif_export_reads_back_with_its_frames_durations_and_loop(tmp_path):
    project = small_project(tmp_path, frames=6)
    out = tmp_path / "out.gif"
    code, err = run_cli("animate", project, "-o", out, "--fps", "20")
    assert code == 0, err
    frames, durations, loop = read_gif(out.read_bytes())
    assert len(frames) == 6 and durations == [50] * 6 and loop == 0
    read = iio.imread(out, index=None)
    assert read.shape[0] == 6 and read.shape[1:3] == (32, 48)
    assert iio.immeta(out)["loop"] == 0


@pytest.fixture
def frozen_heap():
    """What lived before the test set aside from the collector (gc.freeze): a collection
    per frame then looks at the test's own objects only, and costs little."""
    gc.collect()
    gc.freeze()
    yield
    gc.unfreeze()


class LiveFrames:
    """Every picture Pillow quantises (one a frame), while it lives."""

    def __init__(self, monkeypatch):
        self.live: list[weakref.ref] = []
        quantize = Image.Image.quantize

        def counted(im, *args, **kwargs):
            out = quantize(im, *args, **kwargs)
            self.live.append(weakref.ref(out))
            return out
        monkeypatch.setattr(Image.Image, "quantize", counted)

    def count(self) -> int:
        gc.collect()
        return sum(r() is not None for r in self.live)


def test_the_gif_writer_holds_a_fixed_few_frames_and_writes_as_they_come(tmp_path, monkeypatch,
                                                                         frozen_heap):
    frames = LiveFrames(monkeypatch)
    writer = exports_frames.FrameWriter(tmp_path / "out.gif", 24)
    held = []
    for i, rgb in enumerate(moving_frames(40, size=(64, 48))):
        writer.add(np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]))
        held.append(frames.count())
        assert writer._gif.written == i  # every frame but the newest is in the file
    writer.commit()
    assert max(held) <= 4  # the palette, the frame shown, the one waiting, the new one
    assert len(read_gif((tmp_path / "out.gif").read_bytes())[0]) == 40


def test_mp4_frames_go_to_ffmpeg_one_at_a_time(tmp_path, monkeypatch):
    sent = []
    write = exports_frames.Ffmpeg.write
    monkeypatch.setattr(exports_frames.Ffmpeg, "write",
                        lambda self, rgb: (sent.append(rgb.shape), write(self, rgb))[1])
    writer = exports_frames.FrameWriter(tmp_path / "out.mp4", 24)
    for i, rgb in enumerate(moving_frames(5, size=(64, 48))):
        writer.add(np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]))
        assert len(sent) == i + 1  # sent before the next frame is drawn
    writer.commit()
    assert sent == [(48, 64, 3)] * 5 and (tmp_path / "out.mp4").stat().st_size > 0


def test_an_export_keeps_no_frame_results(tmp_path, monkeypatch, frozen_heap):
    """The command line's export drops each frame's result once the frame is written."""
    solved, live = animating.frames_solved, []

    def watched(job, anim, progress=None, workers=None):
        for res in solved(job, anim, progress, workers):
            live.append(weakref.ref(res))
            yield res
    monkeypatch.setattr(animating, "frames_solved", watched)
    alive = []
    add = exports_frames.FrameWriter.add

    def counting_add(self, rgba):
        gc.collect()
        alive.append(sum(r() is not None for r in live))
        add(self, rgba)
    monkeypatch.setattr(exports_frames.FrameWriter, "add", counting_add)
    project = small_project(tmp_path, frames=12)
    code, err = run_cli("animate", project, "-o", tmp_path / "out.mp4",
                        "--mesh-out", tmp_path / "mesh.json")
    assert code == 0, err
    assert len(alive) == 12 and max(alive) <= 2
    doc = json.loads((tmp_path / "mesh.json").read_text())
    assert [f["frame"] for f in doc["frames"]] == list(range(12))


def test_the_streamed_mesh_document_is_written_as_a_whole_one_would_be(tmp_path):
    project = small_project(tmp_path, frames=4)
    for name in ("out.gif", "out.glb"):
        mesh = tmp_path / f"{name}.json"
        code, err = run_cli("animate", project, "-o", tmp_path / name, "--mesh-out", mesh)
        assert code == 0, err
        text = mesh.read_text(encoding="utf-8")
        doc = json.loads(text)
        assert text == json.dumps(doc, indent=1) + "\n"  # as ebd.files.save_json writes
        assert len(doc["frames"]) == 4 and doc["kind"] == "triangle-animation"


@pytest.mark.parametrize("name", ["out.gif", "out.mp4", "frames/", "out.glb"])
def test_an_export_past_the_free_memory_is_refused_before_any_work(tmp_path, monkeypatch,
                                                                  name):
    project = small_project(tmp_path, frames=5)
    before = sorted(os.listdir(tmp_path))
    monkeypatch.setattr(platform, "available_memory", lambda: 1_000_000)
    work = []
    monkeypatch.setattr(animating, "frames_solved", lambda *a, **k: work.append(a) or iter(()))
    code, err = run_cli("animate", project, "-o", tmp_path / name,
                        "--mesh-out", tmp_path / "mesh.json")
    assert code == 2 and work == []
    line = err.strip()
    assert "\n" not in line and "memory" in line and "GB is available" in line, err
    assert sorted(os.listdir(tmp_path)) == before  # no output, no temporary file


def test_a_long_streamed_export_needs_no_more_memory_than_a_short_one(tmp_path, monkeypatch):
    size = (5120, 3416)
    need = exports_frames.export_bytes("gif", size)
    assert need < 2e9
    monkeypatch.setattr(platform, "available_memory", lambda: need)
    for frames in (10, MAX_FRAMES):  # the editor's check (its picture is loaded): not refused
        exports_frames.check_export_memory("gif", size, frames)
    monkeypatch.setattr(platform, "available_memory", lambda: need - 1)
    with pytest.raises(errors.UserError, match=f"{MAX_FRAMES} frames of 5120x3416"):
        exports_frames.check_export_memory("gif", size, MAX_FRAMES)


def test_a_mesh_export_counts_the_vertices_it_keeps_for_every_frame():
    from ebd.exports.mesh import motion

    one = motion.held_bytes("glb", 1, 1000)
    assert motion.held_bytes("glb", MAX_FRAMES, 1000) == MAX_FRAMES * one > 0
    assert exports_frames.export_bytes("glb", (640, 427), MAX_FRAMES * one) == MAX_FRAMES * one


def test_the_writer_leaves_nothing_when_aborted(tmp_path):
    writer = exports_frames.FrameWriter(tmp_path / "out.gif", 10)
    writer.add(np.zeros((8, 8, 4), np.uint8))
    writer.abort()
    assert os.listdir(tmp_path) == []
    assert not Path(tmp_path / "out.gif").exists()


def test_the_editor_refuses_an_export_past_the_free_memory_and_keeps_the_work(
        editor, dialogs, qtbot, tmp_path, monkeypatch):
    w = editor
    assert w.open_path(SWAY)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    monkeypatch.setattr(platform, "available_memory", lambda: 1_000_000)
    for name in ("anim.gif", "frames", "anim.glb"):
        assert not w.export_animation(tmp_path / name)
    assert len(dialogs.messages) == 3 and all("memory" in m for m in dialogs.messages)
    assert list(tmp_path.iterdir()) == []
    assert w.doc.path == SWAY and w.mesh is not None

"""Video resizing on a generated clip with a hard cut and a tone: frame counts, shots and
their reset, shot-wise against whole-video passes, jitter, the audio copy, bad input.

Outputs are read back with imageio's FFMPEG plugin and ffmpeg's framecrc muxer, not with
ebd's own reader."""
from __future__ import annotations

import subprocess

import imageio_ffmpeg
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ebd.errors import UserError
from ebd.jobs import video, video_files
from ebd.jobs.resizing import SizeRule, parse_aspect, solve_resize
from ebd.solver.temporal import Jitter

from .conftest import ROOT, decoded, ffmpeg, one_line_error, run_cli

FRAMES, CUT, SIZE = 30, 18, (128, 96)


@pytest.fixture(scope="module")
def clip(tmp_path_factory, clips_module):
    """A moving textured square, a hard cut at frame CUT to another scene, and a tone."""
    path = tmp_path_factory.mktemp("clip") / "cut.mp4"
    return clips_module.moving_object_clip(path, SIZE, FRAMES, CUT, tone=True)


@pytest.fixture(scope="module")
def whole(clip):
    """The whole-video pass's frames (index, shot, pixels, result) at the defaults."""
    info = video_files.probe(clip)
    options = video.VideoOptions(SizeRule(aspect="16:9"))
    return list(video.solve_video(info, options.output_size(info.size), options))


def audio_packets(path) -> list[str]:
    """The first audio track's packets (timestamps, durations, sizes, checksums)."""
    out = ffmpeg("-i", path, "-map", "0:a:0", "-c", "copy", "-f", "framecrc", "-").stdout
    return [line for line in out.decode().splitlines() if not line.startswith("#")]


def test_the_video_is_resized_frame_for_frame_with_its_audio_copied(clip, tmp_path):
    out, report = tmp_path / "out.mp4", tmp_path / "report.json"
    code, err = run_cli("resize", clip, "-o", out, "--aspect", "16:9", "--report", report)
    assert code == 0, err
    frames = decoded(out)
    # 96 * 16 / 9 = 170.7: 171 px, made even for yuv420p
    assert frames.shape == (FRAMES, 96, 172, 3)
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == FRAMES
    copied = audio_packets(out)
    assert copied and copied == audio_packets(clip)  # packet for packet
    import json

    doc = json.loads(report.read_text())
    assert doc["shots"] == [[0, CUT], [CUT, FRAMES]]
    assert doc["frames"] == FRAMES and doc["audio"] == "copied"
    assert doc["output_size"] == [172, 96] and len(doc["iterations"]) == FRAMES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mp4", "report.json"]


def test_the_shots_are_found_at_the_cut(clip):
    assert video.find_shots(clip) == [video_files.Shot(0, CUT), video_files.Shot(CUT, FRAMES)]


def test_the_cut_resets_the_temporal_state(whole):
    options = video.VideoOptions(SizeRule(aspect="16:9"))
    assert [f.shot for f in whole] == [0] * CUT + [1] * (FRAMES - CUT)
    for frame in (whole[0], whole[CUT]):  # each shot's first frame: a single image's resize
        single = solve_resize(options.problem(frame.rgba), frame.result.output_size)
        assert np.array_equal(frame.result.vertices, single.result.vertices)
    # within a shot, the frame after is not solved on its own
    after = whole[CUT + 1]
    single = solve_resize(options.problem(after.rgba), after.result.output_size)
    assert not np.array_equal(after.result.vertices, single.result.vertices)


def test_a_shot_read_by_seeking_has_the_pixels_of_the_whole_pass(clip, whole):
    info = video_files.probe(clip)
    for shot in (video_files.Shot(CUT, FRAMES), video_files.Shot(7, 11)):
        seeked = list(video_files.read_frames(info, shot))
        assert len(seeked) == len(shot)
        for frame, rgba in zip(whole[shot.start:shot.stop], seeked):
            assert np.array_equal(frame.rgba, rgba)


def test_shot_wise_grids_and_frames_equal_the_whole_pass(clip, whole, tmp_path):
    options = video.VideoOptions(SizeRule(aspect="16:9"))
    shots = video.find_shots(clip, options.cut_threshold)
    grids = [video.resize_shot(clip, shot, options) for shot in reversed(shots)][::-1]
    joined = np.concatenate(grids)
    assert np.array_equal(joined, np.stack([f.result.vertices for f in whole]))
    whole_out, joined_out = tmp_path / "whole.mp4", tmp_path / "joined.mp4"
    video.resize_video(clip, whole_out, options)
    assert video.write_video(clip, joined_out, options, iter(joined)) == "copied"
    assert np.array_equal(decoded(whole_out), decoded(joined_out))
    with pytest.raises(UserError, match="one for each"):
        video.write_video(clip, tmp_path / "short.mp4", options, iter(joined[:-1]))
    assert not (tmp_path / "short.mp4").exists()


def _jitter(frames) -> float:
    jitter = Jitter()
    for frame in frames:
        jitter.add(frame.result.vertices, new_shot=frame.index in (0, CUT))
    return jitter.value


def test_the_temporal_term_lowers_the_jitter(clip, whole):
    info = video_files.probe(clip)
    options = video.VideoOptions(SizeRule(aspect="16:9"), temporal_weight=0.0,
                                 saliency_smoothing=0.0)
    alone = list(video.solve_video(info, options.output_size(info.size), options))
    assert _jitter(whole) < 0.5 * _jitter(alone)


def test_a_video_without_audio_gets_none(clips_module, tmp_path):
    clip = clips_module.moving_object_clip(tmp_path / "quiet.mp4", (64, 48), 4, None)
    report = video.resize_video(clip, tmp_path / "out.mp4", video.VideoOptions(SizeRule(width=80)))
    assert report.audio == "none" and report.output_size == (80, 48)
    assert "Audio" not in subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i",
                                          str(tmp_path / "out.mp4")],
                                         capture_output=True, text=True).stderr


def test_audio_an_mp4_cannot_hold_is_encoded_as_aac(clip, tmp_path):
    mkv = tmp_path / "pcm.mkv"
    ffmpeg("-i", clip, "-map", "0", "-c:v", "copy", "-c:a", "pcm_s16le", mkv)
    report = video.resize_video(mkv, tmp_path / "out.mp4", video.VideoOptions(SizeRule(height=64)))
    assert report.audio == "encoded as AAC"
    assert audio_packets(tmp_path / "out.mp4")


def _unchanged(folder, before: dict) -> None:
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


@pytest.mark.parametrize("case", ["audio only", "variable rate", "not a video", "missing",
                                  "bad output", "image flag", "protect"])
def test_bad_input_is_one_line_and_leaves_the_output(case, clip, tmp_path):
    out = tmp_path / "out.mp4"
    out.write_bytes(b"an earlier output")
    source, extra, words = clip, [], []
    if case == "audio only":
        source, words = tmp_path / "tone.mp4", ["no video stream"]
        ffmpeg("-f", "lavfi", "-i", "sine=frequency=440", "-t", "1", "-c:a", "aac", source)
    elif case == "variable rate":
        source, words = tmp_path / "vfr.mp4", ["variable frame rate"]
        ffmpeg("-f", "lavfi", "-i", "testsrc=size=64x48:rate=30", "-t", "1", "-vf",
               "setpts='if(lt(N,10),N,10+(N-10)*3)/30/TB'", "-fps_mode", "vfr",
               "-c:v", "libx264", "-pix_fmt", "yuv420p", source)
    elif case == "not a video":
        source, words = tmp_path / "notes.mp4", ["cannot read video"]
        source.write_text("not a video\n")
    elif case == "missing":
        source, words = tmp_path / "missing.mp4", ["no such file"]
    elif case == "bad output":
        out, words = tmp_path / "out.gif", [".mp4"]
    elif case == "image flag":
        source, extra = ROOT / "assets" / "chelsea.png", ["--temporal-weight", "1"]
        out, words = tmp_path / "out.png", ["for videos"]
    else:
        extra, words = ["--protect", ROOT / "assets" / "chelsea.png"], ["--protect", "video"]
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code, err = run_cli("resize", source, "-o", out, "--aspect", "16:9", *extra)
    one_line_error(code, err, *words)
    _unchanged(tmp_path, before)


def test_an_interrupted_resize_keeps_the_earlier_output(clip, tmp_path):
    out = tmp_path / "out.mp4"
    out.write_bytes(b"an earlier output")

    def interrupt(done, total, result):
        if done == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        video.resize_video(clip, out, video.VideoOptions(SizeRule(aspect="16:9")), interrupt)
    assert [p.name for p in tmp_path.iterdir()] == ["out.mp4"]
    assert out.read_bytes() == b"an earlier output"


@given(st.text(max_size=12))
def test_an_aspect_is_a_bounded_ratio_or_one_user_error(text):
    try:
        ratio = parse_aspect(text)
    except UserError as exc:
        assert "\n" not in str(exc)
    else:
        assert np.isfinite(ratio) and ratio > 0


@given(st.binary(min_size=1, max_size=64), st.integers(0, 4000))
def test_a_damaged_video_reads_or_is_one_user_error(clip, tmp_path_factory, junk, at):
    data = bytearray(clip.read_bytes())
    at = at % len(data)
    data[at:at + len(junk)] = junk
    path = tmp_path_factory.mktemp("damaged") / "damaged.mp4"
    path.write_bytes(bytes(data))
    try:
        info = video_files.probe(path)
        frames = sum(1 for _ in video_files.read_frames(info))
    except UserError as exc:
        assert "\n" not in str(exc)
    else:
        assert frames == info.frames


def test_the_jitter_benchmark_prints_its_rows(monkeypatch, capsys):
    from benchmarks import bench_video_jitter

    assert bench_video_jitter.main(["--size", "96x72", "--frames", "9"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines()
            if line.startswith("| moving") or line.startswith("| pan")]
    assert len(rows) == 2 * len(bench_video_jitter.WAYS)
    jitters = [float(row.split("|")[6]) for row in rows]
    assert all(j >= 0 for j in jitters) and "96x72 to 128x72" in rows[0]


def test_the_gif_script_writes_a_side_by_side_gif(monkeypatch, tmp_path):
    from PIL import Image

    from scripts import video_gif

    monkeypatch.setattr(video_gif, "FRAMES", 3)
    target = tmp_path / "side.gif"
    assert video_gif.main([str(target)]) == 0
    out_w, out_h = video.VideoOptions(SizeRule(aspect="16:9")).output_size(video_gif.SIZE)
    with Image.open(target) as gif:  # the two sides and a 4 px gap
        assert gif.n_frames == 3 and gif.size == (2 * out_w + 4, out_h)

"""Video files: what a video's frames are (:func:`probe`, from its packets), its frames
decoded one at a time (:func:`read_frames`, from any shot), and an H.264 MP4 written
with the first audio track of another video (:class:`VideoWriter`), atomically.

Frames are streamed through imageio-ffmpeg's ffmpeg (never a whole video in memory).
"""
from __future__ import annotations

import re
import subprocess
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ebd import defaults
from ebd.errors import UserError
from ebd.exports.frames import Ffmpeg, check_fps, h264_encoder
from ebd.io.files import AtomicFile
from ebd.io.paths import ffmpeg_file, input_file
from ebd.render.platform import check_output_size
from ebd.solver.limits import MAX_VIDEO_FRAMES

#: Inputs read as videos, by file extension (anything else is an image).
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".mkv", ".webm", ".avi")
#: Audio codecs an MP4 holds as they are (copied); others are encoded as AAC.
MP4_AUDIO_CODECS = ("aac", "mp3", "ac3", "eac3", "opus", "flac", "alac")
#: Frame intervals within this many time-base ticks (or 1% of the median, if more) of
#: each other are a constant frame rate (a millisecond time base rounds 30 fps to 33/34).
VFR_TOLERANCE_TICKS = 1


def is_video(path: str | Path) -> bool:
    """Whether ``path`` names a video by its extension (:data:`VIDEO_SUFFIXES`)."""
    return Path(path).suffix.lower() in VIDEO_SUFFIXES


@dataclass(frozen=True)
class VideoInfo:
    """What the frames of a video are: their size (W, H), each one's presentation time
    (s, from the file's start, in order), the constant frame rate, and the codec of the
    first audio track (None without one)."""

    path: Path
    size: tuple[int, int]
    times: np.ndarray
    fps: Fraction
    audio: str | None

    @property
    def frames(self) -> int:
        return len(self.times)


@dataclass(frozen=True)
class Shot:
    """Frames ``start`` to ``stop - 1`` of a video: one shot, resized on its own."""

    start: int
    stop: int

    def __len__(self) -> int:
        return self.stop - self.start


# --- reading ----------------------------------------------------------------------
def _ffmpeg_exe() -> str:
    import imageio_ffmpeg

    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:  # none found
        raise UserError(str(exc)) from None


_VIDEO_STREAM = re.compile(r"Stream #0:\d+\S*: Video: .*?, (\d+)x(\d+)")
_AUDIO_STREAM = re.compile(r"Stream #\d+:\d+\S*: Audio: (\w+)")
_ROTATION = re.compile(r"rotation of (-?[\d.]+) degrees")
_TIME_BASE = re.compile(r"#tb 0: (\d+)/(\d+)")


def probe(path: str | Path) -> VideoInfo:
    """A video's frames, their times and rate, and its audio codec, from its packets (no
    frame is decoded): one :class:`UserError` line for a missing or unreadable file, one
    without a video stream, without frames, of a variable frame rate, or of frames too
    large."""
    path = input_file(path, "video")
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen([_ffmpeg_exe(), "-hide_banner", "-nostdin",
                                 "-i", ffmpeg_file(path), "-map", "0:v:0", "-c", "copy",
                                 "-f", "framecrc", "-"],
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=log)
        time_base, stamps = None, []
        with proc:
            for line in proc.stdout:
                text = line.decode("ascii", "replace")
                if text.startswith("#"):
                    time_base = time_base or _TIME_BASE.match(text)
                    continue
                stamps.append(int(text.split(",")[2]))
                if len(stamps) > MAX_VIDEO_FRAMES:
                    proc.kill()
                    raise UserError(f"video {path} has over {MAX_VIDEO_FRAMES} frames")
        log.seek(0)
        messages = log.read().decode("utf-8", "replace")
    video = _VIDEO_STREAM.search(messages)
    if "Stream #" not in messages:  # not a file ffmpeg could open
        raise UserError(f"cannot read video {path}: {_last_line(messages)}")
    if video is None:
        raise UserError(f"video {path} has no video stream")
    if proc.returncode:
        raise UserError(f"cannot read video {path}: {_last_line(messages)}")
    if not stamps or time_base is None:
        raise UserError(f"video {path} has no frames")
    w, h = int(video[1]), int(video[2])
    rotation = _ROTATION.search(messages, video.end())
    if rotation is not None and round(float(rotation[1])) % 180:
        w, h = h, w  # ffmpeg turns the frames as players do
    check_output_size((w, h), f"video {path}'s frames")
    audio = _AUDIO_STREAM.search(messages)
    tick = Fraction(int(time_base[1]), int(time_base[2]))
    ticks = np.sort(np.asarray(stamps, dtype=np.int64))
    return VideoInfo(path, (w, h), ticks * float(tick), _frame_rate(path, ticks, tick),
                     None if audio is None else audio[1])


def _last_line(messages: str) -> str:
    lines = messages.strip().splitlines()
    return lines[-1].strip() if lines else "ffmpeg failed"


def _frame_rate(path: Path, ticks: np.ndarray, tick: Fraction) -> Fraction:
    """The constant frame rate of frames at ``ticks`` (sorted), or a UserError for a
    variable one (intervals differing by more than :data:`VFR_TOLERANCE_TICKS` or 1%)."""
    if len(ticks) < 2:
        return Fraction(defaults.FPS)
    steps = np.diff(ticks)
    low, high, middle = int(steps.min()), int(steps.max()), float(np.median(steps))
    if low <= 0 or high - low > max(VFR_TOLERANCE_TICKS, 0.01 * middle):
        ms = float(tick) * 1000.0
        raise UserError(f"video {path} has a variable frame rate (frames {low * ms:.4g} to "
                        f"{high * ms:.4g} ms apart): convert it to a constant rate first "
                        "(docs/pipelines.md, Video)")
    rate = Fraction(len(ticks) - 1) / (int(ticks[-1] - ticks[0]) * tick)
    return check_rate(path, rate.limit_denominator(1001))


def check_rate(path: Path, rate: Fraction) -> Fraction:
    """``rate`` if an MP4 export takes it (:func:`ebd.animation.check_fps`)."""
    try:
        check_fps(float(rate), "mp4")
    except UserError as exc:
        raise UserError(f"video {path}: {exc}") from None
    return rate


def read_frames(info: VideoInfo, shot: Shot | None = None) -> Iterator[np.ndarray]:
    """The frames of ``shot`` (default: all), decoded one at a time, as (H, W, 4) uint8.

    A shot after the first frame is reached by seeking to halfway between its first
    frame's time and the one before (ffmpeg decodes from the keyframe before and drops
    the frames in between), so it gives the same pixels as reading from the start."""
    import imageio_ffmpeg

    shot = shot or Shot(0, info.frames)
    if not 0 <= shot.start < shot.stop <= info.frames:
        raise UserError(f"frames {shot.start} to {shot.stop - 1} are not all in "
                        f"{info.path} (frames 0 to {info.frames - 1})")
    seek = [] if shot.start == 0 else [
        "-ss", f"{(info.times[shot.start - 1] + info.times[shot.start]) / 2:.6f}"]
    w, h = info.size
    frames = imageio_ffmpeg.read_frames(
        ffmpeg_file(info.path), input_params=["-nostdin", *seek],
        output_params=["-map", "0:v:0", "-fps_mode", "passthrough",
                       "-frames:v", str(len(shot))])
    count = 0
    try:
        next(frames)  # the metadata
        for raw in frames:
            if len(raw) != w * h * 3:
                break
            count += 1
            yield cv2.cvtColor(np.frombuffer(raw, np.uint8).reshape(h, w, 3),
                               cv2.COLOR_RGB2RGBA)
    except (OSError, RuntimeError) as exc:
        raise UserError(f"cannot read video {info.path}: {_last_line(str(exc))}") from None
    finally:
        frames.close()
    if count != len(shot):
        raise UserError(f"cannot read video {info.path}: frames {shot.start} to "
                        f"{shot.stop - 1} gave {count} of {len(shot)} frames")


# --- writing ----------------------------------------------------------------------
class VideoWriter:
    """Encodes frames into an H.264 MP4 at ``path`` with the first audio track of
    ``info``'s video, replacing ``path`` only once all is written (:meth:`commit`);
    :meth:`abort` leaves nothing. The video is encoded first, without audio, into a
    temporary file beside ``path``; the audio is then muxed with it into another."""

    def __init__(self, path: str | Path, out_size: tuple[int, int], info: VideoInfo):
        if Path(path).suffix.lower() != ".mp4":
            raise UserError(f"cannot write {path}: a resized video is written as .mp4")
        self.info = info
        self.audio = ("none" if info.audio is None else "copied"
                      if info.audio in MP4_AUDIO_CODECS else "encoded as AAC")
        self._video = AtomicFile(path)
        self._muxed: AtomicFile | None = None
        self._encoder = h264_encoder(self._video.tmp, out_size, info.fps)
        self._mux: Ffmpeg | None = None
        try:
            self._encoder.start()
        except BaseException:
            self.abort()
            raise

    def add(self, rgba: np.ndarray) -> None:
        """Append one (H, W, 4) uint8 frame (its alpha is dropped)."""
        self._encoder.write(np.ascontiguousarray(rgba[..., :3]))

    def commit(self) -> None:
        """Finish the video, add its audio and rename it over the target."""
        self._encoder.close()
        if self.info.audio is None:
            self._video.commit()
            return
        self._muxed = AtomicFile(self._video.path)
        codec = ["copy"] if self.audio == "copied" else ["aac", "-b:a", "192k"]
        self._mux = Ffmpeg(["-i", ffmpeg_file(self._video.tmp),
                            "-i", ffmpeg_file(self.info.path),
                            "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", *codec,
                            "-f", "mp4", ffmpeg_file(self._muxed.tmp)], self._video.path.name)
        self._mux.start()
        self._mux.close()
        self._muxed.commit()
        self._video.discard()

    def abort(self) -> None:
        """Stop ffmpeg and delete what was written."""
        for process in (self._encoder, self._mux):
            if process is not None:
                process.kill()
        for file in (self._video, self._muxed):
            if file is not None:
                file.discard()

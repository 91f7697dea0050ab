"""Playback of the settled frames: a cache of frames solved to the end (as an export solves
them), filled by the solver thread a few frames ahead of the playhead, and a clock that
shows the frame due at the project's fps and counts the frames it drops.

While playing, the playhead and the handles move without asking the solver for a
preview (it fills the cache instead); pausing scrubs to the frame shown, as a click on the
timeline does.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from PySide6.QtCore import QObject
from superqt.utils import signals_blocked

from ebd.editor.host import EditorWindow
from ebd.project.keying import next_play_frame

#: Frames asked of the solver thread at once (it answers with all of them).
AHEAD = 4
#: The most bytes of vertices the cache holds; frames past it are dropped while playing.
CACHE_BYTES = 256 * 2 ** 20


def play_order(frame: int, first: int, last: int, mode: str) -> Callable[[int], int]:
    """The frame shown ``k`` frames after ``frame`` when playing over ``first..last`` in
    ``mode`` (loop or ping-pong, :func:`ebd.project.keying.next_play_frame`)."""
    frames, states, state = [frame], {(frame, 1): 0}, (frame, 1)
    while True:
        state = next_play_frame(*state, first, last, mode)
        if state in states:
            break
        states[state] = len(frames)
        frames.append(state[0])
    lead, cycle = states[state], len(frames) - states[state]
    return lambda k: frames[k] if k < lead else frames[lead + (k - lead) % cycle]


class PlaybackClock:
    """Which frame is due at a time when playing at ``fps`` from ``frame`` (at time
    ``start``, seconds) in the frames' ``order`` (the frame ``k`` frames on; by default
    round ``n_frames``), and the frames dropped: those due that were not shown, because a
    tick came late or the frame was not solved yet."""

    def __init__(self, fps: float, n_frames: int, frame: int, start: float,
                 order: Callable[[int], int] | None = None):
        self.fps, self.n_frames, self.first, self.start = fps, n_frames, frame, start
        self.order = order or (lambda k: (frame + k) % n_frames)
        self._due = 0  # frames due since the start (the first is due at once)
        self.shown = 0
        self.dropped = 0

    def upcoming(self, k: int) -> int:
        """The frame ``k`` frames after the one due last (the start frame before any)."""
        return self.order(max(self._due - 1, 0) + k)

    def tick(self, now: float, ready: Callable[[int], bool]) -> int | None:
        """The frame to show at ``now`` (seconds), or None to keep the picture shown;
        ``ready(frame)`` says whether a frame is solved. The first tick shows the start
        frame when it is ready."""
        # a tick a rounding error early is on time
        due = max(int(math.floor((now - self.start) * self.fps + 1e-6)), 0) + 1
        if due <= self._due:
            return None  # no new frame is due yet
        self.dropped += due - self._due - 1  # due between two ticks: never shown
        self._due = due
        frame = self.order(due - 1)
        if not ready(frame):
            self.dropped += 1
            return None
        self.shown += 1
        return frame


class SettledFrames:
    """Settled vertices of the solver's setups since the last that changed more than a
    pin's angle (:attr:`SolverSession.poses_generation`), by frame, handle targets and
    angles: an edit that changes a frame's targets misses it, and a new setup (a new mesh,
    new handles, other parameters) empties the cache."""

    def __init__(self, limit_bytes: int = CACHE_BYTES):
        self.generation: int | None = None
        self.limit_bytes = limit_bytes
        self._frames: dict[tuple, np.ndarray] = {}
        self._bytes = 0

    @staticmethod
    def key(frame: int, targets: np.ndarray, angles: np.ndarray | None = None) -> tuple:
        """The key of a frame's pose, its targets and angles (distinct from the onion
        skin's keyframe keys)."""
        turned = b"" if angles is None else np.asarray(angles, np.float64).tobytes()
        return ("playback", frame, np.asarray(targets, np.float64).tobytes(), turned)

    def use(self, generation: int) -> None:
        """Hold frames of ``generation``: another empties the cache."""
        if generation != self.generation:
            self.generation, self._frames, self._bytes = generation, {}, 0

    def get(self, key: tuple) -> np.ndarray | None:
        return self._frames.get(key)

    def full(self) -> bool:
        """Whether no more frames fit."""
        return self._bytes >= self.limit_bytes

    def add(self, key: tuple, vertices: np.ndarray) -> None:
        """Keep a frame's vertices, while they fit."""
        if key not in self._frames and not self.full():
            self._frames[key] = vertices
            self._bytes += vertices.nbytes


class PlaybackController(QObject):
    """Plays the window's timeline from :class:`SettledFrames`: the timeline's timer (at the
    project's fps) ticks a :class:`PlaybackClock`; pausing reports the frames dropped."""

    def __init__(self, window: EditorWindow):
        super().__init__(window)
        self.w = window
        self.frames = SettledFrames()
        self.clock: PlaybackClock | None = None
        self._asked: set[tuple] = set()
        self._asked_in = -1  # the setup generation they were asked in
        #: What the last playback dropped, as the status bar said it.
        self.report = ""
        timeline = window.timeline
        timeline.timer.timeout.disconnect(timeline.advance)  # the clock moves the playhead
        timeline.timer.timeout.connect(self.tick)
        timeline.play.toggled.connect(self.toggle)
        window.session.poses_ready.connect(self._poses_ready)

    @property
    def playing(self) -> bool:
        return self.clock is not None

    def toggle(self, on: bool, now: float | None = None) -> None:
        """Start playing from the current frame, or pause and say what was dropped."""
        s = self.w.doc.state
        if on and self.w.doc.mode == "deform" and s.animated:
            start = self.w.keyframes.current_frame
            self.clock = PlaybackClock(s.fps, s.n_frames, start,
                                       time.monotonic() if now is None else now,
                                       play_order(start, *self.w.timeline.play_range(s.n_frames)))
            self.frames.use(self.w.session.poses_generation)
            self._ask()
            self.tick(now)
            return
        clock, self.clock = self.clock, None
        if clock is not None:
            self.report = (f"Played {clock.shown} settled frames at {clock.fps:g} fps, "
                           f"dropped {clock.dropped}")
            self.w.statusBar().showMessage(self.report, 8000)
            self.w.timeline.set_frame(self.w.timeline.bar.frame)  # the paused frame, settled

    def stop(self) -> None:
        """Stop playing without a report or a frame shown (a new document)."""
        self.clock = None

    def tick(self, now: float | None = None) -> None:
        """Show the frame due now, if it is solved (without keyframes, only move the
        playhead on)."""
        clock, session, timeline = self.clock, self.w.session, self.w.timeline
        if clock is None:
            if timeline.play.isChecked():
                timeline.advance()
            return
        if session.mesh is None:
            return
        self.frames.use(session.poses_generation)
        frame = clock.tick(time.monotonic() if now is None else now,
                           lambda f: self.frames.get(self._key(f)) is not None)
        if frame is not None:
            self.w.doc.state.show_frame(frame)  # the handles follow, without a preview solve
            with signals_blocked(timeline):
                timeline.set_frame(frame)
            self.w.rig.show_frame(frame)  # the dope sheet's playhead too
            session.show_pose(self.frames.get(self._key(frame)))
        self._ask()

    def _key(self, frame: int) -> tuple:
        return self._request(frame)[0]

    def _request(self, frame: int, anim=None) -> tuple[tuple, tuple]:
        """A frame's cache key and its solve's request (:meth:`Animation.request`)."""
        if anim is None:
            s = self.w.doc.state
            anim = s.animation(s.ready_objects())
        request = anim.request(frame)
        return SettledFrames.key(frame, *request), request

    def _ask(self) -> None:
        """Ask the solver thread for the next frames not in the cache, from the playhead
        on, unless it is at them already."""
        waiting = self._asked and self._asked_in == self.w.session.generation
        if self.clock is None or waiting or self.frames.full():
            return
        s, clock = self.w.doc.state, self.clock
        anim = s.animation(s.ready_objects())
        wanted = {}
        for step in range(s.n_frames):
            key, request = self._request(clock.upcoming(step), anim)
            if self.frames.get(key) is None:
                wanted[key] = request
                if len(wanted) == AHEAD:
                    break
        if wanted:
            self._asked, self._asked_in = set(wanted), self.w.session.generation
            self.w.session.post_poses(wanted)

    def _poses_ready(self) -> None:
        """Move the frames that arrived into the cache (out of the session's poses, which
        the onion skin's keyframes share), and ask for the next ones."""
        session = self.w.session
        self.frames.use(session.poses_generation)
        for key in [k for k in session.poses if k[0] == "playback"]:
            self.frames.add(key, session.poses.pop(key))
        self._asked = set()
        self._ask()

"""The editor's playback: settled frames from a cache at the project's fps, and the frames
it drops (the clock's counts, on given times: no test here waits on real time)."""
from __future__ import annotations

import json

import numpy as np

from ebd.editor.playback import PlaybackClock, SettledFrames, play_order
from ebd.jobs import deforming
from ebd.project.document import load_project

from .test_bones import TWO, limb_project
from .test_editor import SWAY, dialogs, editor, vertex_targets  # noqa: F401 - fixtures


def test_the_clock_shows_the_frame_due_and_counts_what_it_drops():
    clock = PlaybackClock(fps=10, n_frames=5, frame=3, start=100.0)
    ready = lambda frame: True  # noqa: E731
    assert clock.tick(100.0, ready) == 3  # the start frame at once
    assert clock.tick(100.05, ready) is None  # the next is not due yet
    assert clock.tick(100.1, ready) == 4
    assert clock.tick(100.35, ready) == 1  # a late tick: frame 0 was due and never shown
    assert (clock.shown, clock.dropped) == (3, 1)
    assert clock.tick(100.4, lambda frame: frame != 2) is None  # not solved yet: dropped
    assert clock.tick(100.45, ready) is None  # and not shown late either
    assert clock.tick(100.5, ready) == 3  # the loop goes on
    assert (clock.shown, clock.dropped) == (4, 2)


def test_the_clock_plays_the_timelines_range_in_its_mode():
    """Settled playback goes the way the timeline's own ticks do: over in..out, round in a
    loop, forth and back in ping-pong, from a start frame outside the range into it."""
    assert [play_order(5, 3, 6, "loop")(k) for k in range(7)] == [5, 6, 3, 4, 5, 6, 3]
    assert [play_order(4, 3, 6, "ping-pong")(k) for k in range(9)] == [4, 5, 6, 5, 4, 3, 4,
                                                                       5, 6]
    assert [play_order(9, 3, 6, "ping-pong")(k) for k in range(4)] == [9, 6, 5, 4]
    assert [play_order(0, 2, 2, "loop")(k) for k in range(3)] == [0, 2, 2]
    clock = PlaybackClock(fps=10, n_frames=8, frame=5, start=0.0,
                          order=play_order(5, 3, 6, "ping-pong"))
    assert [clock.tick(k / 10, lambda frame: True) for k in range(5)] == [5, 6, 5, 4, 3]
    assert clock.upcoming(1) == 4


def test_the_cache_misses_other_targets_and_empties_for_another_setup():
    frames = SettledFrames(limit_bytes=3 * 16 * 10)
    frames.use(1)
    pose = np.zeros((10, 2))
    a = SettledFrames.key(4, np.array([[1.0, 2.0]]))
    frames.add(a, pose)
    assert frames.get(a) is pose
    assert frames.get(SettledFrames.key(4, np.array([[1.0, 2.5]]))) is None  # an edited key
    assert frames.get(SettledFrames.key(5, np.array([[1.0, 2.0]]))) is None
    for f in range(5):
        frames.add(SettledFrames.key(f, np.zeros((1, 2))), pose)
    assert frames.full() and frames.get(SettledFrames.key(3, np.zeros((1, 2)))) is None
    frames.use(1)
    assert frames.get(a) is pose
    frames.use(2)  # a new mesh, new handles or parameters
    assert frames.get(a) is None and not frames.full()


def test_playback_shows_settled_frames_and_reports_the_dropped(editor, qtbot):
    w = editor
    assert w.open_path(SWAY)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    s = w.doc.state
    s.n_frames = 6
    s.keyframes = [(0, s.keyframes[0][1]), (5, s.keyframes[1][1])]
    playback = w.playback
    playback.toggle(True, now=0.0)  # as the Play button does, on the tests' clock
    assert playback.clock.dropped == 1  # frame 0 was due before it was solved
    keys = [playback._key(f) for f in range(6)]
    qtbot.waitUntil(lambda: all(playback.frames.get(k) is not None for k in keys),
                    timeout=30000)
    for step in range(1, 7):
        playback.tick(now=step / s.fps)
        frame = step % 6
        assert w.timeline.bar.frame == frame and w.rig.sheet.frame == frame  # dope sheet too
        assert w.canvas.vertices is playback.frames.get(keys[frame])
        assert np.abs(w.canvas.vertices[w.mesh.handles]
                      - vertex_targets(w, s.targets)).max() < 1e-6  # settled on its targets
    assert (playback.clock.shown, playback.clock.dropped) == (6, 1)
    s.interpolation = "ease"  # an edit: the in-betweens' targets change
    assert playback.frames.get(playback._key(2)) is None
    assert playback.frames.get(playback._key(5)) is not None  # a key's: the same targets
    playback.toggle(False)
    assert playback.clock is None and "dropped 1" in w.statusBar().currentMessage()


def open_keyed_pin(w, qtbot, folder):
    """Open a limb whose pin is keyed from 10 to 50 degrees over frames 0 to 4."""
    handle = [{"rest": [265, 150], "target": [265, 150], "angle": 10.0}]
    pins = [{"channel": "pin", "handle": 0, "frame": f, "value": v} for f, v in ((0, 10), (4, 50))]
    path = limb_project(folder, TWO, pins, handle, frames=5)
    assert w.open_path(path)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    return path


def still_of(path, angle: float) -> np.ndarray:
    """The command line's settled mesh of the project at ``path`` with its pin at
    ``angle``, its keys aside."""
    doc = json.loads(path.read_text())
    doc["handles"][0]["angle"] = angle
    still = path.with_name("still.ebd.json")
    still.write_text(json.dumps(doc))
    return deforming.solve_project(load_project(still)).result.vertices


def test_playback_turns_keyed_pins_as_the_command_line_does(editor, qtbot, tmp_path):
    """Keys on a pin (10 to 50 degrees over frames 0 to 4), in a project of keys per
    channel: the playhead's frame shows the handle's angle, and playback caches every
    frame, each the command line's still of its angle, to the bit."""
    w = editor
    path = open_keyed_pin(w, qtbot, tmp_path)
    w.timeline.set_frame(2)
    assert w.doc.state.angles[0] == 30.0
    playback = w.playback
    playback.toggle(True, now=0.0)
    keys = [playback._key(f) for f in range(5)]
    qtbot.waitUntil(lambda: all(playback.frames.get(k) is not None for k in keys),
                    timeout=30000)
    playback.tick(now=1.0 / w.doc.state.fps)  # on to frame 3, at 40 degrees
    assert w.timeline.bar.frame == 3
    playback.toggle(False)
    for f, angle in ((1, 20.0), (4, 50.0)):
        assert np.array_equal(playback.frames.get(keys[f]), still_of(path, angle)), f
    # paused, the canvas settles on the paused frame's own angle (a new setup of the
    # solver on the same mesh), and playing again still has every frame cached
    paused = w.timeline.bar.frame
    assert w.wait_converged()
    assert np.abs(w.canvas.vertices - still_of(path, 10.0 * (1 + paused))).max() <= 0.25
    playback.toggle(True, now=10.0)
    assert all(playback.frames.get(k) is not None for k in keys)
    playback.toggle(False)


def test_the_onion_skin_poses_keyed_pins_as_the_command_line_does(editor, qtbot, tmp_path):
    """The onion skin's outlines at the keys before and after the playhead turn the pin as
    those keys do (10 and 50 degrees): each is the command line's still of its angle, to
    the bit."""
    w = editor
    path = open_keyed_pin(w, qtbot, tmp_path)
    w.timeline.onion.setChecked(True)
    w.timeline.set_frame(2)
    qtbot.waitUntil(lambda: len(w.canvas.onion) == 2, timeout=30000)
    for (pose, _), angle in zip(w.canvas.onion, (10.0, 50.0)):
        assert np.array_equal(pose, still_of(path, angle))

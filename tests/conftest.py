"""Shared fixtures: sample images, a headless GL context, the CLI runner."""
from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent

# "ci": a fixed, reproducible budget (tests/test_fuzz.py scales its cases from
# max_examples and takes about 20 s); "long": HYPOTHESIS_PROFILE=long, by hand.
settings.register_profile("ci", max_examples=20, deadline=None, derandomize=True,
                          database=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=1000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
#: The profile's examples per test; a test that needs more asks for a multiple of it, so
#: that the long profile runs it longer too.
BUDGET = settings.default.max_examples

SAMPLES = ["chelsea.png", "coffee.jpg", "rocket.jpg"]


def _start_xvfb() -> None:
    """Start a private Xvfb for the editor's tests when there is no display."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        raise pytest.UsageError("no display and no Xvfb: run the tests with scripts/test.sh, "
                                "which installs it")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(write_fd), "-screen", "0", "1600x1200x24",
                             "-nolisten", "tcp"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_fd)
    number = b""
    while not number.endswith(b"\n"):
        chunk = os.read(read_fd, 16)
        if not chunk:
            raise pytest.UsageError("Xvfb did not start")
        number += chunk
    os.close(read_fd)
    atexit.register(proc.terminate)
    os.environ["DISPLAY"] = ":" + number.decode().strip()


def pytest_configure(config) -> None:
    """A display for Qt (Xvfb unless one is set), private settings, OpenGL 3.3 core.
    Each test process (pytest-xdist's workers) gets an Xvfb of its own: on a shared one,
    a real editor window of one process can cover another's that xdotool clicks."""
    own_xvfb = os.environ.get("EBD_TEST_XVFB") and os.environ.get("PYTEST_XDIST_WORKER")
    if not os.environ.get("DISPLAY") or own_xvfb:
        _start_xvfb()
        os.environ["EBD_TEST_XVFB"] = "1"
    os.environ["QT_QPA_PLATFORM"] = "xcb"
    # Qt on EGL too: a GLX context beside the tests' standalone EGL one crashes Mesa
    os.environ["QT_XCB_GL_INTEGRATION"] = "xcb_egl"
    home = tempfile.mkdtemp(prefix="ebd-test-home-")
    os.environ["XDG_CONFIG_HOME"] = os.path.join(home, "config")
    os.environ["XDG_DATA_HOME"] = os.path.join(home, "data")
    os.environ["XDG_STATE_HOME"] = os.path.join(home, "state")
    # Mesa's shader cache too: test processes sharing one could read each other's
    # half-written entries
    os.environ["XDG_CACHE_HOME"] = os.path.join(home, "cache")
    atexit.register(shutil.rmtree, home, ignore_errors=True)
    from ebd.editor.main import configure_qt
    configure_qt()


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_teardown(item):
    """After pytest-qt has closed a test's widgets and asked Qt to delete them later,
    delete them now: Qt deletes later only from an event loop that the tests never leave,
    so every window of a test process stayed alive, with its timers, menus and event
    filters, and later tests ran slower."""
    result = yield
    from PySide6.QtCore import QEvent
    from PySide6.QtWidgets import QApplication

    if QApplication.instance() is not None:
        QApplication.sendPostedEvents(None, QEvent.DeferredDelete)
    return result


@pytest.fixture(scope="session")
def session_gl_context():
    """One standalone EGL context for the whole session."""
    from ebd.render.platform import standalone_context
    return standalone_context()


@pytest.fixture
def gl_context(session_gl_context):
    """The session's context, made current for the test: the command line's runs in the
    same process make contexts of their own, and the last one made is current."""
    with session_gl_context:
        yield session_gl_context


@pytest.fixture(scope="session")
def sample_images():
    """The bundled photographs as RGBA arrays, by file name."""
    return {name: np.asarray(Image.open(ROOT / "assets" / name).convert("RGBA"))
            for name in SAMPLES}


@pytest.fixture(scope="session")
def clips_module():
    """``benchmarks/clips.py``: the generated video clips of the benchmarks and tests."""
    from benchmarks import clips

    return clips


@pytest.fixture(scope="session")
def cluster():
    """A real local Dask cluster of two worker processes, one thread each."""
    distributed = pytest.importorskip("distributed", reason="ebd batch needs the batch extra")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=":0") as local:
        yield local


@pytest.fixture
def thread_cluster():
    """A one-worker Dask cluster in this process (tests patch what its worker calls)."""
    distributed = pytest.importorskip("distributed", reason="ebd batch needs the batch extra")
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                                  dashboard_address=":0") as local:
        yield local


def ffmpeg(*args: str) -> subprocess.CompletedProcess:
    """Run imageio-ffmpeg's ffmpeg quietly; its output."""
    import imageio_ffmpeg

    return subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", *map(str, args)],
                          capture_output=True, check=True)


def decoded(path) -> np.ndarray:
    """A video's frames, (frames, H, W, 3), decoded by imageio's FFMPEG plugin (not by
    ebd's reader)."""
    import imageio.v3 as iio

    return np.stack(list(iio.imiter(path, plugin="FFMPEG")))


def run_cli(*args: str) -> tuple[int, str]:
    """Run ``ebd`` in-process; returns (exit code, stderr text)."""
    import contextlib
    import io

    from ebd.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:  # argparse usage errors
            code = int(exc.code or 0)
    return code, err.getvalue()


def wait_for(condition, what: str, timeout: float = 60.0):
    """Poll ``condition`` until it gives a true value, and return that value; fail after
    ``timeout`` seconds. For files and other processes, which send the tests no signal to
    wait on: the poll ends on the condition itself, not after a fixed time."""
    end = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def group_running(group: int) -> bool:
    """Whether a process of the process group ``group`` still runs (a zombie, dead and
    unreaped where nothing reaps orphans, does not)."""
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            state, _parent, pgrp = stat_file.read_text().rsplit(")", 1)[1].split()[:3]
        except OSError:
            continue
        if int(pgrp) == group and state != "Z":
            return True
    return False


def one_line_error(code: int, err: str, *words: str) -> str:
    """Check that a run failed with exit code 2 and one line naming ``words``; the line."""
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]
    return lines[0]

"""The headless renderer's fallback order, with the platform's OpenGL forced to fail:
EGL, then moderngl's default backend, then the CPU."""
from __future__ import annotations

import threading

import moderngl
import numpy as np
import pytest
from PIL import Image

from ebd.render import platform
from ebd.render.cpu_renderer import CpuRenderer
from ebd.render.renderer import MeshRenderer

from .conftest import ROOT, run_cli


@pytest.fixture
def backends(monkeypatch):
    """moderngl's context factory with chosen backends failing; records what was tried."""
    real = moderngl.create_standalone_context
    tried: list = []
    failing: set = set()

    def create(require=None, **settings):
        backend = settings.get("backend")
        tried.append(backend)
        if backend in failing:
            raise Exception(f"{backend or 'default'} backend unavailable (forced)")
        return real(require=require, backend="egl")  # this machine's one working backend

    monkeypatch.setattr(moderngl, "create_standalone_context", create)
    monkeypatch.setattr(platform, "_thread", threading.local())  # no context made yet
    platform.headless_max_side.cache_clear()
    platform._note_cpu_fallback.cache_clear()
    yield tried, failing
    platform.headless_max_side.cache_clear()
    platform._note_cpu_fallback.cache_clear()


def test_egl_first(backends):
    tried, failing = backends
    assert isinstance(platform.headless_renderer(), MeshRenderer)
    assert tried == ["egl"]


def test_the_default_backend_when_egl_fails(backends):
    tried, failing = backends
    failing.add("egl")
    assert isinstance(platform.headless_renderer(), MeshRenderer)
    assert tried == ["egl", None]


def test_the_cpu_without_any_opengl(backends, capsys):
    tried, failing = backends
    failing.update({"egl", None})
    with pytest.raises(platform.NoOpenGL, match="egl: .*forced.*default: .*forced"):
        platform.standalone_context()
    assert isinstance(platform.headless_renderer(), CpuRenderer)
    assert isinstance(platform.headless_renderer(), CpuRenderer)
    notes = capsys.readouterr().err.strip().splitlines()
    assert len(notes) == 1 and "drawing on the CPU" in notes[0]  # said once
    assert platform.headless_max_side() == CpuRenderer.MAX_SIDE


def test_the_command_line_works_without_opengl(backends, tmp_path):
    """``ebd resize`` and ``ebd deform`` without OpenGL: the CPU's pictures are the GPU's."""
    tried, failing = backends
    jobs = {"resize": ["resize", ROOT / "assets" / "coffee.jpg", "--width", "900"],
            "deform": ["deform", ROOT / "assets" / "rocket-bend.ebd.json",
                       "--background", "original"]}
    for name, args in jobs.items():
        code, err = run_cli(*args, "-o", tmp_path / f"{name}-gpu.png")
        assert code == 0, err
    failing.update({"egl", None})
    platform.headless_max_side.cache_clear()
    for name, args in jobs.items():
        code, err = run_cli(*args, "-o", tmp_path / f"{name}-cpu.png")
        assert code == 0, err
        gpu, cpu = (np.asarray(Image.open(tmp_path / f"{name}-{k}.png").convert("RGB"), float)
                    for k in ("gpu", "cpu"))
        assert gpu.shape == cpu.shape
        mse = np.mean((gpu - cpu) ** 2)
        assert 10 * np.log10(255.0 ** 2 / max(mse, 1e-12)) > 40


def test_a_renderer_made_before_the_size_probe_still_draws():
    """The first headless_max_side() of a process makes and releases a context of its own;
    a renderer made before it (a batch worker's, kept for its next images) draws on."""
    platform.headless_max_side.cache_clear()
    renderer = platform.headless_renderer()
    assert platform.headless_max_side() >= 1024
    image = np.full((8, 8, 4), 200, np.uint8)
    renderer.set_image(image)
    rest = np.array([[0, 0], [8, 0], [8, 8], [0, 8]], float)
    renderer.set_mesh(rest, np.array([[0, 1, 2], [0, 2, 3]]), rest)
    assert (renderer.render((8, 8))[..., :3] == 200).all()


def test_a_jobs_own_renderer_is_released_and_the_threads_context_draws_on():
    """A renderer made for a job (``own_renderer()``) releases its textures, buffers,
    programs and framebuffers when the job ends, not the thread's shared context, where
    the next job draws as before; a renderer the caller gave is left as it is."""
    image = np.full((8, 8, 4), 200, np.uint8)
    rest = np.array([[0, 0], [8, 0], [8, 8], [0, 8]], float)
    quads = np.array([[0, 1, 2], [0, 2, 3]])

    def draw(renderer):
        renderer.set_image(image)
        renderer.set_mesh(rest, quads, rest)
        return renderer.render((8, 8), samples=4)

    for _ in range(2):
        with platform.own_renderer() as renderer:
            assert (draw(renderer)[..., :3] == 200).all()
            held = [renderer.texture, renderer.mesh_prog, *renderer._targets]
        assert renderer.texture is None
        assert all(type(obj.mglo).__name__ == "InvalidObject" for obj in held)
    given = platform.headless_renderer()
    with platform.own_renderer(given) as renderer:
        assert renderer is given
        draw(renderer)
    assert given.texture is not None and (draw(given)[..., :3] == 200).all()


def test_a_private_renderer_is_released_with_its_own_context():
    """``own_renderer(private=True)`` (the editor's exports, in their worker threads) draws
    on a context of its own, released when the block ends, and leaves the thread's shared
    context current and drawing."""
    image = np.full((8, 8, 4), 200, np.uint8)
    rest = np.array([[0, 0], [8, 0], [8, 8], [0, 8]], float)
    shared = platform.thread_context()
    with platform.own_renderer(private=True) as renderer:
        assert renderer.ctx is not shared
        renderer.set_image(image)
        renderer.set_mesh(rest, np.array([[0, 1, 2], [0, 2, 3]]), rest)
        assert (renderer.render((8, 8), samples=4)[..., :3] == 200).all()
        private = renderer.ctx
    assert type(private.mglo).__name__ == "InvalidObject"
    with platform.own_renderer() as after:
        assert after.ctx is shared
        after.set_image(image)
        after.set_mesh(rest, np.array([[0, 1, 2], [0, 2, 3]]), rest)
        assert (after.render((8, 8))[..., :3] == 200).all()

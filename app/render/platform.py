"""What differs between machines, in one place: the headless OpenGL a machine offers
for the command line, the CPU renderer where it offers none, and the memory it has.

The editor draws with its window's own OpenGL context and needs none of this.
"""
from __future__ import annotations

import contextlib
import functools
import os
import sys
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import moderngl

from ebd.errors import UserError
from ebd.render.cpu_renderer import CpuRenderer
from ebd.render.renderer import MeshRenderer, check_render_size, max_side
from ebd.solver.limits import (
    MEMORY_BASE_BYTES,
    MEMORY_BYTES_PER_IMAGE_PIXEL,
    MEMORY_BYTES_PER_OUTPUT_PIXEL,
)

#: Headless OpenGL backends, in the order tried: EGL (Linux without a display, Mesa's
#: llvmpipe where there is no GPU), then moderngl's default for the platform (WGL on
#: Windows, CGL on macOS, GLX on X11).
BACKENDS = ("egl", None)


class NoOpenGL(RuntimeError):
    """No headless OpenGL 3.3 context could be made; the message says why for each."""


def standalone_context() -> moderngl.Context:
    """A headless OpenGL 3.3 context from the first backend that gives one."""
    failures = []
    for backend in BACKENDS:
        try:
            settings = {"backend": backend} if backend else {}
            return moderngl.create_standalone_context(require=330, **settings)
        except Exception as exc:  # moderngl raises plain Exception for a missing library
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            failures.append(f"{backend or 'default'}: {reason}")
    raise NoOpenGL("no headless OpenGL 3.3 context (" + "; ".join(failures) + ")")


#: Each thread's headless context (:func:`thread_context`).
_thread = threading.local()


def thread_context() -> moderngl.Context:
    """This thread's headless context, made on its first use and made current again on
    each (another context may have been made current since). One context serves every
    picture a thread draws: a driver compiles its shaders and its mipmap pass once per
    context (about 0.13 s with llvmpipe). Each renderer sets the blending, point size and
    viewport it draws with."""
    ctx = getattr(_thread, "ctx", None)
    if ctx is None:
        ctx = _thread.ctx = standalone_context()
    else:
        ctx.__enter__()  # current again: glcontext keeps the one it replaced, unused
    return ctx


def headless_renderer(private: bool = False) -> MeshRenderer | CpuRenderer:
    """The GPU renderer on this thread's headless context (``private``: on a context of
    its own, which the caller releases), or the CPU renderer without OpenGL."""
    try:
        return MeshRenderer(standalone_context() if private else thread_context())
    except NoOpenGL as exc:
        _note_cpu_fallback(str(exc))
        return CpuRenderer()


@contextlib.contextmanager
def own_renderer(renderer: MeshRenderer | CpuRenderer | None = None, *,
                 private: bool = False) -> Iterator[MeshRenderer | CpuRenderer]:
    """``renderer``, or a :func:`headless_renderer` made for the block and released when
    it ends (a job's objects would otherwise stay in its thread's context); ``private``:
    on a context of its own, released with it (in the thread that made it)."""
    if renderer is not None:
        yield renderer
        return
    made = headless_renderer(private)
    try:
        yield made
    finally:
        ctx = getattr(made, "ctx", None) if private else None
        if ctx is not None:
            ctx.release()  # its objects go with it
        else:
            made.release()


@functools.cache
def _note_cpu_fallback(reason: str) -> None:
    """Say once per process that pictures are drawn on the CPU, and why."""
    sys.stderr.write(f"note: {reason}; drawing on the CPU instead\n")


@functools.cache
def headless_max_side() -> int:
    """The largest picture side the headless renderer draws, found once per process, on a
    thread of its own: the context it makes and releases would otherwise leave the
    calling thread without its current one (a renderer made before would draw nothing)."""
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ebd-gl-probe") as probe:
        return probe.submit(_probe_max_side).result()


def _probe_max_side() -> int:
    try:
        ctx = standalone_context()
    except NoOpenGL:
        return CpuRenderer.MAX_SIDE
    try:
        return max_side(ctx)
    finally:
        ctx.release()


def check_output_size(size: tuple[int, int], what: str) -> None:
    """Refuse a picture the headless renderer cannot draw (see :func:`check_render_size`)."""
    check_render_size(size, what, headless_max_side())


def available_memory() -> int | None:
    """Bytes of memory the machine can give now (Linux's MemAvailable, else the free
    physical pages), or None where it does not say."""
    try:
        with open("/proc/meminfo", encoding="ascii") as info:
            for line in info:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def memory_needed(image_size: tuple[int, int], output_size: tuple[int, int]) -> int:
    """The peak bytes a resize or deformation of a ``image_size`` image into an
    ``output_size`` picture takes (an upper estimate from measurements; limits.py)."""
    return int(MEMORY_BASE_BYTES + MEMORY_BYTES_PER_IMAGE_PIXEL * image_size[0] * image_size[1]
               + MEMORY_BYTES_PER_OUTPUT_PIXEL * output_size[0] * output_size[1])


def check_memory(job: str, image_size: tuple[int, int], output_size: tuple[int, int],
                 extra: int = 0, advice: str = "use a smaller image") -> None:
    """Refuse, before the image is decoded, a ``job`` that would need more memory than the
    machine has available (``extra`` bytes beyond a flat image's job)."""
    check_free(job, memory_needed(image_size, output_size) + extra, advice)


def check_free(job: str, need: int, advice: str) -> None:
    """Refuse a ``job`` of ``need`` bytes past the machine's available memory, in one line
    that ends with ``advice``."""
    free = available_memory()
    if free is not None and need > free:
        raise UserError(f"{job} needs about {need / 1e9:.1f} GB of memory and "
                        f"{free / 1e9:.1f} GB is available: free some, or {advice}")

"""SIGTERM and Ctrl+C for the command line: raised as interrupts, and remembered.

A signal's handler raises in whatever code runs at that moment. Where that is a
``__del__`` (a GL object collected mid-frame), Python drops the exception, and the
command would run on to its end. So the signal is remembered too, and
:func:`raise_if_signalled`, called after each frame, raises it again; the dropped one is
not printed. A second signal is only remembered: raised, it would break off the cleanup
of the first (temporary files left behind). Once a command's outputs are being put in
place (:mod:`ebd.io.interrupts`), a signal is only remembered too: the command ends, and
says that it came too late to stop it.
"""
from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator
from typing import NoReturn

from ebd.io import interrupts


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as an interrupt so that the same cleanup runs as for Ctrl+C."""


_received: list[int] = []  # the signals received while :func:`handled` is in force


def _interrupt(signum: int) -> NoReturn:
    raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt


def _handler(signum: int, frame) -> None:
    _received.append(signum)
    if len(_received) == 1 and not interrupts.holding():
        _interrupt(signum)


def raise_if_signalled() -> None:
    """Raise again a signal whose interrupt was dropped (raised in a ``__del__``)."""
    if _received and not interrupts.holding():
        _interrupt(_received[0])


@contextlib.contextmanager
def handled(hold_at_commit: bool = True) -> Iterator[None]:
    """SIGTERM raises :class:`Terminated`, and Ctrl+C KeyboardInterrupt, while in force;
    with ``hold_at_commit``, not once the outputs are being put in place (a command of
    many outputs, each whole on its own, a batch, stops between them)."""
    previous = {s: signal.signal(s, _handler) for s in (signal.SIGTERM, signal.SIGINT)}
    interrupts.arm(hold_at_commit)
    unraisable = sys.unraisablehook

    def dropped(info) -> None:  # an interrupt of ours, raised again after the frame
        if not (_received and isinstance(info.exc_value, KeyboardInterrupt)):
            unraisable(info)

    sys.unraisablehook = dropped
    try:
        yield
        if _received:  # held back, or dropped after the last frame: the outputs are whole
            sys.stderr.write("ebd: note: the signal came as the outputs were put in place, "
                             "too late to stop: they are complete\n")
    finally:
        interrupts.arm(False)
        sys.unraisablehook = unraisable
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        _received.clear()

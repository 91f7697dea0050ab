"""One frame solver process, started by :class:`ebd.jobs.frame_workers.FrameWorkers`
(:func:`main`): it reads a pickled solver from its standard input, then one frame's handle
targets (and angles, where keys turn pins) at a time, and writes each solve's result (or
the error it raised) to its standard output. It imports nothing but numpy and the solver,
so that it starts fast.
"""
from __future__ import annotations

import os
import pickle
import struct
import sys
from typing import BinaryIO

_LENGTH = struct.Struct("<Q")


def send(stream: BinaryIO, value: object) -> None:
    """Write ``value`` pickled, after its length."""
    send_pickled(stream, pickle.dumps(value, pickle.HIGHEST_PROTOCOL))


def send_pickled(stream: BinaryIO, data: bytes) -> None:
    """Write a value already pickled (``data``) as :func:`send` does."""
    stream.write(_LENGTH.pack(len(data)))
    stream.write(data)
    stream.flush()


def receive(stream: BinaryIO) -> object:
    """The next value :func:`send` wrote; EOFError where the stream ends first."""
    head = stream.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        raise EOFError
    size = _LENGTH.unpack(head)[0]
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)  # noqa: S301 - written by this process's parent alone


def serve(requests: BinaryIO, replies: BinaryIO) -> None:
    """Solve every request read from ``requests`` (targets, and the handles' angles or
    None) with the solver read first, replying ``("done", SolveResult)`` or
    ``("error", exception)``; return where ``requests`` end."""
    from ebd.solver.animation import solve_posed

    try:
        solver = receive(requests)
        while True:
            targets, angles = receive(requests)
            try:
                reply = ("done", solve_posed(solver, targets, angles))
            except Exception as exc:  # noqa: BLE001 - the parent raises it
                reply = ("error", exc)
            try:
                send(replies, reply)
            except (pickle.PicklingError, TypeError, AttributeError):  # an odd exception
                send(replies, ("error", RuntimeError(str(reply[1]))))
    except (EOFError, BrokenPipeError):  # the parent is done, or gone
        return


def main() -> None:
    """Serve on standard input and a private copy of standard output, which then points
    at standard error: a stray print (a library's warning) cannot corrupt the replies."""
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    serve(sys.stdin.buffer, replies)

"""The ``ebd`` command line: one module per command."""
from __future__ import annotations

import argparse
import contextlib
import functools
import signal
import sys
from collections.abc import Sequence
from typing import NoReturn

from ebd import __version__
from ebd.cli.animate import add_animate
from ebd.cli.batch import add_batch
from ebd.cli.compare import add_compare
from ebd.cli.deform import add_deform
from ebd.cli.resize import add_resize
from ebd.cli.signals import Terminated, handled
from ebd.errors import UserError, one_line


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


@functools.cache
def build_parser() -> argparse.ArgumentParser:
    """The ``ebd`` argument parser with its subcommands, built once per process (about
    14 ms): parsing leaves it as it was, so every run in the process shares it."""
    parser = _Parser(prog="ebd", description="Energy-based image deformation "
                     "(Karni, Freedman, Gotsman 2009): content-aware resizing and "
                     "image-sensitive shape deformation.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    add_resize(sub)
    add_deform(sub)
    add_animate(sub)
    add_compare(sub)
    add_batch(sub)
    return parser


def _reconfigure_streams() -> None:
    """Let standard output and error print any file name: the bytes of a name that is not
    UTF-8 (held as lone surrogates) are written as they are (``surrogateescape``), and any
    other character the stream cannot encode as a backslash escape."""
    for stream, errors in ((sys.stdout, "surrogateescape"), (sys.stderr, "backslashreplace")):
        with contextlib.suppress(AttributeError, ValueError):  # not a text file of its own
            stream.reconfigure(errors=errors)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; user errors print one line and return 2."""
    _reconfigure_streams()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with handled(hold_at_commit=not getattr(args, "writes_many", False)):
            code = args.run(args)
    except UserError as exc:
        print(f"ebd: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except MemoryError:
        print("ebd: error: out of memory (try a smaller size or a coarser mesh)", file=sys.stderr)
        return 2
    except (OSError, ValueError, UnicodeError) as exc:  # the last guard: readers say more
        print(f"ebd: error: {one_line(str(exc) or type(exc).__name__)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated)
        print(f"ebd: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
        return 128 + signal.SIGTERM if terminated else 130
    return code or 0

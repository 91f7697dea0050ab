"""A batch's results: one row per input, appended to a CSV or JSON Lines file."""
from __future__ import annotations

import contextlib
import csv
import io
import json
import os
from pathlib import Path

from ebd.errors import UserError, WriteError
from ebd.io.files import check_writable
from ebd.io.paths import check_name, existing_kind, shown
from ebd.jobs.batch.places import with_article

#: The columns of a results row, in order.
RESULT_FIELDS = ("input", "output", "status", "width", "height", "iterations", "foldovers",
                 "time_s", "error", "note")
#: A row's status: resized, already complete (a rerun), failed, or where the batch stopped.
STATUSES = ("ok", "skipped", "failed", "stopped")


def result_row(source: str, output: str, status: str, **values) -> dict:
    row = dict.fromkeys(RESULT_FIELDS, None)
    row.update(input=source, output=output, status=status, **values)
    return row


class ResultsFile:
    """A results file, CSV or JSON Lines (``.jsonl``, ``.ndjson``) by its suffix. Rows are
    appended and flushed one at a time, so a killed batch leaves the rows it finished;
    a rerun appends its own (an input's last row is its state). Rows are only appended
    to a results file: an existing file whose first row is not this one's is refused.
    A name that is not UTF-8 is written as its bytes (``surrogateescape``; JSON Lines
    escape it as ``\\udcXX``)."""

    SUFFIXES = (".csv", ".jsonl", ".ndjson")

    @classmethod
    def check(cls, path: str) -> None:
        """Refuse a results path of another type, one that cannot be written, one that is
        not a regular file, or an existing file that is not a batch's results."""
        if Path(path).suffix.lower() not in cls.SUFFIXES:
            raise UserError(f"cannot write results {shown(path)}: use a .csv or .jsonl file")
        kind = existing_kind(check_name(path, "--results"), "--results")
        if kind not in (None, "file"):
            raise UserError(f"cannot write results {shown(path)}: it is {with_article(kind)}; only "
                            "regular files are appended to")
        check_writable(path)
        if kind == "file" and not cls._results(path):
            raise UserError(f"cannot write results {shown(path)}: it exists and is not the "
                            f"results of a batch (its first row is not "
                            f"{','.join(RESULT_FIELDS)}); give another --results file")

    @staticmethod
    def _results(path: str) -> bool:
        """Whether the file at ``path`` is empty or starts with a results row."""
        try:
            with open(path, "rb") as f:
                first = f.readline(64 * 1024)
        except OSError as exc:
            raise UserError(f"cannot read results {shown(path)}: {exc.strerror or exc}") from None
        line = first.rstrip(b"\r\n")  # a whole first row, or one torn by a kill
        if Path(path).suffix.lower() == ".csv":
            header = ",".join(RESULT_FIELDS).encode()
            return line == header or header.startswith(line)
        start = b'{"input": '  # how json.dumps writes a row's first field
        return line.startswith(start) or start.startswith(line)

    def __init__(self, path: str):
        self.check(path)
        self.path, self.csv = path, Path(path).suffix.lower() == ".csv"
        try:
            self._file = open(path, "a+", encoding="utf-8", errors="surrogateescape",
                              newline="")
            self._file.seek(0, os.SEEK_END)
            if self._file.tell() > 0:
                self._file.seek(self._file.tell() - 1)
                torn = self._file.read(1) != "\n"  # the last row of a killed write
            else:
                torn = False
        except OSError as exc:
            raise UserError(f"cannot write results {shown(path)}: {exc.strerror or exc}"
                            ) from None
        if torn:
            self._append("\n")
        if self._file.tell() == 0 and self.csv:
            self._append(",".join(RESULT_FIELDS) + "\r\n")

    def write(self, row: dict) -> None:
        """Append one row."""
        values = {k: row.get(k) for k in RESULT_FIELDS}
        if self.csv:
            line = io.StringIO()
            csv.writer(line).writerow("" if v is None else v for v in values.values())
            self._append(line.getvalue())
        else:
            self._append(json.dumps(values, allow_nan=False) + "\n")

    def _append(self, text: str) -> None:
        try:
            self._file.write(text)
            self._file.flush()
        except OSError as exc:
            raise WriteError(f"cannot write results {self.path}: {exc.strerror or exc}",
                             exc.errno) from None

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc) -> None:
        with contextlib.suppress(OSError):
            self._file.close()

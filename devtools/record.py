"""Benchmarks write what they measured into ``docs/tuning.md`` (``--record``).

Each benchmark owns one block of that file, between ``<!-- NAME: begin -->`` and
``<!-- NAME: end -->``; a recorded run replaces its block with the table it printed, the
command that printed it and the date, and leaves the rest of the file (the hand-written
history of each choice) alone. The file is written whole to a temporary file and then renamed,
so an interrupted run cannot leave it half-written.
"""
from __future__ import annotations

import contextlib
import datetime
import io
import os
import sys
import tempfile
from pathlib import Path

from .paths import ROOT

TUNING = ROOT / "docs" / "tuning.md"


class _Tee(io.TextIOBase):
    """Writes to the real stdout and keeps a copy."""

    def __init__(self, out):
        self.out, self.copy = out, io.StringIO()

    def write(self, text):
        self.out.write(text)
        return self.copy.write(text)

    def flush(self):
        self.out.flush()


def run_main(main, name: str, command: str, path: Path = TUNING) -> int:
    """``main(argv)`` of a benchmark; with ``--record`` among the arguments, a run that
    returns 0 also writes what it printed into the block ``name`` of ``path``."""
    argv = sys.argv[1:]
    if "--record" not in argv:
        return main(argv)
    argv = [a for a in argv if a != "--record"]
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        rc = main(argv)
    if not rc:
        write_block(name, " ".join([command] + argv), tee.copy.getvalue(), path)
    return rc


def write_block(name: str, command: str, output: str, path: Path = TUNING) -> None:
    """Replace (or append) the block ``name`` of ``path`` with ``output`` as a code block."""
    begin, end = f"<!-- {name}: begin -->", f"<!-- {name}: end -->"
    today = datetime.date.today().isoformat()
    block = (f"{begin}\nLast recorded {today} with `{command} --record`:\n\n```\n"
             f"{output.rstrip()}\n```\n{end}")
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + f"\n\n### Current numbers: {name}\n\n{block}\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tuning.", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)

"""What every command shares: one-line errors with exit status 2, progress, atomic outputs."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ltcrender.errors import DeviceError, InputError

EXIT_BAD_INPUT = 2


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and examples kept as written."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        sys.exit(EXIT_BAD_INPUT)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def writable_file(text: str) -> Path:
    """An output file path whose folder exists and is writable (checked before any work)."""
    path = Path(text)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: is a directory, expected a file name")
    if folder.exists() and not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: {folder} is a file, not a folder")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: folder {folder} does not exist (create it first)")
    if not os.access(folder, os.W_OK):
        raise argparse.ArgumentTypeError(f"{path}: folder {folder} is not writable")
    try:  # os.access says yes to root everywhere (read-only mounts, /proc, /sys): try it
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{path}: folder {folder} is not writable ({exc.strerror})") from None
    return path


def run(prog: str, body: Callable[[], int | None]) -> int:
    """Run a command body; bad input becomes one line on stderr and exit status 2."""
    try:
        return body() or 0
    except (InputError, DeviceError) as exc:
        sys.stderr.write(f"{prog}: error: {exc}\n")
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file that cannot be read or written
        where = f"{exc.filename}: " if exc.filename else ""
        sys.stderr.write(f"{prog}: error: {where}{exc.strerror or exc}\n")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130


class Progress:
    """A one-line progress bar on stderr with rate and ETA (quiet when stderr is not a terminal
    and ``always`` is False: then it prints a line every ``every`` seconds)."""

    def __init__(self, label: str, total: int, unit: str = "it", every: float = 5.0) -> None:
        self.label, self.total, self.unit, self.every = label, total, unit, every
        self.start = self.last = time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.first: int | None = None  # work already done when the first update arrives (a resume)

    def update(self, done: int) -> None:
        now = time.perf_counter()
        if self.first is None:  # before the throttle: a resumed run's rate counts from its first step
            self.first = done - 1
        if not self.tty and now - self.last < self.every and done < self.total:
            return
        self.last = now
        elapsed = now - self.start
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        width = 30
        filled = int(width * done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        line = (f"{self.label} [{bar}] {done}/{self.total} {self.unit} "
                f"{rate:.2f} {self.unit}/s, {elapsed:.1f}s elapsed, ETA {eta:.1f}s")
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()

"""What every command shares: one-line errors with exit status 2, the argument types (numbers, sizes,
lists, output files), progress."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Generic, TypeVar

from svbrdf_base.errors import DeviceError, InputError

EXIT_BAD_INPUT = 2


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage dump) and examples kept as written."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        sys.exit(EXIT_BAD_INPUT)


# ----------------------------------------------------------------------------- argument types
# Every command's ``type=`` parsers. A refusal reads "expected WHAT, got 'TEXT'"; argparse puts
# "argument --name: " before it and Parser.error makes it one line with exit status 2.
N = TypeVar("N", int, float)


def _refusal(what: str, text: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(f"expected {what}, got {text!r}")


class Number(Generic[N]):
    """``kind(text)``, finite and accepted by ``accept``; ``what`` names what is expected."""

    def __init__(self, kind: Callable[[str], N], what: str, accept: Callable[[N], bool] = lambda v: True) -> None:
        self.kind, self.what, self.accept = kind, what, accept

    def __call__(self, text: str) -> N:
        try:
            value = self.kind(text)
        except ValueError:
            raise _refusal(self.what, text) from None
        if not (math.isfinite(value) and self.accept(value)):
            raise _refusal(self.what, text)
        return value


class Numbers:
    """Comma-separated finite floats (blank items, as after a trailing comma, skipped), ``count``
    of them if given, each accepted by ``accept``."""

    def __init__(self, what: str, count: int | None = None, accept: Callable[[float], bool] = lambda v: True) -> None:
        self.what, self.count, self.accept = what, count, accept

    def __call__(self, text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise _refusal(self.what, text) from None
        if (not values or (self.count is not None and len(values) != self.count)
                or not all(math.isfinite(v) and self.accept(v) for v in values)):
            raise _refusal(self.what, text)
        return values


class OrWord:
    """``word`` itself, or what ``parse`` makes of any other text."""

    def __init__(self, word: str, parse: Number | Numbers) -> None:
        self.word, self.parse, self.what = word, parse, f"{parse.what} or {word!r}"

    def __call__(self, text: str):
        if text == self.word:
            return text
        try:
            return self.parse(text)
        except argparse.ArgumentTypeError:
            raise _refusal(self.what, text) from None


def integer_in(low: int, high: int) -> Number[int]:
    """An integer from ``low`` to ``high``, both included."""
    return Number(int, f"an integer from {low} to {high}", lambda v: low <= v <= high)


def number_in(low: float, high: float) -> Number[float]:
    """A number from ``low`` to ``high``, both included."""
    return Number(float, f"a number from {low:g} to {high:g}", lambda v: low <= v <= high)


positive_int = Number(int, "a positive integer", lambda v: v > 0)
non_negative_int = Number(int, "an integer >= 0", lambda v: v >= 0)
positive_float = Number(float, "a positive number", lambda v: v > 0)
non_negative_float = Number(float, "a number >= 0", lambda v: v >= 0)
field_of_view = Number(float, "a field of view in degrees, above 0 and below 180", lambda v: 0 < v < 180)
non_negative_list = Numbers("comma-separated numbers >= 0", accept=lambda v: v >= 0)
pixel_box = Numbers("four numbers X0,Y0,X1,Y1 in pixels", count=4)

MAX_PIXELS = 32768  # per side of a screen: far beyond any display, so a typo is caught


def pixel_size(text: str) -> tuple[int, int]:
    """``WxH`` in pixels, e.g. ``2048x1536`` (``*`` or ``X`` also separate)."""
    try:
        w, h = (int(p) for p in text.lower().replace("*", "x").split("x"))
    except ValueError:
        raise _refusal("WIDTHxHEIGHT in pixels, e.g. 2048x1536", text) from None
    if not (1 <= w <= MAX_PIXELS and 1 <= h <= MAX_PIXELS):
        raise _refusal(f"pixel counts from 1 to {MAX_PIXELS}", text)
    return w, h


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

"""What a training run writes besides its checkpoints: ``config.toml``, ``log.csv`` (a row per
step), ``validation.csv`` (a row per validation) and the TensorBoard logs, all on rank 0.

A run killed at any moment leaves each file readable: ``config.toml`` and every rewrite of a CSV
(its header, a resume's truncation) go to a temporary file that replaces the old one
(``svbrdf_base.fileio.atomic_write``), and each row is appended as one whole line in one write,
flushed and fsynced before the step goes on. A resume drops the rows logged after the checkpoint
it starts from, and any incomplete last row, so that the files read as the uninterrupted run's.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import torch

from svbrdf_base.fileio import atomic_write

CSV_FIELDS = ("step", "loss", "pixel", "adversarial", "critic", "seconds")
VALIDATION_FIELDS = ("step", "normal", "diffuse", "roughness", "specular", "average")
# What the TensorBoard logs hold of a step's row (the loop's "train/..." scalars).
SCALARS = ("loss", "pixel", "adversarial", "critic", "render")


def csv_line(values: Iterable[object]) -> str:
    """One CSV row as csv.writer writes it, line ending included."""
    buffer = io.StringIO()
    csv.writer(buffer).writerow(values)
    return buffer.getvalue()


def append_line(path: Path, line: str) -> None:
    """Append ``line`` whole: one write, flushed and fsynced, so a kill leaves whole rows behind."""
    with open(path, "a", newline="") as f:
        f.write(line)
        f.flush()
        os.fsync(f.fileno())


def write_text(path: Path, text: str) -> None:
    """``path`` holds ``text``, or (after a kill) what it held before."""
    with atomic_write(path) as tmp, open(tmp, "w", newline="") as f:
        f.write(text)


def truncate_csv(path: Path, step: int) -> None:
    """Keep the header and the whole rows of steps up to ``step`` (a resumed run rewrites the rest)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return

    def kept(row: Sequence[str]) -> bool:  # a row cut short by a kill has fewer fields, or a cut number
        return len(row) == len(rows[0]) and row[0].isdigit() and int(row[0]) <= step

    write_text(path, "".join(csv_line(r) for r in [rows[0], *filter(kept, rows[1:])]))


class RunLog:
    """The run's logs in ``out``; made by rank 0 once the checkpoint, if any, has loaded.

    ``config.toml`` is written on creation; ``log.csv`` and ``validation.csv`` start with their
    header, or on ``resume`` keep their rows up to ``step`` (the checkpoint's); so does
    ``validation_exact.csv`` (``val_exact``) and ``validation_holdout.csv`` (``val_holdout``), made
    by their first rows.
    """

    def __init__(self, out: str | os.PathLike, config_toml: str, step: int = 0, resume: bool = False,
                 tensorboard: bool = True) -> None:
        self.out = Path(out)
        self.log_path, self.val_path = self.out / "log.csv", self.out / "validation.csv"
        self.val_exact_path = self.out / "validation_exact.csv"
        self.val_holdout_path = self.out / "validation_holdout.csv"
        write_text(self.out / "config.toml", config_toml)
        for path in (self.val_exact_path, self.val_holdout_path):
            if path.exists():
                if resume:
                    truncate_csv(path, step)
                else:
                    path.unlink()
        for path, fields in ((self.log_path, CSV_FIELDS), (self.val_path, VALIDATION_FIELDS)):
            if resume:
                truncate_csv(path, step)
            if not path.exists() or not resume:
                write_text(path, csv_line(fields))
        self.writer = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # pragma: no cover - tensorboard is a dependency
                return
            self.writer = SummaryWriter(str(self.out / "tensorboard"), purge_step=step or None)

    def step(self, row: Mapping[str, float]) -> None:
        """A step's row of log.csv (``seconds`` to the millisecond)."""
        append_line(self.log_path, csv_line(row[k] if k != "seconds" else f"{row[k]:.3f}" for k in CSV_FIELDS))

    def scalars(self, step: int, row: Mapping[str, float], lr: float, seconds_per_step: Mapping[str, float]) -> None:
        """TensorBoard: the row's losses, the network's learning rate and the time split per step."""
        if self.writer is None:
            return
        for k in SCALARS:
            self.writer.add_scalar(f"train/{k}", row[k], step)
        self.writer.add_scalar("train/lr", lr, step)
        for k, v in seconds_per_step.items():
            self.writer.add_scalar(f"time/{k}", v, step)

    def validation(self, step: int, rmse: Mapping[str, float]) -> None:
        """A row of validation.csv (five decimals) and its TensorBoard scalars."""
        self._validation_row(self.val_path, "validation", step, rmse)

    def validation_exact(self, step: int, rmse: Mapping[str, float]) -> None:
        """A row of validation_exact.csv (the validation materials' exact renders as inputs)."""
        self._validation_row(self.val_exact_path, "validation_exact", step, rmse)

    def validation_holdout(self, step: int, rmse: Mapping[str, float]) -> None:
        """A row of validation_holdout.csv (a held-apart exact pool's materials, ``val_holdout``)."""
        self._validation_row(self.val_holdout_path, "validation_holdout", step, rmse)

    def _validation_row(self, path: Path, tag: str, step: int, rmse: Mapping[str, float]) -> None:
        if not path.exists():  # the optional files start with their first row
            write_text(path, csv_line(VALIDATION_FIELDS))
        append_line(path, csv_line([step] + [f"{rmse[k]:.5f}" for k in VALIDATION_FIELDS[1:]]))
        if self.writer is not None:
            for k, v in rmse.items():
                self.writer.add_scalar(f"{tag}/rmse_{k}", v, step)

    def images(self, step: int, pattern: torch.Tensor, validation_input: torch.Tensor | None) -> None:
        """TensorBoard: the pattern and the first validation input, sRGB-encoded."""
        if self.writer is None:
            return
        from .encoding import linear_to_srgb

        self.writer.add_image("pattern", linear_to_srgb(pattern), step)
        if validation_input is not None:
            self.writer.add_image("validation_input", linear_to_srgb(validation_input), step)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


__all__ = ["CSV_FIELDS", "VALIDATION_FIELDS", "RunLog", "append_line", "csv_line", "truncate_csv", "write_text"]

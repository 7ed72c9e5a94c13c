"""Atomic file writes (CONVENTIONS section 6), shared by every writer of the project.

:func:`atomic_write` yields a temporary name next to the target; the block writes the file there
and it is renamed over the target only once complete. An interrupted or failed write leaves the
target as it was and no temporary file behind.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import InputError


def _temp_path(path: str) -> str:
    folder, name = os.path.split(path)
    stem, ext = os.path.splitext(name)
    # Keep the extension last: OpenImageIO and cv2 pick the format from it.
    return os.path.join(folder, f"{stem}.tmp-{os.getpid()}-{secrets.token_hex(3)}{ext}")


def _remove_quietly(path: str) -> None:
    with contextlib.suppress(FileNotFoundError, IsADirectoryError, PermissionError):
        os.remove(path)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, fsync: bool = True) -> Iterator[str]:
    """Yield a temporary path next to ``path``; rename it to ``path`` if the block succeeds.

    The temporary name is ``<stem>.tmp-<pid>-<random><ext>`` in the same folder (so
    the final :func:`os.replace` is atomic and format-by-extension writers still
    work). The block must create the file at the yielded path. If the block
    raises (anything, KeyboardInterrupt included) or the rename fails, the
    temporary file is removed, the exception propagates and ``path`` is untouched.
    With ``fsync`` the data is flushed to disk before the rename.

    Example::

        with atomic_write("model.pt") as tmp:
            torch.save(state, tmp)
    """
    target = os.fspath(path)
    tmp = _temp_path(target)
    try:
        yield tmp
        if not os.path.isfile(tmp):
            raise FileNotFoundError(f"{target}: the writer did not create the temporary file {tmp}")
        if fsync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        _remove_quietly(tmp)
        raise


def check_output_folder(out: str | os.PathLike) -> Path:
    """``out`` as a Path once it is known that it is, or can be made, a writable folder, without
    creating it (so a command that fails later leaves nothing behind); InputError naming the
    folder that is in the way or could not be created otherwise."""
    out = Path(out)
    missing = None  # the outermost folder that does not exist yet
    existing = out
    while not existing.exists() and not existing.is_symlink() and existing != existing.parent:
        missing, existing = existing, existing.parent
    if not existing.is_dir():
        if missing is None:
            raise InputError(f"{out}: exists and is not a folder")
        raise InputError(f"{out}: cannot create the output folder: {existing} is a file, not a folder")
    try:  # os.access says yes to root everywhere (read-only mounts, /proc, /sys): try it
        os.rmdir(tempfile.mkdtemp(prefix=".write-test-", dir=existing))
    except OSError as exc:
        if missing is None:
            raise InputError(f"{out}: output folder is not writable ({exc.strerror})") from None
        raise InputError(f"{out}: cannot create the output folder {missing} ({exc.strerror})") from None
    return out


def output_folder(out: str | os.PathLike) -> Path:
    """``out``, created with its parents if needed; InputError naming the folder that is in the way,
    could not be created or is not writable."""
    out = check_output_folder(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # the folder changed since the check
        raise InputError(f"{out}: cannot create the output folder {exc.filename or out} ({exc.strerror})") from None
    return out

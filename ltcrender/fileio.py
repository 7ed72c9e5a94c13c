"""Atomic file writes (CONVENTIONS section 6), shared by every writer of the project.

:func:`atomic_write` yields a temporary name next to the target; the block writes the file there
and it is renamed over the target only once complete. An interrupted or failed write leaves the
target as it was and no temporary file behind.
"""

from __future__ import annotations

import contextlib
import os
import secrets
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


def output_folder(out: str | os.PathLike) -> Path:
    """``out``, created if needed; InputError if it cannot be created or written."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    if not os.access(out, os.W_OK):
        raise InputError(f"{out}: output folder is not writable")
    return out

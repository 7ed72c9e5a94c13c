"""Writing one section of BENCHMARKS.md, shared by the benchmark scripts."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


def write_section(path: Path, name: str, body: str) -> None:
    """Replace (or append) the ``<!-- name:begin -->`` ... ``<!-- name:end -->`` section of
    ``path``, keeping everything else; read-modify-write right before an atomic replace, under a
    lock (a file in the temporary folder) shared with the other benchmark scripts."""
    import fcntl

    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    block = f"{begin}\n{body.rstrip()}\n{end}"
    path = Path(path)
    # The lock file lives outside the repository (no stray file in the work tree).
    digest = hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:12]
    lock = Path(tempfile.gettempdir()) / f"benchmarks-md-{digest}.lock"
    with open(lock, "a") as lf:
        fcntl.flock(lf, fcntl.LOCK_EX)
        text = path.read_text() if path.exists() else "# Benchmarks\n"
        i, j = text.find(begin), text.find(end)
        if i >= 0 and j > i:
            text = text[:i] + block + text[j + len(end):]
        else:
            text = text.rstrip("\n") + "\n\n" + block + "\n"
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, path)

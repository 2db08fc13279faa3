"""Result files written whole or not at all: a run or a bench killed while writing one leaves the
file as it was before (or absent), never half of it.

Each is written to a temporary file beside it, then renamed over it (`os.replace` is atomic on
one file system). The temporary name keeps the file's suffix, so writers that choose their format
by it (matplotlib, imageio's ffmpeg) write the right thing.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A temporary path to write `path`'s new content to; it becomes `path` when the block ends
    without an error, and is removed when it raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> Path:
    with replacing(path) as tmp, open(tmp, "w") as f:  # closed before it is renamed
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    return Path(path)

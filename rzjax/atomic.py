"""The one atomic file writer: every file rzjax writes goes through a temp file and a rename.

A reader never sees a half-written file, a failed write leaves the old file as it was, and a
symbolic link planted under the target name is replaced by the new file (``os.replace`` swaps the
name), never followed: nothing outside the folder is written through it. New files get the
permissions of a plain ``open`` under the process umask (0644 with the usual 022), not the 0600 of
a temp file.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

__all__ = ["atomic_path", "csv_writer", "write_bytes", "write_json", "write_rows", "write_text"]


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Yield a temp path beside ``path`` (same suffix) to write to; rename it onto ``path``.

    For writers that want a file name (``Figure.savefig``, ``cv2.VideoWriter``, ``np.savez``):
    the suffix is kept so they pick the right format. On an exception the temp file is removed
    and ``path`` is untouched.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    base = os.path.basename(path)
    suffix = os.path.splitext(base)[1]
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{base}.", suffix=f".tmp{suffix}")
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, _umask_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)


@contextlib.contextmanager
def csv_writer(path: str | os.PathLike) -> Iterator[Any]:
    """A ``csv.writer`` whose rows reach ``path`` atomically when the block ends (an exception
    in the block writes nothing)."""
    buf = io.StringIO()
    yield csv.writer(buf)
    write_text(path, buf.getvalue())


def write_rows(path: str | os.PathLike, rows: Iterable[Mapping[str, Any]],
               fieldnames: Sequence[str], *, restval: Any = "") -> None:
    """Write dict ``rows`` as a CSV with a header of ``fieldnames`` (a missing key: ``restval``;
    an unknown one: ValueError, as ``csv.DictWriter``) to ``path`` atomically."""
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(fieldnames), restval=restval)
    w.writeheader()
    w.writerows(rows)
    write_text(path, buf.getvalue())


def write_json(path: str | os.PathLike, obj: Any, indent: int | None = 2) -> None:
    """Write ``obj`` as JSON to ``path`` atomically (serialised first: a failure writes nothing)."""
    write_text(path, json.dumps(obj, indent=indent, default=str) + "\n")

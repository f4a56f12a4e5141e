"""Writing output files atomically, with the permissions any other output gets.

`tempfile.mkstemp` creates its file with mode 0600 (private), and a rename keeps that mode, so
files written through it came out unreadable to the group and others while every other output
is 0666 less the umask (0644 under the usual 022). `atomic_write` creates its temporary file
with a plain exclusive open, which applies the umask like any other write. A process killed
mid-write leaves that temporary file; `remove_leftovers` removes them.
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import secrets
from typing import BinaryIO, Iterator


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike) -> Iterator[BinaryIO]:
    """A binary file object whose contents replace `path` when the block completes; if the block
    raises, `path` is left as it was and the temporary file (a hidden sibling) is removed."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
    try:
        with open(tmp, "xb") as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def remove_leftovers(path: str | os.PathLike) -> None:
    """Remove the temporary files that `atomic_write(path)` left in processes killed mid-write
    (only the process that owns `path` may: another's write may be under way)."""
    path = pathlib.Path(path)
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        tmp.unlink(missing_ok=True)

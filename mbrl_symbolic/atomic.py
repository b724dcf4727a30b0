"""Files that readers, and other processes writing the same name, see whole or not at all."""
import contextlib
import os
import pathlib
import uuid
from typing import Iterator


@contextlib.contextmanager
def replacing(path: pathlib.Path) -> Iterator[pathlib.Path]:
    """A temporary path next to ``path``, of this call alone, to write the new file at.

    On a clean exit the file written there replaces ``path`` in one step (``os.replace``), so a
    reader sees the previous file or the new one; on an exception it is removed. The name is
    random rather than ``tempfile``'s, which creates the file with mode 0600: the new file gets
    the mode its writer gives it under the umask, as a plain ``open`` would. It is hidden (a
    leading dot) and ends in ``.tmp``, so no pattern over the folder's files matches it.
    """
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(path: pathlib.Path, text: str) -> None:
    """Writes ``text`` (UTF-8) to ``path`` through :func:`replacing`: an interrupt leaves the
    previous complete file, and concurrent writers leave one of their texts, never a mix."""
    with replacing(path) as tmp:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)

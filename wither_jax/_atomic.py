"""One way to write a file: all at once, so that a reader (or a crash) sees the old file or the new one, never half.

The content goes to a temporary file in the target's own folder (same filesystem: the rename is
atomic), is flushed to disk (``fsync``), gets the permissions a plain ``open`` would give
(``0o666`` less the umask: the file is created with that mode and the kernel applies the umask),
and is renamed over the target; the folder is then synced so that the rename lasts too. On any
error the temporary file is removed and the target is left as it was.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path


def _temporary_beside(path: Path) -> Path:
    """A new, empty file beside ``path`` whose name ends with ``path``'s suffix (writers that pick
    their format by it, or append it, see the right one); mode ``0o666`` less the umask."""
    while True:
        tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:  # pragma: no cover - 32 random bits taken
            continue


def _sync(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    except OSError:
        if not directory:  # some filesystems cannot sync a folder; a file must be synced
            raise
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike, content: bytes | str | Callable[[Path], object]) -> Path:
    """Write ``path`` atomically (module docstring).

    Arguments:
        path: the file to write (its folder must exist).
        content: the bytes, or text (written as UTF-8, its newlines as given), or a callable
            ``write(tmp)`` that writes the whole file at the temporary path ``tmp`` (e.g.
            ``lambda p: np.savez(p, **arrays)``, ``lambda p: image.save(p, format="PNG")``).

    Returns:
        ``path``, as a `Path`.
    """
    path = Path(path)
    tmp = _temporary_beside(path)
    try:
        if callable(content):
            content(tmp)
        else:
            with open(tmp, "wb") as f:
                f.write(content.encode("utf-8") if isinstance(content, str) else bytes(content))
        _sync(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _sync(path.parent, directory=True)
    return path

"""Atomic file writes: an interrupted run never leaves a half-written file under the final name."""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["OutputPathError", "atomic_path", "atomic_write_text", "atomic_write_with",
           "check_output_dir", "check_output_file"]


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names the option and the path."""


def _first_existing_parent(path: Path) -> Path:
    parent = path.parent if str(path.parent) else Path(".")
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def _probe_writable(directory: Path, option: str, given: str) -> None:
    """Create and remove a scratch file in ``directory``: the only reliable writability test."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", dir=directory)
    except OSError as exc:
        raise OutputPathError(
            f"{option}: cannot write to {given!r} ({exc.strerror or exc} in {str(directory)!r})"
        ) from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path: str | os.PathLike[str], option: str = "--out",
                      suffixes: tuple[str, ...] | None = None) -> Path:
    """Validate an output file path before a long run starts, naming ``option`` on error.

    An empty path, an existing directory, an unsupported suffix, a parent that is a file, or a
    directory that cannot be written is a one-line :class:`OutputPathError`. Missing parent
    directories are fine (they are created when the file is written), if their nearest
    existing ancestor is writable.
    """
    given = os.fspath(path)
    if not given.strip():
        raise OutputPathError(f"{option}: expected a file path; got an empty string")
    p = Path(given)
    if p.is_dir():
        raise OutputPathError(f"{option}: {given!r} is a directory; give a file name")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise OutputPathError(f"{option}: unsupported file type {p.suffix or '(none)'!r} in "
                              f"{given!r}; valid: {', '.join(suffixes)}")
    parent = _first_existing_parent(p)
    if not parent.is_dir():
        raise OutputPathError(f"{option}: {str(parent)!r} in {given!r} is not a directory")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{option}: {given!r} exists and is not writable")
    _probe_writable(parent, option, given)
    return p


def check_output_dir(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """Validate an output directory (created if missing) before a long run starts."""
    given = os.fspath(path)
    if not given.strip():
        raise OutputPathError(f"{option}: expected a directory path; got an empty string")
    p = Path(given)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{option}: {given!r} exists and is not a directory")
    parent = p if p.is_dir() else _first_existing_parent(p)
    if not parent.is_dir():
        raise OutputPathError(f"{option}: {str(parent)!r} in {given!r} is not a directory")
    _probe_writable(parent, option, given)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{option}: cannot create {given!r} ({exc.strerror or exc})") \
            from None
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    The temporary file lives in the same directory (``os.replace`` is atomic only within one file
    system) and is removed if the body raises, so the final name only ever holds a complete file.
    """
    final = Path(path)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".part", dir=final.parent)
    except OSError as exc:
        # name the file the caller asked for, not an internal temporary name
        raise OSError(exc.errno or errno.EIO, exc.strerror or str(exc), str(final)) from None
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; the final file gets normal rights
    try:
        yield tmp_path
        try:
            os.replace(tmp_path, final)
        except OSError as exc:
            raise OSError(exc.errno or errno.EIO, exc.strerror or str(exc), str(final)) from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def atomic_write_with(path: str | os.PathLike[str], writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp_path)`` and move the result to ``path`` atomically."""
    with atomic_path(path) as tmp:
        writer(tmp)

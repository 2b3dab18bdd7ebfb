"""Safe paths and atomic writes: the one helper every t2biped writer uses.

Every file t2biped writes (run records, replay pages, tables, figures,
URDFs, presets) goes through :func:`atomic_write` (or, for a set of files
replaced as a unit, :func:`stage` and :func:`commit`):

* the target is checked first (:func:`check_output_path`): an empty path, a
  missing parent folder, a directory, and any existing file that is not a
  regular file (``/dev/null`` and other device nodes, FIFOs, sockets) are
  refused with a :class:`~t2biped.errors.PathError` naming the path. A
  temp-then-rename write would otherwise *replace* a device node or a FIFO
  with a regular file;
* the data goes to a short-named temporary file in the target's folder
  (``.t2b-XXXXXXXX.tmp``, so a valid 255-character file name still has room
  for it), is ``fsync``\\ ed, given the mode the umask allows, and renamed
  onto the target;
* if anything fails -- including ``KeyboardInterrupt`` -- no temporary file
  is left and the target is untouched; an ``OSError`` is re-raised naming the
  *target* (``exc.filename``), never the temporary file.

Inputs are checked by :func:`check_input_file` before they are opened: a
FIFO given as an input would block ``open()`` forever.
"""

from __future__ import annotations

import os
import stat
import tempfile
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Callable, Iterable, Union

from ..errors import PathError

__all__ = ["check_output_path", "check_output_dir", "check_input_file", "atomic_write",
           "stage", "commit", "discard", "Staged", "file_kind", "TEMP_PREFIX", "TEMP_SUFFIX"]

#: Name of every temporary file: ``.t2b-`` + 8 random characters + ``.tmp``
#: (17 characters, whatever the target's name).
TEMP_PREFIX = ".t2b-"
TEMP_SUFFIX = ".tmp"

#: What to write: bytes, text (UTF-8), or a function that writes to a binary file.
Data = Union[bytes, bytearray, memoryview, str, Callable[[IO[bytes]], None]]
PathLike = Union[str, "os.PathLike[str]"]


def file_kind(mode: int) -> str:
    """'a directory', 'a FIFO', 'a character device', ... for an ``st_mode``."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISREG, "a regular file")):
        if test(mode):
            return name
    return "not a regular file"  # pragma: no cover - doors, whiteouts, ...


def _as_path(path: PathLike, what: str, error: type[Exception]) -> Path:
    try:
        text = os.fspath(path)
    except TypeError:
        raise error(f"{what} must be a path, got {type(path).__name__} {path!r:.60}") from None
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text.strip():
        raise error(f"{what} is empty: give a file name")
    if "\0" in text:
        raise error(f"{what} {text!r} contains a NUL character")
    return Path(text)


def check_output_path(path: PathLike, what: str = "output file",
                      error: type[Exception] = PathError) -> Path:
    """``path`` as a :class:`Path` a file may be (re)written at, or ``error``.

    Refused: an empty path or one with no file name (``""``, ``"."``,
    ``"/"``), a parent that is not an existing folder, a directory, and an
    existing file that is not a regular file (device, FIFO, socket) --
    symlinks are followed, so a link to ``/dev/null`` is refused too.
    """
    target = _as_path(path, what, error)
    if target.name in ("", ".", ".."):
        raise error(f"{what} {str(target)!r} has no file name")
    parent = target.parent
    try:
        parent_mode = os.stat(parent).st_mode
    except FileNotFoundError:
        raise error(f"cannot write {what} {target}: directory {parent} does not exist") from None
    except OSError as exc:
        raise error(f"cannot write {what} {target}: {parent}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(parent_mode):
        raise error(f"cannot write {what} {target}: {parent} is {file_kind(parent_mode)}, "
                    "not a directory")
    _check_replaceable(target, what, error)
    return target


def _check_replaceable(target: Path, what: str, error: type[Exception]) -> None:
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return  # a new file (or a dangling symlink, which the rename replaces)
    except OSError as exc:
        raise error(f"cannot write {what} {target}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise error(f"cannot write {what} {target}: it is a directory")
    if not stat.S_ISREG(mode):
        raise error(f"refusing to write {what} {target}: it exists and is {file_kind(mode)}, "
                    "not a regular file (it would be replaced by one)")


def check_output_dir(path: PathLike, what: str = "output folder",
                     error: type[Exception] = PathError) -> Path:
    """``path`` as a folder to write into (it may not exist yet), or ``error``:
    refuses an empty path and an existing path that is not a directory."""
    target = _as_path(path, what, error)
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise error(f"{what} {target}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(mode):
        raise error(f"{what} {target} exists and is {file_kind(mode)}, not a directory")
    return target


def check_input_file(path: PathLike, what: str = "input file",
                     error: type[Exception] = PathError) -> Path:
    """``path`` as an existing regular file to read, or ``error``.

    Stats before anything opens the file: opening a FIFO for reading blocks
    until a writer appears, i.e. forever.
    """
    p = _as_path(path, what, error)
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        raise error(f"{what} {p} does not exist") from None
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(mode):
        raise error(f"{what} {p} is a directory, not a file")
    if not stat.S_ISREG(mode):
        raise error(f"{what} {p} is {file_kind(mode)}, not a regular file")
    return p


def _umask() -> int:
    """The process umask, read without changing it where the OS allows
    (/proc avoids the set-and-restore race of os.umask between threads)."""
    with suppress(OSError, ValueError):
        with open("/proc/self/status", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _naming(exc: OSError, target: Path) -> OSError:
    """The same error, naming ``target`` instead of a temporary file."""
    new = OSError(exc.errno, exc.strerror or str(exc), os.fspath(target))
    new.__cause__ = exc
    return new


@dataclass
class Staged:
    """A file written to its temporary name, waiting for :func:`commit`."""

    target: Path
    tmp: str
    what: str = "output file"
    error: type[Exception] = PathError


def stage(path: PathLike, data: Data, *, what: str = "output file",
          error: type[Exception] = PathError) -> Staged:
    """Check ``path`` and write ``data`` to a temporary file next to it.

    Nothing is renamed yet: pass the result to :func:`commit` (or
    :func:`discard`). On failure the temporary file is removed and an
    ``OSError`` names ``path``.
    """
    target = check_output_path(path, what, error)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=TEMP_PREFIX, suffix=TEMP_SUFFIX)
    except OSError as exc:
        raise _naming(exc, target) from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data.encode("utf-8") if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
    except BaseException as exc:
        with suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _naming(exc, target) from exc
        raise
    return Staged(target, tmp, what, error)


def discard(staged: Iterable[Staged]) -> None:
    """Remove the temporary files of ``staged`` (targets untouched)."""
    for item in staged:
        with suppress(OSError):
            os.unlink(item.tmp)


def commit(staged: Iterable[Staged]) -> list[Path]:
    """Rename every staged file onto its target; return the targets.

    Each target is checked again just before its rename (nothing may have
    become a FIFO meanwhile). If a check or a rename fails, the temporary
    files not yet renamed are removed and the error names the target.
    """
    items = list(staged)
    done: list[Path] = []
    for i, item in enumerate(items):
        try:
            _check_replaceable(item.target, item.what, item.error)
            os.replace(item.tmp, item.target)
        except BaseException as exc:
            discard(items[i:])
            if isinstance(exc, OSError):
                raise _naming(exc, item.target) from exc
            raise
        done.append(item.target)
    # Persist the renames themselves (POSIX); not possible, nor needed, everywhere.
    for directory in dict.fromkeys(p.parent for p in done):
        with suppress(OSError, AttributeError):
            fd = os.open(directory, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    return done


def atomic_write(path: PathLike, data: Data, *, what: str = "output file",
                 error: type[Exception] = PathError) -> Path:
    """Write ``data`` (bytes, str as UTF-8, or ``callable(binary_file)``) to
    ``path`` atomically; return the path. See the module docstring."""
    return commit([stage(path, data, what=what, error=error)])[0]

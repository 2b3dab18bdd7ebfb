"""Run files of the biped walking loop: records (:mod:`t2biped.records.record`) on disk.

A *run record* (:class:`RunRecord`) holds every signal of every sample of one
closed-loop run -- true, measured, estimated a priori and a posteriori,
references, torques, true and believed ZMP, margins -- together with the
full configuration and the seed that produced it. Plots, tables and the
Meshcat replay read records; they never re-simulate.

File format (``SCHEMA_VERSION`` 2)
----------------------------------
One ``.npz`` archive (a zip of ``.npy`` members, deflate-compressed) with

* one member per array, under the array's name, and
* one member ``__header__``: the UTF-8 bytes of a JSON object, stored as a
  1-D ``uint8`` array so that nothing in the file needs pickle (files are
  always read with ``allow_pickle=False``; a run file from a stranger cannot
  execute code). Its keys:

  ``format``          ``"t2biped-run"``
  ``schema_version``  ``2`` (version 1 files, one step and no
                      ``step_index`` / ``stance_ankle_x``, are migrated on
                      load: every sample in step 0, stance ankle at x = 0)
  ``config``          the run's configuration (a JSON object)
  ``seed``            the run's seed (a non-negative integer)
  ``meta``            free JSON (heel/toe x, summary metrics, versions, ...)
  ``arrays``          ``[{"name", "shape", "dtype"}, ...]``, one per member
  ``writer``          versions of t2biped, numpy and Python that wrote it
                      (informative only; not returned by :func:`load_run`)

The header's ``arrays`` list lets :func:`load_run` tell a complete file from
one that lost or damaged members, and lets :func:`read_header` describe a
file without decompressing its arrays.

Writes are atomic: :func:`save_run` writes a temporary file in the target's
directory, ``fsync``\\ s it and renames it onto the target, so a crash or an
exception mid-save leaves either the old file or the new one, never half of
one. :func:`load_run` turns every way a file can be wrong (missing,
truncated, corrupt, not ours, another schema version, missing or
inconsistent arrays, invalid values) into a :class:`RunFileError` whose
message names the file and the problem.

Hostile files: before any array is allocated, the ``.npy`` header of every
member is read (small, at most numpy's 10,000 bytes) and its declared shape
checked against the record schema's limits: rows at most
:data:`MAX_SAMPLES`, at most :data:`MAX_ROW_ELEMENTS` values per row, the ``__header__`` member at most :data:`MAX_HEADER_BYTES`,
and all members together at most :data:`MAX_RECORD_BYTES`; so a header
claiming shape (10**12, 12) is refused, not allocated. The JSON header is
refused if nested deeper than :data:`MAX_HEADER_DEPTH`
(:func:`t2biped.parselimits.nesting_depth`, before parsing).
"""

from __future__ import annotations

import json
import math
import os
import platform
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from .. import __version__
from .safe_files import atomic_write, check_input_file, check_output_path
from ..parselimits import nesting_depth
from .record import (N_JOINTS, N_STATE, REQUIRED_ARRAYS, STEP_ARRAYS, RunFileError, RunRecord,  # noqa: F401
                     RunRecordError, record_differences, records_equal)

__all__ = [
    "SCHEMA_VERSION", "FORMAT", "HEADER_KEY", "REQUIRED_ARRAYS", "N_STATE", "N_JOINTS",
    "RunRecordError", "RunFileError", "RunRecord",
    "save_run", "check_run_path", "load_run", "read_header", "records_equal", "record_differences",
]

#: Version of the file layout this module writes and reads. Bump it when the
#: meaning or layout of a file changes, so old readers refuse new files
#: loudly instead of misreading them.
SCHEMA_VERSION = 2
#: Older schema versions :func:`load_run` migrates (see :func:`_migrate`).
MIGRATABLE_VERSIONS = (1,)
#: Value of the header's ``format`` key: tells a run file from any other .npz.
FORMAT = "t2biped-run"
#: Name of the archive member holding the JSON header.
HEADER_KEY = "__header__"
#: Most samples (rows) a run file may declare: 10**6 samples are 25,000 s
#: of the loop at the paper's 25 ms (the CLI caps --steps well below).
MAX_SAMPLES = 1_000_000
#: Most elements per row of an array outside the schema (e.g. flc_inputs).
MAX_ROW_ELEMENTS = 4096
#: Most bytes of the JSON header member.
MAX_HEADER_BYTES = 16 * 1024 * 1024
#: Deepest nesting of the JSON header (ours is 4 deep).
MAX_HEADER_DEPTH = 64
#: Most bytes all arrays of one run file may declare together.
MAX_RECORD_BYTES = 2 * 1024**3

_ZIP_MAGIC = b"PK\x03\x04"
# Exceptions numpy and zipfile raise on damaged archives (truncated members,
# bad CRC, bad deflate stream, bad .npy headers, members listed but absent).
_READ_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, ValueError, OSError, KeyError)


def _npz_path(path: str | os.PathLike[str]) -> Path:
    """The file actually written: ``path`` with ``.npz`` appended unless it
    already ends in ``.npz``. numpy does the same silently; doing it here
    lets :func:`save_run` return the real name and :func:`load_run` accept
    the name the user typed."""
    p = Path(os.fspath(path))
    return p if p.suffix == ".npz" else p.with_name(p.name + ".npz")


def _header(record: RunRecord) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "config": record.config,
        "seed": record.seed,
        "meta": record.meta,
        "arrays": [{"name": name, "shape": list(arr.shape), "dtype": arr.dtype.str}
                   for name, arr in record.arrays.items()],
        "writer": {"t2biped": __version__, "numpy": np.__version__,
                   "python": platform.python_version()},
    }


def _write_npz(fileobj: IO[bytes], members: Mapping[str, np.ndarray]) -> None:
    """Write ``members`` to ``fileobj`` as a compressed .npz archive.

    Written member by member with ``numpy.lib.format.write_array`` -- which
    is what ``np.savez_compressed`` does -- rather than by calling it, because
    its keyword interface would collide with arrays named ``file`` or
    ``allow_pickle``, and because it would pickle object arrays instead of
    refusing them. The result is an ordinary .npz that ``np.load`` reads.
    """
    with zipfile.ZipFile(fileobj, mode="w", compression=zipfile.ZIP_DEFLATED,
                         allowZip64=True) as archive:
        for name, arr in members.items():
            with archive.open(name + ".npy", mode="w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(arr), allow_pickle=False)


def save_run(record: RunRecord, path: str | os.PathLike[str]) -> Path:
    """Write ``record`` to ``path`` atomically and return the path written.

    ``.npz`` is appended when ``path`` does not already end in it (``run1``
    -> ``run1.npz``); the returned :class:`~pathlib.Path` is the file that
    now exists. The parent directory must exist.

    Atomic (:func:`t2biped.records.safe_files.atomic_write`): the archive is written to
    a short-named temporary file in the same directory (same file system, so
    the rename cannot degrade to a copy), flushed and ``fsync``\\ ed, then
    ``os.replace``\\ d onto the target. If anything fails -- including
    ``KeyboardInterrupt`` -- the temporary file is removed, an existing file
    at ``path`` is left untouched, and an ``OSError`` names ``path``.

    Refused with :class:`RunFileError` before anything is written: an empty
    path, a missing directory, a directory, and an existing target that is
    not a regular file (``/dev/null``, a FIFO, a socket: the rename would
    replace it with a regular file).
    """
    if not isinstance(record, RunRecord):
        raise TypeError(f"save_run expects a RunRecord, got {type(record).__name__}")
    target = check_run_path(path)
    header = json.dumps(_header(record), allow_nan=False, separators=(",", ":"))
    # Header first, so read_header decompresses only the first member.
    members: dict[str, np.ndarray] = {HEADER_KEY: np.frombuffer(header.encode("utf-8"), np.uint8)}
    members.update(record.arrays)
    return atomic_write(target, lambda fh: _write_npz(fh, members), what="run file",
                        error=RunFileError)


def check_run_path(path: str | os.PathLike[str]) -> Path:
    """The file :func:`save_run` would write for ``path`` (``.npz`` appended),
    checked as :func:`t2biped.records.safe_files.check_output_path` does; raises
    :class:`RunFileError`. Lets a caller refuse a bad path before a long
    simulation rather than after it."""
    raw = check_output_path(path, "run file", RunFileError)
    return check_output_path(_npz_path(raw), "run file", RunFileError)


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------

def _resolve_existing(path: str | os.PathLike[str]) -> Path:
    """The file to read: ``path`` itself, or ``path.npz`` when ``path`` has
    no .npz suffix and only the suffixed name exists (what save_run wrote)."""
    if not os.fspath(path).strip():
        raise RunFileError("run file path is empty: give a file name")
    p = Path(os.fspath(path))
    if not os.path.lexists(p) and p.name not in ("", ".", ".."):
        alt = _npz_path(p)
        if alt != p and os.path.lexists(alt):
            p = alt
    # stat before open: a FIFO (or a device) would block open() or never end.
    return check_input_file(p, "run file", RunFileError)


def _check_magic(path: Path) -> None:
    """Refuse empty files and non-zip files before numpy guesses at them
    (np.load would otherwise try .npy or pickle and complain about pickles)."""
    try:
        with open(path, "rb") as fh:
            start = fh.read(4)
    except OSError as exc:
        raise RunFileError(f"cannot read run file {path}: {exc}") from exc
    if not start:
        raise RunFileError(f"run file {path} is empty (0 bytes): not a t2biped run file")
    if start != _ZIP_MAGIC:
        raise RunFileError(f"{path} is not a t2biped run file: not a .npz (zip) archive "
                           f"(starts with {start!r}, expected {_ZIP_MAGIC!r})")


def _open_npz(path: Path) -> Any:
    """``np.load`` the archive (lazily), mapping damage to RunFileError."""
    _check_magic(path)
    try:
        npz = np.load(path, allow_pickle=False)
    except _READ_ERRORS as exc:
        raise RunFileError(f"run file {path} is truncated or corrupt "
                           f"(cannot open it as a .npz archive: {exc})") from exc
    if not isinstance(npz, np.lib.npyio.NpzFile):  # pragma: no cover - magic checked above
        raise RunFileError(f"{path} is not a t2biped run file: not a .npz archive")
    return npz


def _size(n: int) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)  # pragma: no cover


def _declared(npz: Any, path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype each ``.npy`` member declares, read from the member
    headers only (nothing allocated), checked against the record schema
    and the limits above. Raises RunFileError naming the file and array."""
    out: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    total = 0
    for member in npz.zip.namelist():
        if not member.endswith(".npy"):
            continue
        name = member[:-4]
        try:
            with npz.zip.open(member) as fh:
                version = np.lib.format.read_magic(fh)
                reader = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                          else np.lib.format.read_array_header_2_0)
                shape, _, dtype = reader(fh)
        except (RecursionError, MemoryError, SyntaxError) as exc:
            raise RunFileError(f"{path}: the .npy header of array {name!r} is not a plain header "
                               f"({type(exc).__name__}: nested too deep or too large)") from None
        except _READ_ERRORS as exc:
            raise RunFileError(f"run file {path} is truncated or corrupt: cannot read the header of "
                               f"array {name!r} ({type(exc).__name__}: {exc})") from None
        shape = tuple(int(d) for d in shape)
        nbytes = math.prod(shape) * dtype.itemsize
        if name == HEADER_KEY:
            if len(shape) != 1 or nbytes > MAX_HEADER_BYTES:
                raise RunFileError(f"{path}: its {HEADER_KEY} member declares shape {shape} "
                                   f"({_size(nbytes)}), not a header of at most {_size(MAX_HEADER_BYTES)}")
        else:
            # The caps only: a row shape that disagrees with the schema but
            # is small is read and reported against the header (load_run).
            rows = shape[0] if shape else 0
            if rows > MAX_SAMPLES:
                raise RunFileError(f"{path}: array {name!r} declares shape {shape} ({_size(nbytes)}), "
                                   f"more than the {MAX_SAMPLES} samples a run record may hold; "
                                   "not allocated")
            if math.prod(shape[1:]) > MAX_ROW_ELEMENTS:
                raise RunFileError(f"{path}: array {name!r} declares shape {shape}: "
                                   f"{math.prod(shape[1:])} values per sample, more than "
                                   f"{MAX_ROW_ELEMENTS}; not allocated")
        total += nbytes
        if total > MAX_RECORD_BYTES:
            raise RunFileError(f"{path}: its arrays declare {_size(total)} or more, more than a run "
                               f"record's limit of {_size(MAX_RECORD_BYTES)}; not allocated")
        out[name] = (shape, dtype)
    return out


def _read_member(npz: Any, name: str, path: Path) -> np.ndarray:
    """Decompress one member fully (so CRC and truncation errors surface here)."""
    try:
        return npz[name]
    except MemoryError:
        raise RunFileError(f"{path}: array {name!r} does not fit in memory") from None
    except _READ_ERRORS as exc:
        raise RunFileError(f"run file {path} is truncated or corrupt: cannot read array "
                           f"{name!r} ({type(exc).__name__}: {exc})") from exc


def _parse_header(npz: Any, path: Path) -> dict[str, Any]:
    if HEADER_KEY not in npz.files:
        raise RunFileError(f"{path} is not a t2biped run file: it has no {HEADER_KEY} member "
                           "(a plain .npz?)")
    _declared(npz, path)  # every member's declared size, before anything is allocated
    raw = _read_member(npz, HEADER_KEY, path)
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise RunFileError(f"{path}: header must be a 1-D uint8 array of UTF-8 JSON, "
                           f"got dtype {raw.dtype} shape {raw.shape}")
    try:
        text = raw.tobytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RunFileError(f"{path}: header is not valid UTF-8 JSON ({exc})") from exc
    depth = nesting_depth(text)
    if depth > MAX_HEADER_DEPTH:
        raise RunFileError(f"{path}: header is nested {depth} deep, more than a run file's "
                           f"{MAX_HEADER_DEPTH}: not a t2biped run file")
    try:
        header = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise RunFileError(f"{path}: header is not valid UTF-8 JSON ({exc})") from None
    if not isinstance(header, dict):
        raise RunFileError(f"{path}: header must be a JSON object, got {type(header).__name__}")
    if header.get("format") != FORMAT:
        raise RunFileError(f"{path} is not a t2biped run file: header format is "
                           f"{header.get('format')!r}, expected {FORMAT!r}")
    version = header.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise RunFileError(f"{path}: header schema_version is {version!r}, not an integer")
    if version != SCHEMA_VERSION and version not in MIGRATABLE_VERSIONS:
        hint = ("upgrade t2biped to read it" if version > SCHEMA_VERSION
                else "no converter from that version exists; re-run the simulation")
        raise RunFileError(f"{path} was written by schema version {version}, this t2biped "
                           f"(version {__version__}) reads schema version {SCHEMA_VERSION}: {hint}")
    for key, kind in (("config", dict), ("meta", dict), ("arrays", list)):
        if not isinstance(header.get(key), kind):
            raise RunFileError(f"{path}: header key {key!r} must be a JSON "
                               f"{'object' if kind is dict else 'array'}, got {header.get(key)!r:.60}")
    if "seed" not in header:
        raise RunFileError(f"{path}: header has no 'seed'")
    for i, entry in enumerate(header["arrays"]):
        if not (isinstance(entry, dict) and isinstance(entry.get("name"), str)
                and isinstance(entry.get("shape"), list) and isinstance(entry.get("dtype"), str)):
            raise RunFileError(f"{path}: header arrays[{i}] must be "
                               f"{{'name': str, 'shape': list, 'dtype': str}}, got {entry!r:.80}")
    return header


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The validated JSON header of a run file, without reading its arrays.

    Cheap (only the header member is decompressed): use it to list or filter
    runs by config, seed or meta. Raises :class:`RunFileError` as
    :func:`load_run` does for every header-level problem.
    """
    p = _resolve_existing(path)
    with _open_npz(p) as npz:
        return _parse_header(npz, p)


def load_run(path: str | os.PathLike[str]) -> RunRecord:
    """Read a run file written by :func:`save_run`.

    ``path`` may omit the ``.npz`` suffix that save_run appended. Always
    read with ``allow_pickle=False``. Raises :class:`RunFileError` naming
    the file and the problem when it is missing, empty, not a zip, truncated
    or corrupt, has no or an unreadable header, is of another format or
    schema version, lacks a required array, has arrays that disagree with
    the header, or holds values a :class:`RunRecord` refuses (e.g. NaN).
    """
    p = _resolve_existing(path)
    with _open_npz(p) as npz:
        header = _parse_header(npz, p)
        listed = {entry["name"]: entry for entry in header["arrays"]}
        missing = [name for name in REQUIRED_ARRAYS if name not in listed]
        if missing:
            raise RunFileError(f"{p}: run file lacks required array(s) {', '.join(missing)}")
        present = set(npz.files) - {HEADER_KEY}
        absent = [name for name in listed if name not in present]
        if absent:
            raise RunFileError(f"{p} is truncated or corrupt: array(s) {', '.join(absent)} "
                               "listed in the header are not in the archive")
        unlisted = sorted(present - set(listed))
        if unlisted:
            raise RunFileError(f"{p}: archive holds array(s) {', '.join(unlisted)} that its "
                               "header does not list; the file was altered after writing")
        arrays: dict[str, np.ndarray] = {}
        for name, entry in listed.items():
            arr = _read_member(npz, name, p)
            try:
                want_dtype = np.dtype(entry["dtype"])
            except TypeError as exc:
                raise RunFileError(f"{p}: header gives array {name!r} the unknown dtype "
                                   f"{entry['dtype']!r}") from exc
            if list(arr.shape) != entry["shape"] or arr.dtype != want_dtype:
                raise RunFileError(f"{p}: array {name!r} has shape {arr.shape} dtype {arr.dtype}, "
                                   f"but the header says shape {tuple(entry['shape'])} dtype "
                                   f"{want_dtype}")
            arrays[name] = arr
    try:
        return RunRecord(arrays, header["config"], header["seed"], header["meta"])
    except RunRecordError as exc:
        raise RunFileError(f"{p} holds an invalid run record: {exc}") from exc


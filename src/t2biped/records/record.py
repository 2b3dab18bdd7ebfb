"""A run record of the biped walking loop: every signal of every sample of one run, with its
configuration and seed (:class:`RunRecord`), validated on construction; and how two records
differ. Their files are :mod:`t2biped.records.run_files`.
"""

from __future__ import annotations

import functools
import math
import re
import types
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from ..errors import T2BipedError

__all__ = ["N_STATE", "N_JOINTS", "REQUIRED_ARRAYS", "STEP_ARRAYS", "RunRecordError", "RunFileError", "RunRecord",
           "record_differences", "records_equal"]

#: State size of the stance-rooted model, x = [q, qd] with 6 joints.
N_STATE = 12
#: Actuated joints (stance ankle, knee, hip; swing hip, knee, ankle).
N_JOINTS = 6

#: Required arrays and the shape of one row (``None``: any positive size).
#: Every array has N rows, one per sample k of the loop.
REQUIRED_ARRAYS: dict[str, tuple[int | None, ...]] = {
    "t": (),                     # time of sample k (s), strictly increasing
    "x_true": (N_STATE,),        # true state x(k) = [q, qd]
    "y_meas": (None,),           # measurement y(k) (m = 12 when y = x + v)
    "x_est": (N_STATE,),         # a posteriori estimate x^(k|k), after y(k)
    "x_prior": (N_STATE,),       # a priori estimate x^(k|k-1), before y(k)
    "x_ref": (N_STATE,),         # reference state [q_ref, qd_ref]
    "tau": (N_JOINTS,),          # joint torques tau(k) (N m), held over [t_k, t_k + T)
    "zmp_true": (2,),            # ZMP (x, y) of the true motion (m)
    "zmp_believed": (2,),        # ZMP (x, y) the controller believes, from the estimate (m)
    "margin": (),                # ZMP stability margin of the true motion (m)
}
#: Arrays of schema version 2 that a record of one step may leave out, and
#: their value there: ``step_index`` (the step of the walk each sample
#: belongs to) and ``stance_ankle_x`` (world x of the current stance ankle,
#: m; states and ZMPs are relative to it). A version-1 file (always one step
#: on the stance foot at the origin) is read with these filled in.
STEP_ARRAYS = {"step_index": 0, "stance_ankle_x": 0.0}

# Array names become zip member names and attribute names: keep them plain
# identifiers so that neither a path separator nor a dunder can sneak in.
_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
class RunRecordError(T2BipedError, ValueError):
    """A run record's contents are invalid (names the array, key or field)."""


class RunFileError(RunRecordError):
    """A run file is missing, unreadable, corrupt, truncated, not a t2biped
    run file, of another schema version, or holds an invalid record. The
    message names the file and what is wrong with it."""


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------

def _json_value(obj: Any, where: Any) -> Any:
    """Return a JSON-native copy of ``obj`` (dicts, lists, str, int, float,
    bool, None), or raise naming the offending entry.

    Normalizing once, at construction, is what makes a record compare equal
    to itself after a round trip through a file: tuples would come back as
    lists and numpy scalars as Python numbers anyway, so convert them now.
    Non-finite floats and non-string keys are refused rather than silently
    rewritten (JSON has no NaN, and ``json`` would turn ``{1: x}`` into
    ``{"1": x}``).

    ``where`` names ``obj`` in a message: a string, or the (parent, key) pair the
    recursion passes, spelt out only when a message needs it (a record's config
    and meta hold about a hundred entries; formatting each name cost more than
    checking it).
    """
    kind = type(obj)
    # the JSON-native types themselves first (exact types: numpy's scalars subclass
    # float and int but must become Python numbers)
    if kind is str or kind is bool or obj is None:
        return obj
    if kind is float:
        if not math.isfinite(obj):
            raise RunRecordError(f"{_where(where)} is {obj!r}; JSON holds only finite numbers")
        return obj
    if kind is int:
        return obj
    if kind is dict:
        return _json_mapping(obj, where)
    if kind is list or kind is tuple:
        return [_json_value(item, (where, i)) for i, item in enumerate(obj)]
    if isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        if not math.isfinite(value):
            raise RunRecordError(f"{_where(where)} is {value!r}; JSON holds only finite numbers")
        return value
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise RunRecordError(f"{_where(where)} is an object array, which JSON cannot hold")
        obj = obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [_json_value(item, (where, i)) for i, item in enumerate(obj)]
    if isinstance(obj, Mapping):
        return _json_mapping(obj, where)
    raise RunRecordError(f"{_where(where)} is a {type(obj).__name__} ({obj!r:.60}), which JSON cannot hold")


def _json_mapping(obj: Mapping, where: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in obj.items():
        if type(key) is not str and not isinstance(key, str):
            raise RunRecordError(
                f"{_where(where)} has key {key!r} of type {type(key).__name__}; JSON keys must be str")
        out[key] = _json_value(value, (where, key))
    return out


def _where(where: Any) -> str:
    """``config['gait']['dt']`` from the (parent, key) pairs of :func:`_json_value`."""
    keys = []
    while isinstance(where, tuple):
        where, key = where
        keys.append(f"[{key}]" if isinstance(key, int) else f"[{key!r}]")
    return str(where) + "".join(reversed(keys))


def _json_object(obj: Any, what: str) -> dict[str, Any]:
    """A JSON-native copy of a mapping (``config`` or ``meta``)."""
    if not isinstance(obj, Mapping):
        raise RunRecordError(f"{what} must be a dict, got {type(obj).__name__}")
    return _json_value(obj, what)


def _check_seed(seed: Any) -> int:
    """The seed as a Python int; bools are refused (``True`` is no seed)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise RunRecordError(f"seed must be a non-negative int, got {type(seed).__name__} {seed!r}")
    if seed < 0:
        raise RunRecordError(f"seed must be a non-negative int, got {seed}")
    return int(seed)


def _describe_bad(arr: np.ndarray, bad: np.ndarray) -> str:
    """'3 non-finite values, first nan at index (17, 4)' for an error message."""
    first = tuple(int(i) for i in np.argwhere(bad)[0])
    index = first[0] if len(first) == 1 else first
    return f"{int(bad.sum())} non-finite value(s), first {arr[first]!r} at index {index}"


@functools.lru_cache(maxsize=1)
def _reserved_names() -> frozenset[str]:
    """Names an array may not take because attribute access would hide it (the class's own, made once)."""
    return frozenset(dir(RunRecord)) | {"arrays", "config", "seed", "meta"}


def _check_arrays(arrays: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Validated, read-only copies of the arrays; raises naming the array.

    Copies, because a simulator that passes views of its work buffers and
    keeps writing to them would otherwise change the record behind its back;
    read-only, so that the checks made here stay true for the record's life.
    """
    if not isinstance(arrays, Mapping):
        raise RunRecordError(f"arrays must be a dict of name -> array, got {type(arrays).__name__}")
    missing = [name for name in REQUIRED_ARRAYS if name not in arrays]
    if missing:
        raise RunRecordError(f"run record is missing required array(s): {', '.join(missing)}")
    absent = [name for name in STEP_ARRAYS if name not in arrays]
    if absent:  # a one-step record (or a schema-1 file): step 0 on the foot at the origin
        n = np.asarray(arrays["t"]).shape[0] if np.ndim(arrays["t"]) else 0
        arrays = dict(arrays, **{name: np.full(n, STEP_ARRAYS[name]) for name in absent})
    reserved = _reserved_names()
    out: dict[str, np.ndarray] = {}
    n_samples: int | None = None
    # Required arrays first, in a fixed order, so t sets N for every message.
    names = list(REQUIRED_ARRAYS) + [name for name in arrays if name not in REQUIRED_ARRAYS]
    for name in names:
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise RunRecordError(f"array name {name!r} is not a plain identifier "
                                 "(letters, digits, underscores; starting with a letter)")
        if name in reserved:
            raise RunRecordError(f"array name {name!r} is reserved (attribute of RunRecord)")
        try:
            arr = np.array(arrays[name], copy=True)
        except (TypeError, ValueError) as exc:
            raise RunRecordError(f"array {name!r} cannot be made an ndarray: {exc}") from exc
        if arr.dtype.hasobject:
            # Object arrays need pickle, and files are read with allow_pickle=False.
            raise RunRecordError(f"array {name!r} has object dtype; run records hold plain data only")
        if arr.ndim == 0:
            raise RunRecordError(f"array {name!r} is a scalar; every array needs one row per sample")
        if name in REQUIRED_ARRAYS:
            if arr.dtype.kind in "iu":
                arr = arr.astype(np.float64)
            elif arr.dtype.kind != "f":
                raise RunRecordError(f"array {name!r} must hold real floats, got dtype {arr.dtype}")
            row = REQUIRED_ARRAYS[name]
            if arr.ndim != 1 + len(row) or any(
                    want is not None and got != want for got, want in zip(arr.shape[1:], row)) \
                    or any(got < 1 for got in arr.shape[1:]):
                dims = ["N"] + ["m" if w is None else str(w) for w in row]
                want = f"({dims[0]},)" if len(dims) == 1 else f"({', '.join(dims)})"
                raise RunRecordError(f"array {name!r} has shape {arr.shape}, expected {want}")
            bad = ~np.isfinite(arr)
            if bad.any():
                # NaN is how a diverged filter or an undefined ZMP shows up;
                # refuse it here rather than let it poison a mean downstream.
                raise RunRecordError(f"array {name!r} has {_describe_bad(arr, bad)}")
        if n_samples is None:
            n_samples = arr.shape[0]
            if n_samples < 1:
                raise RunRecordError(f"array {name!r} has no samples; a run record needs N >= 1")
        elif arr.shape[0] != n_samples:
            raise RunRecordError(f"array {name!r} has {arr.shape[0]} rows but t has {n_samples}: "
                                 "every array needs one row per sample")
        arr.flags.writeable = False
        out[name] = arr
    steps = np.diff(out["t"])
    if steps.size and not (steps > 0).all():
        k = int(np.argmax(~(steps > 0))) + 1
        raise RunRecordError(f"array 't' must be strictly increasing, but t[{k}] = {out['t'][k]!r} "
                             f"<= t[{k - 1}] = {out['t'][k - 1]!r}")
    return out


# --------------------------------------------------------------------------
# the record
# --------------------------------------------------------------------------

class RunRecord:
    """Every signal of every sample of one run, plus its configuration and seed.

    Parameters
    ----------
    arrays:
        name -> array, one row per sample. Must contain :data:`REQUIRED_ARRAYS`
        (finite real floats of the listed row shapes; integer input is
        converted to float64); may contain any other plain-identifier name
        (e.g. ``a_true``, ``qdd_ref``, ``margin_believed``, ``trunk_target``,
        ``flc_inputs``) of any non-object dtype and any values, as long as its
        first dimension is N.
    config:
        The full configuration of the run, JSON-serializable. Stored as a
        JSON-native copy: tuples and numpy arrays become lists, numpy scalars
        Python numbers, so the record equals itself after a round trip.
    seed:
        The non-negative integer seed of the run's ``numpy.random.Generator``.
    meta:
        Free JSON-serializable facts about the run (heel/toe x, summary
        metrics, software versions, ...). Normalized like ``config``.

    Arrays are copied and made read-only. Read them as ``record.x_true`` or
    ``record["x_true"]``; ``record.arrays`` is a read-only mapping of all of
    them. Raises :class:`RunRecordError` (a ``ValueError``) naming the
    array, key or field that is invalid.
    """

    def __init__(self, arrays: Mapping[str, Any], config: Mapping[str, Any], seed: int,
                 meta: Mapping[str, Any] | None = None) -> None:
        checked = _check_arrays(arrays)
        self._arrays = checked
        # A read-only view: adding an array after construction would skip
        # the checks above.
        self.arrays: Mapping[str, np.ndarray] = types.MappingProxyType(checked)
        self.config: dict[str, Any] = _json_object(config, "config")
        self.seed: int = _check_seed(seed)
        self.meta: dict[str, Any] = _json_object({} if meta is None else meta, "meta")

    # -- access --------------------------------------------------------------
    def __getattr__(self, name: str) -> np.ndarray:
        # Only called when normal lookup fails. Reading _arrays through
        # __dict__ keeps copy/pickle (which probe attributes before __init__
        # has run) from recursing into here forever.
        arrays = self.__dict__.get("_arrays")
        if arrays is not None and name in arrays:
            return arrays[name]
        known = ", ".join(arrays) if arrays is not None else "none yet"
        raise AttributeError(f"RunRecord has no attribute or array {name!r} (arrays: {known})")

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self._arrays[name]
        except KeyError:
            raise KeyError(f"run record has no array {name!r} (arrays: {', '.join(self._arrays)})") \
                from None

    def __contains__(self, name: object) -> bool:
        return name in self._arrays

    def __iter__(self) -> Iterator[str]:
        """Iterate over array names (required ones first)."""
        return iter(self._arrays)

    def __dir__(self) -> list[str]:
        # So that tab completion offers record.x_true and friends.
        return sorted(set(super().__dir__()) | set(self._arrays))

    @property
    def n_samples(self) -> int:
        """N, the number of samples (rows of every array)."""
        return int(self._arrays["t"].shape[0])

    @property
    def names(self) -> tuple[str, ...]:
        """All array names, required ones first."""
        return tuple(self._arrays)

    @property
    def extras(self) -> tuple[str, ...]:
        """Names of the optional arrays (those beyond :data:`REQUIRED_ARRAYS`)."""
        return tuple(name for name in self._arrays if name not in REQUIRED_ARRAYS)

    def __repr__(self) -> str:
        t = self._arrays["t"]
        return (f"RunRecord(n_samples={self.n_samples}, t=[{t[0]:.6g}, {t[-1]:.6g}] s, "
                f"seed={self.seed}, arrays={list(self._arrays)})")

    def __reduce__(self) -> tuple[Any, ...]:
        # MappingProxyType cannot be pickled; rebuild through __init__ so a
        # record sent back from a worker process is re-validated and read-only.
        return (RunRecord, (dict(self._arrays), self.config, self.seed, self.meta))


# --------------------------------------------------------------------------
# comparison (determinism tests)
# --------------------------------------------------------------------------

def record_differences(a: RunRecord, b: RunRecord, *, compare_meta: bool = False) -> list[str]:
    """Human-readable list of the ways ``a`` and ``b`` differ (empty if none).

    Arrays must be bit-identical: same names, dtypes, shapes and bytes (so
    0.0 and -0.0 differ, and NaN in an extra array equals the same NaN).
    ``config`` and ``seed`` must be equal. ``meta`` is compared only when
    ``compare_meta`` is true, because it may legitimately hold wall-clock
    timings or host names that differ between otherwise identical runs.
    """
    diffs: list[str] = []
    if set(a.names) != set(b.names):
        only_a = sorted(set(a.names) - set(b.names))
        only_b = sorted(set(b.names) - set(a.names))
        diffs.append(f"array names differ: only in first {only_a}, only in second {only_b}")
    for name in a.names:
        if name not in b:
            continue
        x, y = a[name], b[name]
        if x.dtype != y.dtype:
            diffs.append(f"array {name!r}: dtype {x.dtype} != {y.dtype}")
        elif x.shape != y.shape:
            diffs.append(f"array {name!r}: shape {x.shape} != {y.shape}")
        elif x.tobytes() != y.tobytes():
            # Compare bytes element by element, so that NaN == NaN and
            # 0.0 != -0.0: determinism means the same bits, not close values.
            size = x.dtype.itemsize
            xb = np.ascontiguousarray(x).view(np.uint8).reshape(x.shape + (size,))
            yb = np.ascontiguousarray(y).view(np.uint8).reshape(y.shape + (size,))
            ne = (xb != yb).any(axis=-1)
            first = tuple(int(i) for i in np.argwhere(ne)[0])
            diffs.append(f"array {name!r}: {int(np.sum(ne))} element(s) differ, first at {first}")
    if a.seed != b.seed:
        diffs.append(f"seed {a.seed} != {b.seed}")
    if a.config != b.config:
        keys = sorted(k for k in set(a.config) | set(b.config) if a.config.get(k) != b.config.get(k))
        diffs.append(f"config differs at key(s) {keys}")
    if compare_meta and a.meta != b.meta:
        keys = sorted(k for k in set(a.meta) | set(b.meta) if a.meta.get(k) != b.meta.get(k))
        diffs.append(f"meta differs at key(s) {keys}")
    return diffs


def records_equal(a: RunRecord, b: RunRecord, *, compare_meta: bool = False) -> bool:
    """True when the arrays are bit-identical and config and seed are equal
    (and meta too, if ``compare_meta``); see :func:`record_differences`."""
    return not record_differences(a, b, compare_meta=compare_meta)


# --------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------

"""What the replay needs from a run record, checked once.

A run record (:class:`t2biped.records.run_files.RunRecord`, or anything with the same
``arrays`` / ``config`` / ``meta`` attributes) holds the stance-rooted
state of every sample. The replay draws the trunk-rooted robot, so this
module maps every sample to the floating model's configuration once, up
front, and checks every array it reads: a record that cannot be drawn
fails here with a message naming the array, not later inside Meshcat.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np

from ..records.run_files import load_run
from ..robot.model import stance_to_floating
from ..robot.params import DEFAULT_PARAMS, BipedParams
from .errors import ReplayError

#: A record, or the path of a run file (loaded with :func:`t2biped.records.run_files.load_run`).
RecordLike = Union[Any, str, os.PathLike]

#: Arrays the replay draws, and the shape of one row.
REPLAY_ARRAYS: dict[str, tuple[int, ...]] = {
    "t": (),
    "x_true": (12,),
    "x_est": (12,),
    "zmp_true": (2,),
    "zmp_believed": (2,),
}
#: Optional arrays drawn when present. ``foot_pose`` (x [m], z [m], pitch
#: [rad]) is the stance sole frame in the world (a contact plant's
#: :attr:`t2biped.plants.PlantStep.foot_pose`): the true robot is drawn
#: moved by it, so a tipping or sliding foot shows.
OPTIONAL_ARRAYS: dict[str, tuple[int, ...]] = {"trunk_target": (), "margin": (), "foot_pose": (3,),
                                               "stance_ankle_x": (), "support": (2,), "contacts": (2,),
                                               "q_walker": (9,)}
#: ``support`` ([lo, hi] x of the support polygon relative to the stance
#: ankle: the stance sole, or the hull of both soles in double support) and
#: ``contacts`` ([stance, swing] planned on the floor) are a preview walk's
#: (:func:`t2biped.walk.loop.preview_record`); so is ``q_walker``, whose
#: first three columns (the stance sole's x, z, pitch in the world) stand in
#: for ``foot_pose`` when the record has none.


@dataclass(frozen=True)
class ReplayRun:
    """One run, ready to draw: every array in the world frame of both models.

    ``q_true`` and ``q_est`` are floating-model configurations
    ``[x, z, pitch, l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle]``
    (N, 9); ``frames`` are the animation key times in units of ``dt``
    (0, 1, 2, ... for a uniformly sampled run).
    """

    label: str
    t: np.ndarray
    dt: float
    q_true: np.ndarray
    q_est: np.ndarray
    zmp_true: np.ndarray
    zmp_believed: np.ndarray
    trunk_target: np.ndarray | None
    margin: np.ndarray | None
    heel_x: float
    toe_x: float
    params: BipedParams
    foot_pose: np.ndarray | None = None
    """(N, 3) stance sole frame (x, z, pitch) of the true robot, or None (flat at the origin)."""
    stance_x: np.ndarray | None = None
    """(N,) world x of the current stance ankle (a multi-step walk); None: 0. States,
    ZMPs and the trunk target are relative to it; the replay moves them by it."""
    support: np.ndarray | None = None
    """(N, 2) [lo, hi] x of the support polygon relative to the stance ankle (a
    preview walk), or None (the stance sole only)."""
    contacts: np.ndarray | None = None
    """(N, 2) [stance, swing] foot planned on the floor (1) or not (0), or None."""

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def frames(self) -> np.ndarray:
        return (self.t - self.t[0]) / self.dt

    @property
    def duration(self) -> float:
        """Real time spanned by the run (s)."""
        return float(self.t[-1] - self.t[0])


def load_record(path: str | os.PathLike) -> Any:
    """Load a run file with :func:`t2biped.records.run_files.load_run`.

    Missing, corrupt and wrong-version files raise
    :class:`t2biped.records.run_files.RunFileError` (a ``ValueError``) naming the file and
    the problem; it is passed through unchanged.
    """

    return load_run(path)


def _array(record: Any, name: str) -> Any:
    """``record.arrays[name]`` for RunRecord-like objects, else ``record[name]``."""
    arrays = getattr(record, "arrays", None)
    source = arrays if isinstance(arrays, Mapping) else record
    try:
        return source[name]
    except (KeyError, TypeError, IndexError):
        return None


def _checked(record: Any, name: str, row: tuple[int, ...], n: int | None, label: str,
             required: bool) -> np.ndarray | None:
    raw = _array(record, name)
    if raw is None:
        if required:
            raise ReplayError(f"run {label!r} has no array {name!r}; the replay needs "
                              f"{', '.join(REPLAY_ARRAYS)}")
        return None
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ReplayError(f"run {label!r}: array {name!r} is not numeric ({exc})") from exc
    want = ((n if n is not None else -1),) + row
    if arr.ndim != len(want) or arr.shape[1:] != row or (n is not None and arr.shape[0] != n):
        shape = "(N" + "".join(f", {d}" for d in row) + ("," if not row else "") + ")"
        got_n = f" with N = {n}" if n is not None else ""
        raise ReplayError(f"run {label!r}: array {name!r} has shape {arr.shape}, "
                          f"expected {shape}{got_n}")
    bad = ~np.isfinite(arr)
    if bad.any():
        first = int(np.argwhere(bad)[0][0])
        raise ReplayError(f"run {label!r}: array {name!r} has non-finite values "
                          f"(first at sample {first}); cannot draw it")
    return arr


def _mapping(record: Any, name: str) -> Mapping[str, Any]:
    value = getattr(record, name, None)
    return value if isinstance(value, Mapping) else {}


def _positive(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        return None
    value = float(value)
    return value if math.isfinite(value) and value > 0 else None


def _sample_time(t: np.ndarray, config: Mapping[str, Any], meta: Mapping[str, Any],
                 label: str) -> float:
    """The run's sample time: config ``dt``, meta ``dt``, config ``gait.dt``, or from ``t``."""
    gait = config.get("gait")
    candidates = [config.get("dt"), meta.get("dt"), gait.get("dt") if isinstance(gait, Mapping) else None]
    for candidate in candidates:
        dt = _positive(candidate)
        if dt is not None:
            return dt
    if t.shape[0] >= 2:
        steps = np.diff(t)
        if not (steps > 0).all():
            raise ReplayError(f"run {label!r}: array 't' is not strictly increasing")
        return float(np.median(steps))
    return 1.0  # a single sample: nothing moves, any positive step will do


def _params(config: Mapping[str, Any], label: str) -> BipedParams:
    """The robot of the run: config ``biped`` (what :mod:`t2biped.sim` writes) or ``params``."""
    for key in ("biped", "params"):
        value = config.get(key)
        if isinstance(value, BipedParams):
            return value
        if isinstance(value, Mapping):
            try:
                return BipedParams.from_dict(dict(value))
            except (TypeError, ValueError) as exc:
                raise ReplayError(f"run {label!r}: config[{key!r}] is not a valid BipedParams: {exc}") from exc
    return DEFAULT_PARAMS


def _sole(meta: Mapping[str, Any], params: BipedParams) -> tuple[float, float]:
    heel, toe = meta.get("heel_x"), meta.get("toe_x")
    ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
             for v in (heel, toe))
    if ok and heel < toe:  # type: ignore[operator]
        return float(heel), float(toe)  # type: ignore[arg-type]
    # The stance ankle is the world origin, so the sole is [-heel_length, toe_length].
    return -params.heel_length, params.toe_length


def _floating(x: np.ndarray, params: BipedParams) -> np.ndarray:
    return np.array([stance_to_floating(row[:6], row[6:], params)[0] for row in x])


def default_label(source: Any, index: int = 0) -> str:
    """A short name for a run: the file stem for a path, else ``run`` / ``run2``..."""
    if isinstance(source, (str, os.PathLike)):
        stem = Path(os.fspath(source)).name
        return stem[:-4] if stem.endswith(".npz") else stem
    return "run" if index == 0 else f"run{index + 1}"


def prepare_run(record: RecordLike, label: str | None = None) -> ReplayRun:
    """Check a record (or load a run file) and map it to the trunk-rooted model.

    Raises :class:`ReplayError` naming the array that is missing, has the
    wrong shape or holds NaN/inf; a path that cannot be loaded raises
    :class:`t2biped.records.run_files.RunFileError`.
    """
    name = default_label(record) if label is None else str(label)
    if isinstance(record, (str, os.PathLike)):
        record = load_record(record)
    t = _checked(record, "t", (), None, name, True)
    assert t is not None
    n = t.shape[0]
    if n < 1:
        raise ReplayError(f"run {name!r} has no samples")
    arrays = {key: _checked(record, key, row, n, name, True) for key, row in REPLAY_ARRAYS.items()
              if key != "t"}
    extras = {key: _checked(record, key, row, n, name, False) for key, row in OPTIONAL_ARRAYS.items()}
    config, meta = _mapping(record, "config"), _mapping(record, "meta")
    params = _params(config, name)
    dt = _sample_time(t, config, meta, name)
    heel, toe = _sole(meta, params)
    return ReplayRun(
        label=name, t=t, dt=dt,
        q_true=_floating(arrays["x_true"], params), q_est=_floating(arrays["x_est"], params),
        zmp_true=arrays["zmp_true"], zmp_believed=arrays["zmp_believed"],
        trunk_target=extras["trunk_target"], margin=extras["margin"],
        heel_x=heel, toe_x=toe, params=params,
        foot_pose=extras["foot_pose"] if extras["foot_pose"] is not None
        else (extras["q_walker"][:, :3].copy() if extras["q_walker"] is not None else None),
        stance_x=extras["stance_ankle_x"], support=extras["support"], contacts=extras["contacts"])


def _is_single(records: Any) -> bool:
    return isinstance(records, (str, os.PathLike)) or not isinstance(records, Sequence)


_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def prepare_runs(records: RecordLike | Sequence[RecordLike],
                 labels: Sequence[str] | None = None) -> list[ReplayRun]:
    """:func:`prepare_run` for one record or a sequence of them.

    Labels become Meshcat path names, so characters other than letters,
    digits, ``_ . -`` are replaced and duplicates get a suffix.
    """
    items = [records] if _is_single(records) else list(records)  # type: ignore[arg-type]
    if not items:
        raise ReplayError("nothing to replay: no run given")
    if labels is not None and len(labels) != len(items):
        raise ReplayError(f"{len(labels)} label(s) for {len(items)} run(s)")
    names: list[str] = []
    for i, item in enumerate(items):
        raw = default_label(item, i) if labels is None else str(labels[i])
        safe = _SAFE.sub("_", raw).strip("_") or f"run{i + 1}"
        candidate, k = safe, 2
        while candidate in names:
            candidate, k = f"{safe}_{k}", k + 1
        names.append(candidate)
    return [prepare_run(item, name) for item, name in zip(items, names)]

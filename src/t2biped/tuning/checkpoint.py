"""The tuner's checkpoint: written after every generation, validated field by field on load, and
tied to the problem it belongs to (a hash of every setting that changes the objective), so that
a resumed run draws exactly the numbers an uninterrupted one would (:mod:`t2biped.tuning.optimizer`).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from t2biped.errors import ParameterError
from t2biped.records.safe_files import atomic_write, check_input_file

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "load_checkpoint", "problem_hash"]

CHECKPOINT_FORMAT = "t2biped-de-checkpoint"
#: 2: the checkpoint names its problem (``problem``, ``problem_hash``).
CHECKPOINT_VERSION = 2


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and check a checkpoint file (see module docstring). PathError if
    the path is unusable, ParameterError naming the file and the field if
    it is not a checkpoint or a field has the wrong type or value. Checks
    against a particular run (shapes, settings, problem) are :func:`~t2biped.tuning.optimizer.optimize`'s."""

    p = check_input_file(path, "checkpoint file")
    if p.stat().st_size > MAX_CHECKPOINT_BYTES:
        raise ParameterError(f"{p}: {p.stat().st_size} bytes, more than a checkpoint's "
                             f"{MAX_CHECKPOINT_BYTES} limit")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        why = "nested too deep" if isinstance(exc, RecursionError) else f"invalid JSON: {exc}"
        raise ParameterError(f"{p}: not a DE checkpoint ({why})") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ParameterError(f"{p}: not a DE checkpoint (format is not {CHECKPOINT_FORMAT!r})")
    if data.get("version") == 1:
        raise ParameterError(f"{p}: a version-1 checkpoint, written before checkpoints named the "
                             "tuning problem they belong to; it cannot be checked, start over (--fresh)")
    if data.get("version") != CHECKPOINT_VERSION:
        raise ParameterError(f"{p}: checkpoint version {data.get('version')!r}, expected {CHECKPOINT_VERSION}")
    missing = {"settings", "problem", "problem_hash", "generation", "nfev", "population", "energies",
               "random_population_index", "rng_state", "best_x", "best_fun", "history"} - set(data)
    if missing:
        raise ParameterError(f"{p}: checkpoint lacks {sorted(missing)}")
    _check_fields(data, p)
    return data


#: Largest checkpoint file read (bytes): a population of thousands of
#: members of a few dozen parameters is a few MB.
MAX_CHECKPOINT_BYTES = 64 * 1024 * 1024


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_fields(data: dict[str, Any], p: Path) -> None:
    """Types and values of every field of a checkpoint (ParameterError
    naming the file and the field)."""

    def bad(field: str, why: str) -> ParameterError:
        return ParameterError(f"{p}: checkpoint field {field!r} {why}; start over with --fresh "
                              "(resume=False) if the file was edited or damaged")

    def reals(field: str, value: Any, *, finite: bool = True) -> None:
        if not isinstance(value, list) or not all(_is_real(v) for v in value):
            raise bad(field, "must be a list of numbers")
        if finite and not all(math.isfinite(v) for v in value):
            raise bad(field, "must hold finite numbers only (no NaN or infinity)")

    for field in ("settings", "problem"):
        if not isinstance(data[field], dict):
            raise bad(field, f"must be an object, got {type(data[field]).__name__}")
    if not isinstance(data["problem_hash"], str):
        raise bad("problem_hash", "must be a string")
    if problem_hash(data["problem"]) != data["problem_hash"]:
        raise bad("problem_hash", "does not match its 'problem'")
    for field in ("generation", "nfev"):
        if not _is_int(data[field]) or data[field] < 0:
            raise bad(field, f"must be an integer >= 0, got {data[field]!r}")
    pop = data["population"]
    if not isinstance(pop, list) or not pop or not all(isinstance(m, list) for m in pop):
        raise bad("population", "must be a non-empty list of members (lists of numbers)")
    for member in pop:
        reals("population", member)
        if not all(0.0 <= v <= 1.0 for v in member):
            raise bad("population", "must hold members scaled to [0, 1]")
    reals("energies", data["energies"])
    index = data["random_population_index"]
    if not isinstance(index, list) or not all(_is_int(i) and 0 <= i < len(pop) for i in index):
        raise bad("random_population_index", f"must be a list of member indices 0..{len(pop) - 1}")
    reals("best_x", data["best_x"])
    if not _is_real(data["best_fun"]) or not math.isfinite(data["best_fun"]):
        raise bad("best_fun", f"must be a finite number, got {data['best_fun']!r}")
    reals("history", data["history"])
    if len(data["history"]) != data["generation"]:
        raise bad("history", f"has {len(data['history'])} entries for generation {data['generation']}")
    state = data["rng_state"]
    if not (isinstance(state, dict) and isinstance(state.get("bit_generator"), str)
            and isinstance(state.get("state"), dict)):
        raise bad("rng_state", "must be a numpy bit-generator state "
                               "({'bit_generator': NAME, 'state': {...}, ...})")


def problem_hash(problem: Any) -> str:
    """Hex SHA-256 of ``problem`` as sorted-key JSON."""

    text = json.dumps(problem, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _diff_keys(a: Any, b: Any) -> list[str]:
    """Keys of two dicts whose values differ (a missing key counts)."""
    a = a if isinstance(a, dict) else {}
    b = b if isinstance(b, dict) else {}
    return sorted(k for k in a.keys() | b.keys() if k not in a or k not in b or a[k] != b[k])


def _write_checkpoint(path: Path, solver: Any, settings: dict, problem: dict, generation: int,
                      history: list[float]) -> None:

    data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "settings": settings,
            "problem": problem, "problem_hash": problem_hash(problem),
            "generation": generation, "nfev": int(solver._nfev),
            "population": solver.population.tolist(),
            "population_theta": solver._scale_parameters(solver.population).tolist(),
            "energies": solver.population_energies.tolist(),
            "random_population_index": solver._random_population_index.tolist(),
            "rng_state": solver.random_number_generator.bit_generator.state,
            "best_x": np.asarray(solver.x).tolist(), "best_fun": float(solver.population_energies[0]),
            "history": history}
    atomic_write(path, json.dumps(data, indent=1) + "\n", what="checkpoint file")


def _restore(solver: Any, data: dict, where: Path) -> None:
    for attr in ("_nfev", "_random_population_index", "population", "population_energies"):
        if not hasattr(solver, attr):

            raise RuntimeError(f"scipy {scipy.__version__}'s DifferentialEvolutionSolver has no {attr!r}: "
                               f"resuming {where} is not supported with this scipy")
    lengths = {len(m) for m in data["population"]}
    if len(lengths) != 1:
        raise ParameterError(f"{where}: checkpoint field 'population' has members of lengths {sorted(lengths)}")
    pop = np.array(data["population"], dtype=float)
    energies = np.array(data["energies"], dtype=float)
    index = np.array(data["random_population_index"], dtype=solver._random_population_index.dtype)
    if pop.shape != solver.population.shape or energies.shape != solver.population_energies.shape \
            or index.shape != solver._random_population_index.shape:
        raise ParameterError(f"{where}: checkpoint arrays do not match the population shape "
                             f"{solver.population.shape}")
    best_x = np.array(data["best_x"], dtype=float)
    if best_x.shape != (pop.shape[1],):
        raise ParameterError(f"{where}: checkpoint field 'best_x' has {best_x.size} entries, expected "
                             f"{pop.shape[1]}")
    rng = solver.random_number_generator.bit_generator
    state = data["rng_state"]
    if state.get("bit_generator") != type(rng).__name__:
        raise ParameterError(f"{where}: checkpoint field 'rng_state' is of a {state.get('bit_generator')!r} "
                             f"generator, the solver's is {type(rng).__name__}")
    before = rng.state
    try:
        rng.state = state
    except (TypeError, ValueError, KeyError, OverflowError) as exc:
        rng.state = before
        raise ParameterError(f"{where}: checkpoint field 'rng_state' is not a valid "
                             f"{type(rng).__name__} state ({exc})") from None
    solver.population = pop
    solver.population_energies = energies
    solver._random_population_index = index
    solver._nfev = int(data["nfev"])
    solver.feasible = np.ones(pop.shape[0], dtype=bool)
    solver.constraint_violation = np.zeros((pop.shape[0], 1))

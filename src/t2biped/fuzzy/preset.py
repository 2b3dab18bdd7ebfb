"""Controller presets held as data: fuzzy sets and the rule table.

A preset is a TOML file (shipped ones live in ``t2biped/fuzzy/presets/``),
a JSON file with the same structure, or a plain ``dict``.  Schema (units
are those of the application; metres for the biped)::

    name = "paper"                      # optional, default: file stem / "custom"
    description = "..."                 # optional
    [frames]                            # optional, free text per variable
    hip = "..."

    [inputs.hip]                        # first input: columns of the table
    sigma = 0.01                        # fixed std of every set of the input (>= 1e-6)
    universe = [0.02, 0.14]             # [lo, hi], lo < hi
    [inputs.hip.sets]                   # LABEL = [m1, m2], m1 <= m2
    US = [0.027, 0.029]                 # label order = column order of [rules]
    ...
    [inputs.ankle]                      # second input: rows of the table
    ...
    [output.trunk]                      # output variable, same fields
    ...
    [rules]                             # one row per ankle label (all of them):
    VB = ["US", "VS", "S", "B", "UB", "EB", "EB"]   # trunk label per hip set

    [provenance]                        # optional: how the preset was made
    optimizer = "..."                   # KEY = string, number, bool or a list of them

so ``rules[a][j]`` is the consequent of "IF hip is hip_set[j] AND ankle is
a".  Every cell must be filled (the table is a full grid, as Table 2 is).
The variable names ``hip``, ``ankle`` and ``trunk`` are fixed: a controller
is called as ``flc(y_hip, y_ankle)``.  Unknown keys are rejected, so that a
typo cannot silently drop a setting.

TOML is read with :mod:`tomllib` (Python >= 3.11) or, on Python 3.10, with
the ``tomli`` package if it is installed; JSON presets and dicts need
nothing.  Presets are data, not code: loading one never executes anything.

Hostile files: a preset file larger than :data:`MAX_PRESET_BYTES`, or
nested deeper than :data:`MAX_PRESET_DEPTH` (brackets or braces, counted
outside strings and comments before the parser sees the text, whose
recursion would otherwise overflow), is refused with a ParameterError
naming the file. Physical bounds: ``sigma >= MIN_SIGMA`` (1e-6, in the
variable's unit: a micrometre for the biped; below it the Gaussian's
``1 / sigma**2`` overflows to a division by zero), every set's width
``m2 - m1`` finite and >= 0.

:func:`preset_to_toml` / :func:`write_preset` write a preset back as TOML
(floats with ``repr``, which reads back exactly, so write -> load gives the
same sets bit for bit); the ``[provenance]`` table, if any, is written last.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from t2biped.errors import ParameterError
from t2biped.fuzzy._toml import _toml_key, _toml_value
from t2biped.fuzzy.sets import IT2GaussianUncertMean
from t2biped.parselimits import nesting_depth
from t2biped.records.safe_files import atomic_write, check_input_file, check_output_path

# Imports inside functions are lazy on purpose: tomllib, or tomli before Python 3.11, only when a preset file is
# read.

__all__ = [
    "Variable",
    "FuzzyPreset",
    "load_preset",
    "preset_from_dict",
    "available_presets",
    "preset_to_toml",
    "write_preset",
    "PRESET_DIR",
]

PRESET_DIR: Path = Path(__file__).with_name("presets")
"""Directory of the presets shipped with the package (``<name>.toml``)."""

INPUT_NAMES: tuple[str, str] = ("hip", "ankle")
OUTPUT_NAME: str = "trunk"


@dataclass(frozen=True)
class Variable:
    """A linguistic variable: IT2 Gaussian sets of common sigma on a universe.

    Attributes
    ----------
    name:
        Variable name (``hip``, ``ankle`` or ``trunk``).
    sigma:
        Standard deviation shared by every set of the variable.
    universe:
        ``(lo, hi)``: the range the application works in.  Inputs outside it
        are still valid (see :mod:`t2biped.fuzzy.system`).
    sets:
        ``((label, m1, m2), ...)`` in file order.
    """

    name: str
    sigma: float
    universe: tuple[float, float]
    sets: tuple[tuple[str, float, float], ...]

    @property
    def labels(self) -> tuple[str, ...]:
        """Set labels in file order."""
        return tuple(s[0] for s in self.sets)

    def it2_sets(self) -> tuple[IT2GaussianUncertMean, ...]:
        """The sets as :class:`IT2GaussianUncertMean` objects, in file order."""
        return tuple(IT2GaussianUncertMean(m1, m2, self.sigma) for _, m1, m2 in self.sets)

    def it2_set(self, label: str) -> IT2GaussianUncertMean:
        """The set called ``label``."""
        for lab, m1, m2 in self.sets:
            if lab == label:
                return IT2GaussianUncertMean(m1, m2, self.sigma)
        raise ParameterError(f"{self.name}: no set labelled {label!r} (have {self.labels})")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (the schema's ``[inputs.<name>]`` table)."""
        return {
            "sigma": self.sigma,
            "universe": list(self.universe),
            "sets": {lab: [m1, m2] for lab, m1, m2 in self.sets},
        }


@dataclass(frozen=True)
class FuzzyPreset:
    """A two-input, one-output rule base with its sets.

    ``rules[k][j]`` is the output label of the rule (hip set j, ankle set k),
    with k and j in the order of ``ankle.sets`` and ``hip.sets``.
    """

    name: str
    description: str
    hip: Variable
    ankle: Variable
    trunk: Variable
    rules: tuple[tuple[str, ...], ...]
    frames: Mapping[str, str] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    """Free record of how the preset was made (the ``[provenance]`` table):
    string keys, values strings, numbers, bools or lists of them."""

    def rule_table(self) -> dict[str, tuple[str, ...]]:
        """``{ankle label: (trunk label per hip set)}``, the ``[rules]`` table."""
        return {a: row for a, row in zip(self.ankle.labels, self.rules)}

    def rule_list(self) -> list[tuple[str, str, str]]:
        """Rules as ``(hip label, ankle label, trunk label)``, ankle-major order.

        Rule number r = k * n_hip + j, for ankle set k and hip set j: this is
        the rule axis of every firing array the controllers return.
        """
        return [
            (h, a, self.rules[k][j])
            for k, a in enumerate(self.ankle.labels)
            for j, h in enumerate(self.hip.labels)
        ]

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, accepted back by :func:`preset_from_dict`
        (``provenance`` only when there is one)."""
        out = {
            "name": self.name,
            "description": self.description,
            "frames": dict(self.frames),
            "inputs": {"hip": self.hip.to_dict(), "ankle": self.ankle.to_dict()},
            "output": {"trunk": self.trunk.to_dict()},
            "rules": {a: list(row) for a, row in self.rule_table().items()},
        }
        if self.provenance:
            out["provenance"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.provenance.items()}
        return out


# ----------------------------------------------------------------------------
# Parsing and validation (every message names the offending field).
# ----------------------------------------------------------------------------


def _expect_table(obj: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(obj, Mapping):
        raise ParameterError(f"{where} must be a table (mapping), got {type(obj).__name__}")
    return obj


def _check_keys(table: Mapping[str, Any], where: str, required: set[str], optional: set[str]) -> None:
    missing = required - set(table)
    if missing:
        raise ParameterError(f"{where}: missing key(s) {sorted(missing)}")
    unknown = set(table) - required - optional
    if unknown:
        raise ParameterError(
            f"{where}: unknown key(s) {sorted(unknown)} (allowed: {sorted(required | optional)})"
        )


#: Smallest sigma of a variable's sets (the variable's unit: m for the biped).
MIN_SIGMA = 1e-6
#: Largest preset file read (bytes); the shipped ones are about 3 kB.
MAX_PRESET_BYTES = 1024 * 1024
#: Deepest nesting of arrays and inline tables in a preset file (the
#: schema needs 2: a rule row, a [m1, m2] pair).
MAX_PRESET_DEPTH = 32


def _number(x: Any, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ParameterError(f"{where} must be a number, got {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise ParameterError(f"{where} must be finite, got {v!r}")
    return v


def _pair(x: Any, where: str) -> tuple[float, float]:
    if not isinstance(x, (list, tuple)) or len(x) != 2:
        raise ParameterError(f"{where} must be a pair [a, b], got {x!r}")
    return _number(x[0], f"{where}[0]"), _number(x[1], f"{where}[1]")


def _variable(name: str, obj: Any, where: str) -> Variable:
    table = _expect_table(obj, where)
    _check_keys(table, where, {"sigma", "universe", "sets"}, set())
    sigma = _number(table["sigma"], f"{where}.sigma")
    if not sigma >= MIN_SIGMA:
        raise ParameterError(f"{where}.sigma must be >= {MIN_SIGMA:g} (the variable's unit, m for the "
                             f"biped), got {sigma!r}")
    lo, hi = _pair(table["universe"], f"{where}.universe")
    if not lo < hi:
        raise ParameterError(f"{where}.universe must have lo < hi, got [{lo!r}, {hi!r}]")
    sets_t = _expect_table(table["sets"], f"{where}.sets")
    if not sets_t:
        raise ParameterError(f"{where}.sets must define at least one set")
    sets = []
    for label, mm in sets_t.items():
        if not isinstance(label, str) or not label:
            raise ParameterError(f"{where}.sets: labels must be non-empty strings, got {label!r}")
        m1, m2 = _pair(mm, f"{where}.sets.{label}")
        if m1 > m2:
            raise ParameterError(f"{where}.sets.{label}: m1 must be <= m2, got [{m1!r}, {m2!r}]")
        if not math.isfinite(m2 - m1):
            raise ParameterError(f"{where}.sets.{label}: the width m2 - m1 must be finite, "
                                 f"got [{m1!r}, {m2!r}]")
        sets.append((label, m1, m2))
    return Variable(name=name, sigma=sigma, universe=(lo, hi), sets=tuple(sets))


def preset_from_dict(data: Mapping[str, Any], name: str | None = None) -> FuzzyPreset:
    """Validate a preset given as nested mappings (the schema above).

    Parameters
    ----------
    data:
        The parsed preset.
    name:
        Name to use when ``data`` has no ``name`` key (default ``"custom"``).

    Raises
    ------
    ParameterError
        Any schema violation, with the path of the offending field.
    """
    top = _expect_table(data, "preset")
    _check_keys(top, "preset", {"inputs", "output", "rules"}, {"name", "description", "frames", "provenance"})
    pname = top.get("name", name if name is not None else "custom")
    if not isinstance(pname, str) or not pname:
        raise ParameterError(f"name must be a non-empty string, got {pname!r}")
    desc = top.get("description", "")
    if not isinstance(desc, str):
        raise ParameterError(f"description must be a string, got {desc!r}")
    frames_t = _expect_table(top.get("frames", {}), "frames")
    for k, v in frames_t.items():
        if not isinstance(v, str):
            raise ParameterError(f"frames.{k} must be a string, got {v!r}")

    provenance = _provenance(top.get("provenance", {}))

    inputs = _expect_table(top["inputs"], "inputs")
    _check_keys(inputs, "inputs", set(INPUT_NAMES), set())
    hip = _variable("hip", inputs["hip"], "inputs.hip")
    ankle = _variable("ankle", inputs["ankle"], "inputs.ankle")
    output = _expect_table(top["output"], "output")
    _check_keys(output, "output", {OUTPUT_NAME}, set())
    trunk = _variable(OUTPUT_NAME, output[OUTPUT_NAME], f"output.{OUTPUT_NAME}")

    rules_t = _expect_table(top["rules"], "rules")
    _check_keys(rules_t, "rules", set(ankle.labels), set())
    trunk_labels = set(trunk.labels)
    rows = []
    for a in ankle.labels:
        row = rules_t[a]
        if not isinstance(row, (list, tuple)) or len(row) != len(hip.labels):
            raise ParameterError(
                f"rules.{a} must list {len(hip.labels)} trunk labels, one per hip set "
                f"{hip.labels}, got {row!r}"
            )
        for j, cell in enumerate(row):
            if cell not in trunk_labels:
                raise ParameterError(
                    f"rules.{a}[{j}] (hip {hip.labels[j]}): {cell!r} is not a trunk label "
                    f"{trunk.labels}"
                )
        rows.append(tuple(row))
    return FuzzyPreset(
        name=pname,
        description=desc,
        hip=hip,
        ankle=ankle,
        trunk=trunk,
        rules=tuple(rows),
        frames=dict(frames_t),
        provenance=provenance,
    )


def _provenance_value(v: Any, where: str) -> Any:
    if isinstance(v, (str, bool, int, float)):
        return v
    if isinstance(v, (list, tuple)):
        return [_provenance_value(x, f"{where}[{i}]") for i, x in enumerate(v)]
    raise ParameterError(f"{where} must be a string, number, bool or a list of them, got {type(v).__name__}")


def _provenance(obj: Any) -> dict[str, Any]:
    table = _expect_table(obj, "provenance")
    out: dict[str, Any] = {}
    for k, v in table.items():
        if not isinstance(k, str) or not k:
            raise ParameterError(f"provenance: keys must be non-empty strings, got {k!r}")
        out[k] = _provenance_value(v, f"provenance.{k}")
    return out


# ----------------------------------------------------------------------------
# Writing TOML (the subset the schema needs).
# ----------------------------------------------------------------------------

def preset_to_toml(preset: "FuzzyPreset | Mapping[str, Any] | str | os.PathLike[str]", header: str = "") -> str:
    """TOML text of a preset (anything :func:`load_preset` accepts).

    ``header``: comment lines put first (each line prefixed with ``# ``).
    Floats are written with ``repr``, so loading the text gives the same
    numbers exactly; the output is a pure function of the preset (no date).
    """
    p = load_preset(preset)
    lines = [("# " + line).rstrip() for line in header.splitlines()] if header else []
    if lines:
        lines.append("")
    lines += [f"name = {_toml_value(p.name)}", f"description = {_toml_value(p.description)}", ""]
    if p.frames:
        lines += ["[frames]"] + [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in p.frames.items()] + [""]
    for section, var in (("inputs", p.hip), ("inputs", p.ankle), ("output", p.trunk)):
        lines += [f"[{section}.{var.name}]", f"sigma = {_toml_value(var.sigma)}",
                  f"universe = {_toml_value(list(var.universe))}", "", f"[{section}.{var.name}.sets]"]
        lines += [f"{_toml_key(lab)} = {_toml_value([m1, m2])}" for lab, m1, m2 in var.sets] + [""]
    lines += ["[rules]"] + [f"{_toml_key(a)} = {_toml_value(list(row))}" for a, row in p.rule_table().items()]
    if p.provenance:
        lines += ["", "[provenance]"] + [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in p.provenance.items()]
    return "\n".join(lines) + "\n"


def write_preset(preset: "FuzzyPreset | Mapping[str, Any]", path: str | os.PathLike[str],
                 header: str = "") -> Path:
    """Write ``preset`` as TOML at ``path`` (must end in .toml), atomically
    (temporary file, then rename); return the path. A bad path raises
    :class:`~t2biped.errors.PathError` naming it."""

    target = check_output_path(path, "preset file")
    if target.suffix.lower() != ".toml":
        raise ParameterError(f"preset file must end in .toml, got {target.name!r}")
    return atomic_write(target, preset_to_toml(preset, header), what="preset file")


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        import tomllib  # Python >= 3.11
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10 only
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(
                f"reading the TOML preset {path} on Python < 3.11 needs the 'tomli' "
                "package (pip install tomli); alternatively give a JSON preset or a dict"
            ) from exc
    text = _read_limited(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: invalid TOML: {exc}") from exc
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise ParameterError(f"{path}: nested too deep to be a preset") from None


def _read_limited(path: Path) -> str:
    """The text of a preset file, refused (ParameterError naming it) if it is
    larger than :data:`MAX_PRESET_BYTES`, not UTF-8, or nested deeper than
    :data:`MAX_PRESET_DEPTH`."""
    with open(path, "rb") as fh:
        raw = fh.read(MAX_PRESET_BYTES + 1)
    if len(raw) > MAX_PRESET_BYTES:
        raise ParameterError(f"{path}: larger than {MAX_PRESET_BYTES} bytes, too large to be a preset")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not UTF-8 text ({exc})") from None
    depth = nesting_depth(text)
    if depth > MAX_PRESET_DEPTH:
        raise ParameterError(f"{path}: nested {depth} deep (arrays or tables), more than a preset's "
                             f"{MAX_PRESET_DEPTH}")
    return text


def available_presets() -> list[str]:
    """Names of the presets shipped with the package."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_preset(source: str | os.PathLike[str] | Mapping[str, Any] | FuzzyPreset) -> FuzzyPreset:
    """Load a preset from a shipped name, a file path (.toml/.json) or a dict.

    A string without a path separator or suffix is looked up among the
    shipped presets (:func:`available_presets`); anything else is a path.
    """
    if isinstance(source, FuzzyPreset):
        return source
    if isinstance(source, Mapping):
        return preset_from_dict(source)
    if not isinstance(source, (str, os.PathLike)):
        raise ParameterError(f"preset must be a name, a path or a dict, got {type(source).__name__}")
    text = os.fspath(source)
    is_name = isinstance(source, str) and os.sep not in text and "/" not in text and not Path(text).suffix
    path = PRESET_DIR / f"{text}.toml" if is_name else Path(text)
    if not path.exists():
        if is_name:
            raise ParameterError(f"unknown preset {text!r}; shipped presets: {available_presets()}")
        raise ParameterError(f"preset file not found: {path}")
    # stat before open: a FIFO would block the read forever.
    path = check_input_file(path, "preset file", ParameterError)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        data = _read_toml(path)
    elif suffix == ".json":
        try:
            data = json.loads(_read_limited(path))
        except json.JSONDecodeError as exc:
            raise ParameterError(f"{path}: invalid JSON: {exc}") from exc
    else:
        raise ParameterError(f"preset file must end in .toml or .json, got {path.name!r}")
    try:
        return preset_from_dict(data, name=path.stem)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from exc

r"""Tuning parameters: a flat vector theta <-> a fuzzy preset, with bounds.

A :class:`ParamSpace` is built on a *template* preset (default: the shipped
``calibrated`` one, in our stance-ankle frames). The template fixes
everything theta does not hold: labels, rule table, sigmas, universes,
frames. Every set is written as a centre c and a width w of its uncertain
mean, :math:`[m_1, m_2] = [c - w/2,\ c + w/2]`, i.e. :math:`c = (m_1 +
m_2)/2`, :math:`w = m_2 - m_1`.

Layout of theta (units in brackets), in this order:

1. ``trunk.c.<label>`` for the output sets, in file order: the consequent
   centres (m). Bounds: the template's trunk universe [lo, hi].
2. only with ``input_centres=True``: ``hip.c.<label>`` then
   ``ankle.c.<label>`` (m), bounds: the template's hip / ankle universe.
3. only for ``kind="t2"``, the uncertain-mean widths:

   * ``widths="shared"`` (default): one dimensionless scale per variable,
     ``hip.w``, ``ankle.w``, ``trunk.w``, multiplying the template's widths,
     :math:`w_i = s_v\, w_i^{\mathrm{template}}` (the template's relative
     pattern, e.g. the paper's narrower edge sets, is kept). Bounds
     :math:`[0, s_{max}]`, ``max_width_scale`` = 4 by default (the paper's
     0.002 m widths up to 0.008 m, below one sigma). 3 entries instead of
     21, which DE's population (a multiple of the dimension) makes cheap.
   * ``widths="per_set"``: one absolute width per set, ``hip.w.<label>``
     ..., (m), bounds :math:`[0, k\,\sigma_v]` with ``max_width_sigmas`` = k
     = 1 by default (a plateau wider than one std makes the set nearly
     flat over its neighbours' centres).

   For ``kind="t1"`` no width is tuned: :class:`~t2biped.fuzzy.T1FLC` uses
   only each set's mid mean :math:`(m_1 + m_2)/2` (and sigma); the widths do
   not enter its output. The decoded preset gets w = 0 (m1 = m2) so that
   the file written for a type-1 controller is honestly type-1.

Ordering (``monotone=True``, default): Table 2's labels are ordered (ES <
US < ... < EB, US < VS < ... < UB); decoding sorts each variable's centres
ascending, so any theta in the box gives an ordered rule base (the map is
many-to-one outside the ordered cone; DE's box needs no constraint). The
template and every preset encoded must then be non-decreasing in file
order (checked).

Entries outside the bounds are not clipped by :meth:`ParamSpace.decode`
(a width < 0 raises ParameterError): bounds are the optimizer's box.
The shipped ``paper`` and ``calibrated`` presets lie inside the default
bounds of spaces built on them (tested), so either can seed a population.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, Mapping, Sequence

import numpy as np

from t2biped.errors import ParameterError, ShapeError
from t2biped.fuzzy.preset import FuzzyPreset, Variable, load_preset

__all__ = ["ParamSpace", "KINDS", "WIDTH_MODES", "VARIABLES"]

KINDS: tuple[str, ...] = ("t1", "t2")
WIDTH_MODES: tuple[str, ...] = ("shared", "per_set")
#: Variables in the order their widths appear in theta.
VARIABLES: tuple[str, ...] = ("hip", "ankle", "trunk")


def _centres(var: Variable) -> np.ndarray:
    return np.array([0.5 * (m1 + m2) for _, m1, m2 in var.sets])


def _widths(var: Variable) -> np.ndarray:
    return np.array([m2 - m1 for _, m1, m2 in var.sets])


@dataclass(frozen=True)
class ParamSpace:
    """theta <-> preset mapping on a template preset (see module docstring).

    Parameters
    ----------
    template:
        A preset or anything :func:`~t2biped.fuzzy.load_preset` accepts
        (default ``"calibrated"``).
    kind:
        ``"t2"`` (widths tuned) or ``"t1"`` (no widths; decoded widths 0).
    widths:
        ``"shared"`` (one scale per variable) or ``"per_set"``.
    input_centres:
        Also tune the hip and ankle set centres.
    monotone:
        Sort each variable's decoded centres ascending.
    max_width_scale:
        Upper bound of a shared width scale (dimensionless, > 0).
    max_width_sigmas:
        Upper bound of a per-set width, in units of the variable's sigma (> 0).
    centre_bounds:
        Optional ``{variable: (lo, hi)}`` (m) replacing the universe as the
        bounds of that variable's centres.
    """

    template: Any = "calibrated"
    kind: Literal["t1", "t2"] = "t2"
    widths: Literal["shared", "per_set"] = "shared"
    input_centres: bool = False
    monotone: bool = True
    max_width_scale: float = 4.0
    max_width_sigmas: float = 1.0
    centre_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "template", load_preset(self.template))
        if self.kind not in KINDS:
            raise ParameterError(f"ParamSpace.kind must be one of {KINDS}, got {self.kind!r}")
        if self.widths not in WIDTH_MODES:
            raise ParameterError(f"ParamSpace.widths must be one of {WIDTH_MODES}, got {self.widths!r}")
        for name in ("input_centres", "monotone"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"ParamSpace.{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("max_width_scale", "max_width_sigmas"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
                raise ParameterError(f"ParamSpace.{name} must be a finite number > 0, got {v!r}")
        cb = dict(self.centre_bounds)
        for var, lohi in cb.items():
            if var not in VARIABLES:
                raise ParameterError(f"ParamSpace.centre_bounds: unknown variable {var!r} (have {VARIABLES})")
            try:
                lo, hi = (float(x) for x in lohi)
            except (TypeError, ValueError):
                raise ParameterError(f"ParamSpace.centre_bounds[{var!r}] must be (lo, hi), got {lohi!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ParameterError(f"ParamSpace.centre_bounds[{var!r}] must be finite with lo < hi, "
                                     f"got {lohi!r}")
            cb[var] = (lo, hi)
        object.__setattr__(self, "centre_bounds", cb)
        t = self.template
        if self.kind == "t2" and self.widths == "shared":
            for var in VARIABLES:
                if not np.any(_widths(getattr(t, var)) > 0):
                    raise ParameterError(
                        f"ParamSpace: the template's {var} sets all have zero width, so a shared width "
                        f"scale has nothing to scale; use widths='per_set'")
        if self.monotone:
            for var in self._centre_variables:
                if np.any(np.diff(_centres(getattr(t, var))) < 0):
                    raise ParameterError(
                        f"ParamSpace: the template's {var} centres are not non-decreasing in file order "
                        f"{getattr(t, var).labels}; use monotone=False")
        theta0 = self.encode(t)
        lo, hi = self.bounds.T
        bad = [f"{n}={v!r} not in [{a!r}, {b!r}]" for n, v, a, b in zip(self.names, theta0, lo, hi)
               if not a <= v <= b]
        if bad:
            raise ParameterError("ParamSpace: the template lies outside the bounds: " + "; ".join(bad))

    # -- layout -------------------------------------------------------------
    @property
    def _centre_variables(self) -> tuple[str, ...]:
        return ("trunk", "hip", "ankle") if self.input_centres else ("trunk",)

    @property
    def _width_variables(self) -> tuple[str, ...]:
        return VARIABLES if self.kind == "t2" else ()

    @property
    def names(self) -> list[str]:
        """Name of every entry of theta, in order (see module docstring)."""
        t = self.template
        out = [f"{var}.c.{lab}" for var in self._centre_variables for lab in getattr(t, var).labels]
        for var in self._width_variables:
            if self.widths == "shared":
                out.append(f"{var}.w")
            else:
                out += [f"{var}.w.{lab}" for lab in getattr(t, var).labels]
        return out

    @property
    def size(self) -> int:
        """Length of theta."""
        return len(self.names)

    @property
    def bounds(self) -> np.ndarray:
        """(size, 2) array of [lower, upper] per entry (m, or dimensionless scales)."""
        t = self.template
        rows: list[tuple[float, float]] = []
        for var in self._centre_variables:
            v = getattr(t, var)
            rows += [self.centre_bounds.get(var, v.universe)] * len(v.sets)
        for var in self._width_variables:
            v = getattr(t, var)
            if self.widths == "shared":
                rows.append((0.0, float(self.max_width_scale)))
            else:
                rows += [(0.0, float(self.max_width_sigmas * v.sigma))] * len(v.sets)
        return np.array(rows, dtype=float).reshape(-1, 2)

    def describe(self) -> dict[str, Any]:
        """Plain-data description of the layout (for provenance records)."""
        return {"kind": self.kind, "widths": self.widths, "input_centres": self.input_centres,
                "monotone": self.monotone, "template": self.template.name, "names": self.names,
                "lower": self.bounds[:, 0].tolist(), "upper": self.bounds[:, 1].tolist()}

    # -- mapping ------------------------------------------------------------
    def encode(self, preset: Any) -> np.ndarray:
        """theta of ``preset`` (same labels and rules as the template).

        For ``kind="t1"`` only the centres are read. ``widths="shared"``
        needs the preset's widths proportional to the template's per variable
        (relative tolerance 1e-9), else ParameterError.
        """
        p = load_preset(preset)
        self._check_structure(p)
        parts: list[np.ndarray] = []
        for var in self._centre_variables:
            c = _centres(getattr(p, var))
            if self.monotone and np.any(np.diff(c) < 0):
                raise ParameterError(f"{p.name}: {var} centres are not non-decreasing in file order "
                                     f"(monotone space)")
            parts.append(c)
        for var in self._width_variables:
            w = _widths(getattr(p, var))
            if self.widths == "per_set":
                parts.append(w)
                continue
            w0 = _widths(getattr(self.template, var))
            s = float(w.sum() / w0.sum())
            if not np.allclose(w, s * w0, rtol=1e-9, atol=1e-15):
                raise ParameterError(f"{p.name}: {var} widths {w.tolist()} are not a common multiple of the "
                                     f"template's {w0.tolist()}; use widths='per_set'")
            parts.append(np.array([s]))
        return np.concatenate(parts) if parts else np.zeros(0)

    def decode(self, theta: Sequence[float] | np.ndarray, name: str | None = None,
               description: str | None = None) -> FuzzyPreset:
        """The preset of ``theta``: the template with the entries of theta.

        ``name``/``description`` default to the template's. Raises
        ShapeError for a wrong length, ParameterError for a non-finite entry
        or a negative width.
        """
        th = np.asarray(theta, dtype=float)
        if th.shape != (self.size,):
            raise ShapeError(f"theta must have shape ({self.size},) for this ParamSpace ({self.names}), "
                             f"got {th.shape}")
        if not np.all(np.isfinite(th)):
            bad = [n for n, v in zip(self.names, th) if not np.isfinite(v)]
            raise ParameterError(f"theta has non-finite entries: {bad}")
        t = self.template
        centres = {var: _centres(getattr(t, var)) for var in VARIABLES}
        widths = {var: _widths(getattr(t, var)) for var in VARIABLES}
        i = 0
        for var in self._centre_variables:
            n = len(getattr(t, var).sets)
            c = th[i:i + n].copy()
            centres[var] = np.sort(c) if self.monotone else c
            i += n
        for var in self._width_variables:
            if self.widths == "shared":
                widths[var] = th[i] * widths[var]
                i += 1
            else:
                n = len(getattr(t, var).sets)
                widths[var] = th[i:i + n].copy()
                i += n
        if self.kind == "t1":
            widths = {var: np.zeros_like(w) for var, w in widths.items()}
        variables = {}
        for var in VARIABLES:
            if np.any(widths[var] < 0):
                bad = [lab for lab, w in zip(getattr(t, var).labels, widths[var]) if w < 0]
                raise ParameterError(f"theta gives negative widths to the {var} sets {bad}")
            v = getattr(t, var)
            half = 0.5 * widths[var]
            sets = tuple((lab, float(c - h), float(c + h)) for lab, c, h in zip(v.labels, centres[var], half))
            variables[var] = Variable(name=v.name, sigma=v.sigma, universe=v.universe, sets=sets)
        return FuzzyPreset(name=t.name if name is None else name,
                           description=t.description if description is None else description,
                           hip=variables["hip"], ankle=variables["ankle"], trunk=variables["trunk"],
                           rules=t.rules, frames=dict(t.frames))

    def _check_structure(self, p: FuzzyPreset) -> None:
        t = self.template
        for var in VARIABLES:
            if getattr(p, var).labels != getattr(t, var).labels:
                raise ParameterError(f"{p.name}: {var} labels {getattr(p, var).labels} differ from the "
                                     f"template's {getattr(t, var).labels}")
        if p.rules != t.rules:
            raise ParameterError(f"{p.name}: its rule table differs from the template's ({t.name})")

"""The one table of names (issue 20): a plant, estimator, controller or gait name is compared
in ``t2biped.loop.registry`` and nowhere else, and every factory the registry names exists."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

import t2biped
from t2biped.loop import registry
from t2biped.loop.registry import CONTROLLER_KINDS, ESTIMATOR_KINDS, GAIT_KINDS, PLANT_KINDS, resolve

SRC = Path(t2biped.__file__).resolve().parent
NAMES = set(PLANT_KINDS) | set(ESTIMATOR_KINDS) | set(CONTROLLER_KINDS) | set(GAIT_KINDS)
#: Fuzzy preset names share words with the gaits ("paper"); a comparison of a preset is not one of a kind.
PRESET_WORDS = ("preset",)


def _literals(node: ast.AST) -> list[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [s for e in node.elts for s in _literals(e)]
    return []


def name_comparisons(source: str) -> list[tuple[int, str]]:
    """(line, text) of every ``==``/``!=``/``in``/``not in`` against a registered name, and every
    ``match`` case on one, except comparisons of a fuzzy preset."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            if not any(isinstance(op, (ast.Eq, ast.NotEq, ast.In, ast.NotIn)) for op in node.ops):
                continue
            text = ast.unparse(node)
            hits = [s for o in operands for s in _literals(o) if s in NAMES]
            if hits and not any(w in text for w in PRESET_WORDS):
                found.append((node.lineno, text))
        elif isinstance(node, ast.match_case) and isinstance(node.pattern, ast.MatchValue):
            if set(_literals(node.pattern.value)) & NAMES:
                found.append((node.pattern.lineno, ast.unparse(node.pattern)))
    return found


def test_the_detector_finds_what_it_looks_for():
    sample = ('if config.plant == "rigid": pass\n'
              'ok = estimator in ("srukf", "ukf")\n'
              'if preset.name == "paper": pass\n'
              'if kind.tip_is_fall: pass\n'
              'match gait:\n    case "preview":\n        pass\n')
    assert [line for line, _ in name_comparisons(sample)] == [1, 2, 6]


def test_no_name_is_compared_outside_the_registry():
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        if path == Path(registry.__file__).resolve():
            continue
        for line, text in name_comparisons(path.read_text(encoding="utf-8")):
            offenders.append(f"{path.relative_to(SRC)}:{line}: {text}")
    assert not offenders, "names compared outside t2biped.loop.registry:\n" + "\n".join(offenders)


def _factories():
    for table in (PLANT_KINDS, ESTIMATOR_KINDS, CONTROLLER_KINDS, GAIT_KINDS):
        for name, kind in table.items():
            for field in ("factory", "walk_factory", "batch_factory", "flc", "runner", "calibrate", "report",
                          "grid", "gait"):
                path = getattr(kind, field, None)
                if path is not None:
                    yield f"{type(kind).__name__}[{name}].{field}", path


@pytest.mark.parametrize("where, path", list(_factories()), ids=[w for w, _ in _factories()])
def test_every_factory_the_registry_names_exists(where, path):
    obj = resolve(path)
    assert callable(obj), f"{where} = {path!r} is not callable"


def test_estimator_factories_share_one_signature():
    """The loop calls them alike (``t2biped.loop.build.make_estimator``, ``make_batch_estimator``,
    ``t2biped.walk.sensing.make_walk_estimator``): the same leading parameters for every kind."""
    for field, head in (("factory", ["config", "process", "Q", "R", "x0", "P0", "seed"]),
                        ("batch_factory", ["process", "Q", "R", "x0", "P0", "n_runs"]),
                        ("walk_factory", ["name", "R", "x0", "P0", "T", "accel_std", "q_variance", "seed"])):
        for name, kind in ESTIMATOR_KINDS.items():
            path = getattr(kind, field)
            if path is not None:
                params = list(inspect.signature(resolve(path)).parameters)[:len(head)]
                assert params == head, f"{name}.{field} {path}: {params}"


def test_capabilities_agree_with_the_factories():
    assert {n for n, k in ESTIMATOR_KINDS.items() if k.batched} == {"srukf", "ukf", "ekf"}
    assert all(k.filters == (k.factory is not None or k.name == "joint-kf") for k in ESTIMATOR_KINDS.values())
    assert {n for n, k in CONTROLLER_KINDS.items() if k.fuzzy} == {"t1flc", "t2flc"}
    assert {n for n, k in CONTROLLER_KINDS.items() if k.pid} == {"pid"}
    assert [n for n, k in GAIT_KINDS.items() if k.walk_loop] == ["preview"]
    for kind in GAIT_KINDS.values():
        assert kind.plant in PLANT_KINDS and set(kind.grid_readings) <= set(kind.readings)

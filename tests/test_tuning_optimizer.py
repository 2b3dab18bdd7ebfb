"""Differential evolution wrapper: optimum, budget, determinism, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from t2biped.errors import ParameterError, PathError
from t2biped.tuning.optimizer import Progress, load_checkpoint, optimize, plan_budget
from t2biped.tuning.parallel import JoblibMap

SHIFT = np.array([0.3, -1.2, 2.0, 0.7])
BOUNDS = [(-5.0, 5.0)] * 4


def shifted_sphere(x):
    return float(np.sum((np.asarray(x) - SHIFT) ** 2))


def rosenbrock(x):
    x = np.asarray(x)
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))


class CountingMap:
    """An order-keeping map that records how many items each call gets."""

    def __init__(self):
        self.calls = []

    def __call__(self, func, xs):
        xs = list(xs)
        self.calls.append(len(xs))
        return [func(x) for x in xs]


def test_plan_budget():
    assert plan_budget(1000, 4, 10) == (40, 24, 1000)
    assert plan_budget(1039, 4, 10) == (40, 24, 1000)
    assert plan_budget(80, 4, 10) == (40, 1, 80)
    assert plan_budget(20, 1, 2) == (5, 3, 20)     # scipy's minimum of 5 members
    with pytest.raises(ParameterError, match=r"budget 79 is too small.*at least 80"):
        plan_budget(79, 4, 10)


def test_finds_the_shifted_sphere_and_spends_exactly_its_budget():
    m = CountingMap()
    res = optimize(shifted_sphere, BOUNDS, budget=4000, seed=1, workers=m)
    np.testing.assert_allclose(res.x, SHIFT, atol=1e-4)
    assert res.fun < 1e-7
    assert res.nfev == 4000 == sum(m.calls)
    assert m.calls == [40] * 100                   # one map call per population
    assert res.done and res.generation == res.generations == 99
    assert res.fun == shifted_sphere(res.x) == res.energies[0]
    assert np.all(np.diff(res.history) <= 0)       # the best never gets worse


def test_finds_the_rosenbrock_minimum():
    res = optimize(rosenbrock, [(-2.0, 2.0)] * 3, budget=9000, seed=3, popsize=15)
    np.testing.assert_allclose(res.x, 1.0, atol=2e-3)


def test_same_seed_same_result_also_in_parallel():
    a = optimize(shifted_sphere, BOUNDS, budget=400, seed=7)
    b = optimize(shifted_sphere, BOUNDS, budget=400, seed=7)
    c = optimize(shifted_sphere, BOUNDS, budget=400, seed=7, workers=JoblibMap(2))
    d = optimize(shifted_sphere, BOUNDS, budget=400, seed=8)
    for other in (b, c):
        np.testing.assert_array_equal(other.population, a.population)
        np.testing.assert_array_equal(other.energies, a.energies)
        assert other.history == a.history
    assert not np.array_equal(d.population, a.population)


def test_resume_equals_uninterrupted(tmp_path):
    full = optimize(rosenbrock, [(-2.0, 2.0)] * 3, budget=600, seed=11, mutation=(0.5, 1.0))
    ckpt = tmp_path / "de.json"
    part = optimize(rosenbrock, [(-2.0, 2.0)] * 3, budget=600, seed=11, checkpoint=ckpt, stop_after=4)
    assert part.generation == 4 and not part.done
    data = load_checkpoint(ckpt)
    assert data["generation"] == 4 and data["nfev"] == 5 * 30
    assert data["best_fun"] == part.fun and len(data["population"]) == 30
    # Two more stints, each resumed from the file, to the end.
    optimize(rosenbrock, [(-2.0, 2.0)] * 3, budget=600, seed=11, checkpoint=ckpt, stop_after=7)
    res = optimize(rosenbrock, [(-2.0, 2.0)] * 3, budget=600, seed=11, checkpoint=ckpt)
    assert res.done and res.generation == full.generation == 19
    np.testing.assert_array_equal(res.population, full.population)
    np.testing.assert_array_equal(res.energies, full.energies)
    assert res.history == full.history and res.nfev == full.nfev == 600
    # Resuming a finished run evaluates nothing more.
    calls = []
    again = optimize(lambda x: calls.append(1) or rosenbrock(x), [(-2.0, 2.0)] * 3, budget=600, seed=11,
                     checkpoint=ckpt)
    assert calls == [] and again.fun == full.fun
    # resume=False starts afresh and gives the uninterrupted run too.
    fresh = optimize(rosenbrock, [(-2.0, 2.0)] * 3, budget=600, seed=11, checkpoint=ckpt, resume=False)
    np.testing.assert_array_equal(fresh.population, full.population)


def test_checkpoint_is_atomic_json_and_rejects_other_settings(tmp_path):
    ckpt = tmp_path / "de.json"
    optimize(shifted_sphere, BOUNDS, budget=200, seed=0, checkpoint=ckpt, stop_after=1)
    assert [p.name for p in tmp_path.iterdir()] == ["de.json"]   # no temporary left behind
    data = json.loads(ckpt.read_text())
    assert data["format"] == "t2biped-de-checkpoint"
    np.testing.assert_allclose(np.array(data["population_theta"]),
                               -5 + 10 * np.array(data["population"]), atol=1e-12)
    with pytest.raises(ParameterError, match=r"other settings \(budget, generations\)"):
        optimize(shifted_sphere, BOUNDS, budget=400, seed=0, checkpoint=ckpt)
    with pytest.raises(ParameterError, match=r"other settings \(seed\)"):
        optimize(shifted_sphere, BOUNDS, budget=200, seed=1, checkpoint=ckpt)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ParameterError, match=r"bad\.json: not a DE checkpoint"):
        optimize(shifted_sphere, BOUNDS, budget=200, checkpoint=bad)
    other = tmp_path / "other.json"
    other.write_text('{"format": "something"}')
    with pytest.raises(ParameterError, match=r"other\.json: not a DE checkpoint"):
        load_checkpoint(other)
    with pytest.raises(PathError, match="is a directory"):
        optimize(shifted_sphere, BOUNDS, budget=200, checkpoint=tmp_path)


def test_progress_callback_and_tqdm(capsys):
    seen: list[Progress] = []
    res = optimize(shifted_sphere, BOUNDS, budget=200, seed=2, progress=seen.append)
    assert [p.generation for p in seen] == [1, 2, 3, 4]
    assert [p.nfev for p in seen] == [80, 120, 160, 200]
    assert seen[-1].best_fun == res.fun and all(p.nfev_total == 200 for p in seen)
    optimize(shifted_sphere, BOUNDS, budget=200, seed=2, progress=True)
    err = capsys.readouterr().err
    assert "200/200" in err and "best=" in err


def test_x0_enters_the_population():
    x0 = [0.3, -1.2, 2.0, 0.7]
    res = optimize(shifted_sphere, BOUNDS, budget=80, seed=0, x0=x0)
    assert res.fun < 1e-25          # x0 itself, to the rounding of scipy's [0, 1] scaling


@pytest.mark.parametrize("kwargs, message", [
    ({"bounds": [(0, 1, 2)]}, r"bounds must have shape \(D, 2\)"),
    ({"bounds": [(1.0, 0.0), (0, 1)]}, r"lower < upper; entries \[0\]"),
    ({"bounds": [(0, np.inf)]}, r"bounds must be finite"),
    ({"budget": 0}, r"budget must be an integer >= 1"),
    ({"budget": 10.5}, r"budget must be an integer"),
    ({"budget": 50}, r"budget 50 is too small"),
    ({"seed": -1}, r"seed must be an integer >= 0"),
    ({"popsize": 0}, r"popsize must be an integer >= 1"),
    ({"strategy": "best3bin"}, r"strategy must be one of"),
    ({"mutation": 3.0}, r"mutation must lie in \[0, 2\]"),
    ({"mutation": (1.0, 0.5)}, r"mutation dither"),
    ({"recombination": 1.5}, r"recombination must lie in \[0, 1\]"),
    ({"init": "sobol"}, r"init='sobol'"),
    ({"x0": [0.0, 0.0]}, r"x0 must have shape \(4,\)"),
    ({"x0": [9.0, 0.0, 0.0, 0.0]}, r"x0 lies outside the bounds at entries \[0\]"),
    ({"workers": 4}, r"workers must be 1 or a map callable"),
    ({"stop_after": 0}, r"stop_after must be an integer >= 1"),
    ({"progress": "yes"}, r"progress must be"),
    ({"func": 3}, r"func must be callable"),
])
def test_bad_inputs_name_the_argument(kwargs, message):
    args = {"func": shifted_sphere, "bounds": BOUNDS, "budget": 200} | kwargs
    func = args.pop("func")
    bounds = args.pop("bounds")
    budget = args.pop("budget")
    with pytest.raises(ParameterError, match=message):
        optimize(func, bounds, budget, **args)

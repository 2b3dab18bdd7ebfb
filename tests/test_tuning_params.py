"""theta <-> preset mapping of the tuner."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from t2biped.errors import ParameterError, ShapeError
from t2biped.fuzzy import T1FLC, T2FLC, load_preset
from t2biped.tuning.params import ParamSpace

SPACES = [dict(kind=k, widths=w, input_centres=i)
          for k, w, i in itertools.product(("t1", "t2"), ("shared", "per_set"), (False, True))]


def _sets(preset):
    return {var: [(lab, m1, m2) for lab, m1, m2 in getattr(preset, var).sets] for var in ("hip", "ankle", "trunk")}


def _assert_same_sets(a, b, atol=1e-15):
    sa, sb = _sets(a), _sets(b)
    for var in sa:
        assert [s[0] for s in sa[var]] == [s[0] for s in sb[var]]
        np.testing.assert_allclose([s[1:] for s in sa[var]], [s[1:] for s in sb[var]], rtol=0, atol=atol)
    for var in ("hip", "ankle", "trunk"):
        assert getattr(a, var).sigma == getattr(b, var).sigma
        assert getattr(a, var).universe == getattr(b, var).universe
    assert a.rules == b.rules


def test_layout_sizes_and_names():
    # calibrated: 7 hip, 5 ankle, 9 trunk sets.
    expected = {("t1", "shared", False): 9, ("t1", "per_set", True): 9 + 12,
                ("t2", "shared", False): 9 + 3, ("t2", "per_set", False): 9 + 21,
                ("t2", "shared", True): 21 + 3, ("t2", "per_set", True): 21 + 21}
    for (kind, widths, inputs), n in expected.items():
        space = ParamSpace("calibrated", kind=kind, widths=widths, input_centres=inputs)
        assert space.size == n == len(space.names) == space.bounds.shape[0]
    space = ParamSpace()
    assert space.names[:2] == ["trunk.c.ES", "trunk.c.US"]
    assert space.names[-3:] == ["hip.w", "ankle.w", "trunk.w"]


@pytest.mark.parametrize("template", ["paper", "calibrated"])
@pytest.mark.parametrize("options", SPACES, ids=lambda o: "-".join(str(v) for v in o.values()))
def test_t2_round_trip_preset_theta_preset(template, options):
    preset = load_preset(template)
    space = ParamSpace(template, **options)
    theta = space.encode(preset)
    back = space.decode(theta)
    if options["kind"] == "t2":
        _assert_same_sets(back, preset)
        h = np.linspace(*preset.hip.universe, 13)
        a = np.linspace(*preset.ankle.universe, 13)
        np.testing.assert_allclose(T2FLC(back)(h[:, None], a[None]), T2FLC(preset)(h[:, None], a[None]),
                                   rtol=0, atol=1e-12)
    else:
        # T1: same centres, zero widths, the same type-1 controller.
        for var in ("hip", "ankle", "trunk"):
            for (_, m1, m2), (_, n1, n2) in zip(getattr(back, var).sets, getattr(preset, var).sets):
                assert m1 == m2
                assert m1 == pytest.approx(0.5 * (n1 + n2), abs=1e-15)
        h = np.linspace(*preset.hip.universe, 13)
        a = np.linspace(*preset.ankle.universe, 13)
        np.testing.assert_allclose(T1FLC(back)(h[:, None], a[None]), T1FLC(preset)(h[:, None], a[None]),
                                   rtol=0, atol=1e-12)
    np.testing.assert_allclose(space.encode(back), theta, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("template", ["paper", "calibrated"])
def test_bounds_contain_the_shipped_presets(template):
    preset = load_preset(template)
    for options in SPACES:
        space = ParamSpace(template, **options)
        theta = space.encode(preset)
        lo, hi = space.bounds.T
        assert np.all(lo <= theta) and np.all(theta <= hi), options
        assert np.all(lo < hi)


def test_calibrated_theta_values():
    space = ParamSpace("calibrated", kind="t2", widths="shared")
    theta = space.encode(load_preset("calibrated"))
    # ES = [-0.021144334229, -0.019144334229] in the shipped file.
    assert theta[0] == pytest.approx(-0.020144334229, abs=1e-15)
    assert theta[-3:] == pytest.approx([1.0, 1.0, 1.0], abs=1e-12)
    per_set = ParamSpace("calibrated", kind="t2", widths="per_set").encode("calibrated")
    assert per_set[9:16] == pytest.approx([0.002] * 7, abs=1e-15)          # hip widths
    assert per_set[16:21] == pytest.approx([0.002, 0.004, 0.004, 0.004, 0.002], abs=1e-15)  # ankle
    b = space.bounds
    assert tuple(b[0]) == (-0.0385, 0.0815)                                 # trunk universe
    assert tuple(b[-1]) == (0.0, 4.0)
    assert tuple(ParamSpace("calibrated", widths="per_set").bounds[-1]) == (0.0, 0.01)  # trunk sigma


def test_decode_applies_theta_and_sorts():
    space = ParamSpace("calibrated", kind="t2", widths="shared")
    theta = space.encode("calibrated")
    theta[:9] = np.linspace(0.03, -0.01, 9)        # descending: monotone sorts it
    theta[-1] = 2.0                                 # double the trunk widths
    p = space.decode(theta, name="tuned", description="test")
    assert p.name == "tuned" and p.description == "test"
    c = [0.5 * (m1 + m2) for _, m1, m2 in p.trunk.sets]
    np.testing.assert_allclose(c, np.linspace(-0.01, 0.03, 9), atol=1e-15)
    np.testing.assert_allclose([m2 - m1 for _, m1, m2 in p.trunk.sets], 0.004, atol=1e-15)
    # Scale 1 on the hip: the template's sets (to rounding of c -+ w/2).
    np.testing.assert_allclose([s[1:] for s in p.hip.sets],
                               [s[1:] for s in load_preset("calibrated").hip.sets], rtol=0, atol=1e-15)
    unsorted = ParamSpace("calibrated", monotone=False).decode(theta)
    c = [0.5 * (m1 + m2) for _, m1, m2 in unsorted.trunk.sets]
    np.testing.assert_allclose(c, np.linspace(0.03, -0.01, 9), atol=1e-15)


def test_bad_inputs():
    space = ParamSpace()
    with pytest.raises(ShapeError, match=r"theta must have shape \(12,\)"):
        space.decode(np.zeros(5))
    theta = space.encode("calibrated")
    theta[3] = np.nan
    with pytest.raises(ParameterError, match=r"non-finite entries: \['trunk.c.S'\]"):
        space.decode(theta)
    theta = space.encode("calibrated")
    theta[-2] = -1.0
    with pytest.raises(ParameterError, match="negative widths to the ankle sets"):
        space.decode(theta)
    with pytest.raises(ParameterError, match="kind must be one of"):
        ParamSpace(kind="t3")
    with pytest.raises(ParameterError, match="widths must be one of"):
        ParamSpace(widths="global")
    with pytest.raises(ParameterError, match="max_width_scale must be"):
        ParamSpace(max_width_scale=0)
    with pytest.raises(ParameterError, match=r"centre_bounds: unknown variable 'knee'"):
        ParamSpace(centre_bounds={"knee": (0, 1)})
    with pytest.raises(ParameterError, match=r"template lies outside the bounds: trunk.c.ES"):
        ParamSpace(centre_bounds={"trunk": (0.0, 0.1)})
    # A T1 template (zero widths) cannot be scaled.
    t1 = ParamSpace("calibrated", kind="t1").decode(ParamSpace("calibrated", kind="t1").encode("calibrated"))
    with pytest.raises(ParameterError, match="zero width.*per_set"):
        ParamSpace(t1, kind="t2", widths="shared")
    ParamSpace(t1, kind="t2", widths="per_set")
    # Different rule table or labels.
    d = load_preset("calibrated").to_dict()
    d["rules"]["M"][3] = "EB"
    with pytest.raises(ParameterError, match="rule table differs"):
        space.encode(d)
    # Widths not proportional to the template's in shared mode.
    d = load_preset("calibrated").to_dict()
    d["inputs"]["hip"]["sets"]["US"] = [-0.0315, -0.0285]
    with pytest.raises(ParameterError, match="hip widths .* not a common multiple"):
        space.encode(d)
    ParamSpace(widths="per_set").encode(d)

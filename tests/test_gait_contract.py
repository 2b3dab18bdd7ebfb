"""The gait contract, checked on every registered gait (``GAIT_KINDS``) against independent truth.

Each gait is planned once from a short configuration (:data:`SHORT`: two
steps, so every kind of phase and an exchange occur) and its plan checked
(and again, but for the hand-written phases, from a second one,
:data:`VARIANTS`):

* the phases tile [t0, tN] with no gap or overlap, agree sample by sample
  with ``contacts`` and ``phase``, and are the sequence written out by hand
  from the settings (:data:`EXPECTED_PHASES`);
* ``qd`` and ``qdd`` agree with central finite differences of ``q`` and
  ``qd`` within a phase, to the central difference's own error bound
  h^2 / 6 max|f'''| (f''' estimated from the third differences of the
  differentiated array itself), doubled;
* every foot in contact is on the floor, flat and still by Pinocchio's
  forward kinematics of q and qd (stance-rooted model), and ``support`` is
  the hull of the contact soles' heel and toe frames, in the plan's support
  frame;
* in single support the swing sole is above the floor, except at
  lift-off (the phase's first sample) and a touch-down that ends the plan,
  where it is on it;
* the planned multibody ZMP (:func:`t2biped.robot.zmp.zmp` of q, qd, qdd)
  lies inside ``support`` wherever the gait promises it
  (:meth:`Gait.zmp_in_support`); the paper's step promises nothing, and
  what it does is measured against its docstring.

The checks are functions; :func:`test_the_checks_catch_a_broken_plan` feeds
them corrupted plans, so none of them can pass by construction.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from t2biped.errors import ParameterError
from t2biped.gaits.base import PHASE_KINDS, Gait, Phase, Plan, phases_of
from t2biped.gaits.paper_step import GaitParams
from t2biped.gaits.preview import PreviewGaitParams
from t2biped.loop.config import SimConfig
from t2biped.loop.registry import GAIT_KINDS, gait_kind, resolve
from t2biped.robot.model import landmarks, stance_model
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.robot.zmp import zmp

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

P = DEFAULT_PARAMS
KINDS = list(GAIT_KINDS)
#: A short configuration of every registered gait (two steps: each phase kind and an exchange).
SHORT = {
    "paper": GaitParams(steps=2),
    "preview": PreviewGaitParams(steps=2, initial_standing=0.5, final_standing=0.5),
}
#: A second configuration of every registered gait, away from the defaults: the checks
#: but the hand-written phases. The paper's: cubic timing and the quartic lift (the swing
#: starts with a jump of its vertical acceleration); the preview's: the "liftoff" lift (the
#: same) and a shorter double support.
VARIANTS = {
    "paper": GaitParams(steps=2, profile="cubic", hip_profile="cubic", lift_profile="quartic"),
    "preview": PreviewGaitParams(steps=2, lift_profile="liftoff", double_support=0.1, initial_standing=0.5,
                                 final_standing=0.5),
}
ONE, BOTH = (True, False), (True, True)
#: The phases of each SHORT plan, written from its settings: (kind, contacts, t0, t1) in s.
EXPECTED_PHASES = {
    # two single supports of Tc = 1 s, the exchange at t = 1 s instantaneous
    "paper": [("single", ONE, 0.0, 1.0), ("single", ONE, 1.0, 2.0)],
    # stand 0.5 s, then per step single 1 s + double 0.25 s, the last double support
    # running into the final stand of 0.5 s; the exchange at 1.75 s starts step 1
    "preview": [("stand", BOTH, 0.0, 0.5), ("single", ONE, 0.5, 1.5), ("double", BOTH, 1.5, 1.75),
                ("single", ONE, 1.75, 2.75), ("double", BOTH, 2.75, 3.0), ("stand", BOTH, 3.0, 3.5)],
}
#: Floor and flatness of a planned foot (m): closed-form IK, so FK returns the targets to rounding.
FOOT_TOL = 1e-9
MODEL = stance_model(P)


@pytest.fixture(scope="module")
def planned() -> dict[str, tuple[Gait, Plan]]:
    out = {}
    for kind in KINDS:
        gait = resolve(gait_kind(kind).gait)(SHORT[kind])
        out[kind] = (gait, gait.plan(P))
    return out


def feet(plan: Plan) -> dict[str, np.ndarray]:
    """(N, 3) FK positions of both soles' heel and toe, x moved into the support frame."""
    data = MODEL.createData()
    marks = [landmarks(MODEL, data, q) for q in plan.q]
    out = {}
    for name in ("heel", "toe", "swing_heel", "swing_toe"):
        xyz = np.array([m[name] for m in marks])
        xyz[:, 0] += plan.support_origin
        out[name] = xyz
    return out


def swing_sole_speed(plan: Plan) -> np.ndarray:
    """(N,) largest linear speed (m/s) of the swing-labelled heel and toe frames, by FK of q, qd."""
    data, out = MODEL.createData(), np.empty(plan.t.shape[0])
    frames = [MODEL.getFrameId(name) for name in ("swing_heel", "swing_toe")]
    for k in range(out.shape[0]):
        pin.forwardKinematics(MODEL, data, plan.q[k], plan.qd[k])
        out[k] = max(np.linalg.norm(pin.getFrameVelocity(MODEL, data, f, LWA).linear) for f in frames)
    return out


def planned_zmp(plan: Plan) -> np.ndarray:
    """(N,) x (m) of the planned multibody ZMP in the support frame."""
    data = MODEL.createData()
    return np.array([zmp(MODEL, data, plan.q[k], plan.qd[k], plan.qdd[k])[0]
                     for k in range(plan.t.shape[0])]) + plan.support_origin


# --- the checks ----------------------------------------------------------------

def check_fields(plan: Plan) -> None:
    n = plan.t.shape[0]
    assert n >= 2 and np.all(np.diff(plan.t) > 0)
    for name in ("q", "qd", "qdd"):
        a = getattr(plan, name)
        assert a.shape == (n, 6) and np.isfinite(a).all(), name
    assert plan.contacts.shape == (n, 2) and plan.contacts.dtype == bool
    assert plan.exchange.shape == (n,) and plan.exchange.dtype == bool and not plan.exchange[0]
    assert plan.support.shape == (n, 2) and np.all(plan.support[:, 0] < plan.support[:, 1])
    assert plan.phase.shape == (n,) and set(plan.phase.tolist()) <= set(PHASE_KINDS)
    assert plan.support_origin.shape == (n,)


def check_phases(plan: Plan, expected: list | None) -> None:
    phases = plan.phases()
    n = plan.t.shape[0]
    assert phases[0].start == 0 and phases[-1].stop == n and phases[0].t0 == plan.t[0]
    assert phases[-1].t1 == plan.t[-1]
    for a, b in zip(phases, phases[1:]):
        assert a.stop == b.start and a.t1 == b.t0 and a.t0 < a.t1  # no gap, no overlap
    for ph in phases:
        rows = slice(ph.start, ph.stop)
        assert (plan.phase[rows] == ph.kind).all()
        assert (plan.contacts[rows] == ph.contacts).all()
        assert not plan.exchange[ph.start + 1:ph.stop].any()  # an exchange starts a phase
        # the kind says which feet are down: single support on the stance foot alone
        assert ph.contacts == (ONE if ph.kind == "single" else BOTH), ph
    if expected is None:
        return
    got = [(ph.kind, ph.contacts) for ph in phases]
    assert got == [(k, c) for k, c, _, _ in expected]
    np.testing.assert_allclose([(ph.t0, ph.t1) for ph in phases], [(a, b) for *_, a, b in expected],
                               rtol=0, atol=1e-9)


def _segments(plan: Plan) -> list[slice]:
    """Runs of samples between exchanges (q jumps at an exchange: the labels swap)."""
    starts = np.concatenate([[0], np.flatnonzero(plan.exchange), [plan.t.shape[0]]])
    return [slice(a, b) for a, b in zip(starts[:-1], starts[1:]) if b - a >= 4]


def check_derivative(plan: Plan, f: np.ndarray, df: np.ndarray, what: str) -> None:
    """df against the central difference (f(t + h) - f(t - h)) / 2h at every sample inside a
    segment between exchanges (f jumps at an exchange, by the relabelling).

    Its error is h^2 / 6 f'''(xi), xi in [t - h, t + h], where f is C^3 there: inside a
    phase, |f'''| bounded by the larger of the two third differences of f whose stencils
    cover that interval (each f''' at its stencil's centre, t -/+ h / 2) plus 1.5 h |f''''|
    (f'''' from the fourth difference over t -/+ 2h: f''' may change sign between the
    centres), the bound doubled. A plan that differentiates on a grid of its own
    (:attr:`Plan.difference_step` dp > 0, second-order differences: h^2 / 6 f''' for a
    central first difference, twice that for the preview's difference of differences)
    adds its own error, estimated as h^2 -> h^2 + 2 dp^2 (an estimate, not a bound: it
    scales the plan's differences by the joints' f''', not by the differenced signal's;
    it holds at the registered gaits' sample times, h = 5 dp for the preview walk, and
    fails by 2x at h = dp). At a phase change (lift-off, touch-down)
    f''' may jump (the swing's quintic ends with a jerk), and a sample next to a segment's
    end has one such stencil only; there the C^2 bound |error| <= (h / 2) osc f'' holds,
    osc f'' <= 2 max|f''|, max|f''| from the second differences around the sample,
    doubled: 2 h max|f''|.
    """
    checked = 0
    for seg in _segments(plan):
        ts, fs, dfs, ph = plan.t[seg], f[seg], df[seg], plan.phase[seg]
        h = np.diff(ts)
        assert np.allclose(h, h[0], rtol=1e-9), "uniform sampling"
        h = h[0]
        d3 = np.abs(np.diff(fs, 3, axis=0)) / h**3  # stencil i covers samples i .. i + 3
        d2 = np.abs(np.diff(fs, 2, axis=0)) / h**2  # stencil i covers samples i .. i + 2
        d4 = np.abs(np.diff(fs, 4, axis=0)) / h**4  # stencil i covers samples i .. i + 4
        m, step2 = fs.shape[0], h**2 + 2 * plan.difference_step**2
        for k in range(1, m - 1):
            central = (fs[k + 1] - fs[k - 1]) / (2 * h)
            if 2 <= k <= m - 3 and (ph[k - 2:k + 3] == ph[k]).all():
                bound = 2 * step2 / 6 * (d3[k - 2:k].max(axis=0) + 1.5 * h * d4[k - 2])
            else:
                bound = 2 * h * d2[max(k - 2, 0):min(k, m - 3) + 1].max(axis=0)
            tol = bound + 1e-9 * (1 + np.abs(dfs[k]))
            bad = np.abs(central - dfs[k]) > tol
            assert not bad.any(), (f"{what} at t = {ts[k]:.4f} s: {dfs[k][bad]} vs central difference "
                                   f"{central[bad]} (tolerance {tol[bad]})")
            checked += 1
    assert checked > 0


def check_feet(plan: Plan, marks: dict[str, np.ndarray]) -> None:
    """Contact soles on the floor and flat; support = the hull of their heel and toe."""
    for foot, (heel, toe) in enumerate((("heel", "toe"), ("swing_heel", "swing_toe"))):
        down = plan.contacts[:, foot]
        z = np.stack([marks[heel][down, 2], marks[toe][down, 2]])
        assert np.abs(z).max(initial=0.0) < FOOT_TOL, f"foot {foot} in contact off the floor: {np.abs(z).max()}"
    lo = np.where(plan.contacts[:, 1], np.minimum(marks["heel"][:, 0], marks["swing_heel"][:, 0]),
                  marks["heel"][:, 0])
    hi = np.where(plan.contacts[:, 1], np.maximum(marks["toe"][:, 0], marks["swing_toe"][:, 0]),
                  marks["toe"][:, 0])
    np.testing.assert_allclose(plan.support, np.stack([lo, hi], axis=1), rtol=0, atol=FOOT_TOL)


def check_still(plan: Plan, speed: np.ndarray) -> None:
    """A swing-labelled foot in contact does not move (the stance foot is the model's root)."""
    down = plan.contacts[:, 1]
    assert np.abs(speed[down]).max(initial=0.0) < FOOT_TOL, f"a foot in contact slides at {speed[down].max()} m/s"


def check_clearance(plan: Plan, marks: dict[str, np.ndarray]) -> None:
    """Single support: swing sole above the floor; on it at lift-off and at a final touch-down."""
    sole = np.minimum(marks["swing_heel"][:, 2], marks["swing_toe"][:, 2])
    n, inside = plan.t.shape[0], 0
    for ph in plan.phases():
        if ph.kind != "single":
            continue
        ends = {ph.start} | ({n - 1} if ph.stop == n else set())
        for k in range(ph.start, ph.stop):
            if k in ends:
                assert abs(sole[k]) < FOOT_TOL, f"t = {plan.t[k]:g} s: swing sole at {sole[k]} m, not on the floor"
            else:
                assert sole[k] > FOOT_TOL, f"t = {plan.t[k]:g} s: swing sole at {sole[k]} m in single support"
                inside += 1
    assert inside > 0


def check_zmp(plan: Plan, claimed: np.ndarray, x_zmp: np.ndarray) -> None:
    assert claimed.shape == plan.t.shape and claimed.dtype == bool
    lo, hi = plan.support[:, 0], plan.support[:, 1]
    out = claimed & ((x_zmp < lo) | (x_zmp > hi))
    assert not out.any(), f"planned ZMP off the support at t = {plan.t[out]} s: {x_zmp[out]}"


# --- the contract, on every registered gait --------------------------------------

def test_every_registered_gait_has_a_gait_class_and_a_short_configuration():
    assert set(SHORT) == set(GAIT_KINDS) == set(EXPECTED_PHASES) == set(VARIANTS)
    for kind in KINDS:
        cls = resolve(gait_kind(kind).gait)
        assert issubclass(cls, Gait) and cls.name == kind
        assert isinstance(SHORT[kind], cls.settings_type)


@pytest.mark.parametrize("kind", KINDS)
def test_fields_and_phases(planned, kind):
    gait, plan = planned[kind]
    check_fields(plan)
    check_phases(plan, EXPECTED_PHASES[kind])


@pytest.mark.parametrize("kind", KINDS)
def test_rates_and_accelerations_are_the_derivatives_of_the_angles(planned, kind):
    _, plan = planned[kind]
    check_derivative(plan, plan.q, plan.qd, "qd")
    check_derivative(plan, plan.qd, plan.qdd, "qdd")


@pytest.mark.parametrize("kind", KINDS)
def test_feet_in_contact_are_flat_on_the_floor_and_span_the_support(planned, kind):
    _, plan = planned[kind]
    marks = feet(plan)
    check_feet(plan, marks)
    check_still(plan, swing_sole_speed(plan))
    check_clearance(plan, marks)


@pytest.mark.parametrize("kind", KINDS)
def test_planned_zmp_lies_in_the_support_where_the_gait_promises_it(planned, kind):
    gait, plan = planned[kind]
    check_zmp(plan, gait.zmp_in_support(plan), planned_zmp(plan))


@pytest.mark.parametrize("kind", KINDS)
def test_a_second_configuration_keeps_the_contract(kind):
    gait = resolve(gait_kind(kind).gait)(VARIANTS[kind])
    plan = gait.plan(P)
    check_fields(plan)
    check_phases(plan, None)
    check_derivative(plan, plan.q, plan.qd, "qd")
    check_derivative(plan, plan.qd, plan.qdd, "qdd")
    marks = feet(plan)
    check_feet(plan, marks)
    check_still(plan, swing_sole_speed(plan))
    check_clearance(plan, marks)
    check_zmp(plan, gait.zmp_in_support(plan), planned_zmp(plan))


@pytest.mark.parametrize("kind", KINDS)
def test_from_config_is_the_configured_gait(kind):
    config = SimConfig(gait_name=kind, gait=GaitParams(steps=2), controller="ctc", estimator="none")
    gait = resolve(gait_kind(kind).gait).from_config(config)
    assert gait.settings.steps == 2
    assert gait.settings == (config.gait if gait.settings_type is GaitParams else config.preview.replace(steps=2))


# --- what each gait promises beyond the contract -------------------------------

def test_the_paper_gait_is_the_plan_the_stage_loop_runs(planned):
    from t2biped.loop.lockstep import _setup
    _, plan = planned["paper"]
    loop_plan = _setup(P, "paper", SHORT["paper"])[1]  # the loop plans through the registry's Gait
    for f in dataclasses.fields(plan):
        a, b = getattr(plan, f.name), getattr(loop_plan, f.name)
        assert (np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b), f.name


def test_the_paper_step_zmp_as_its_docstring_says():
    """No promise, but the docstring's numbers: the default step keeps the planned ZMP on
    the sole but at the touch-down sample (1.5 mm past the toe); a rest-to-rest hip leaves it."""
    gait = resolve(gait_kind("paper").gait)
    assert not gait(GaitParams()).zmp_in_support(gait(GaitParams()).plan(P)).any()
    for hip_profile, outside in (("linear", 0.0015), ("quintic", 0.014)):
        plan = gait(GaitParams(hip_profile=hip_profile)).plan(P)
        x = planned_zmp(plan)
        off = np.maximum(plan.support[:, 0] - x, x - plan.support[:, 1])
        assert off.max() == pytest.approx(outside, abs=5e-4)
        if hip_profile == "linear":
            assert np.flatnonzero(off > 0).tolist() == [plan.t.shape[0] - 1]


def test_the_paper_plan_carries_single_support_and_instantaneous_exchanges(planned):
    _, plan = planned["paper"]
    assert plan.exchange.nonzero()[0].tolist() == plan.exchanges.tolist() == [SHORT["paper"].samples - 1]
    assert (plan.phase == "single").all() and (plan.contacts == ONE).all()
    np.testing.assert_array_equal(plan.support, np.tile([-P.heel_length, P.toe_length], (plan.t.shape[0], 1)))


def test_the_preview_plan_support_is_in_the_world_frame(planned):
    _, plan = planned["preview"]
    np.testing.assert_array_equal(plan.support_origin, plan.base[:, 0])


# --- the checks can fail ----------------------------------------------------------

def test_the_checks_catch_a_broken_plan(planned):
    for kind in KINDS:
        gait, plan = planned[kind]
        marks = feet(plan)
        bent = plan.qd.copy()
        bent[len(bent) // 3] *= 1.02
        with pytest.raises(AssertionError):
            check_derivative(plan, plan.q, bent, "qd")
        late = np.roll(plan.qdd, 1, axis=0)  # one sample late
        with pytest.raises(AssertionError):
            check_derivative(plan, plan.qd, late, "qdd")
        with pytest.raises(AssertionError):
            check_feet(dataclasses.replace(plan, support=plan.support + [0.0, 1e-3]), marks)
        wrong = plan.phase.copy()
        wrong[len(wrong) // 2] = "double" if wrong[len(wrong) // 2] == "single" else "single"
        with pytest.raises(AssertionError):
            check_phases(dataclasses.replace(plan, phase=wrong), EXPECTED_PHASES[kind])
        with pytest.raises(AssertionError):
            check_zmp(plan, np.ones(plan.t.shape[0], bool), planned_zmp(plan) + 0.1)
        down = plan.contacts.copy()
        down[plan.phase == "single", 1] = True  # the swinging foot claimed on the floor
        with pytest.raises(AssertionError):
            check_feet(dataclasses.replace(plan, contacts=down), marks)
        with pytest.raises(AssertionError):
            check_still(dataclasses.replace(plan, contacts=down), swing_sole_speed(plan))
    _, plan = planned["paper"]
    flat = {k: v.copy() for k, v in feet(plan).items()}
    flat["swing_heel"][5, 2] = flat["swing_toe"][5, 2] = 0.0  # the swing foot dragging mid-step
    with pytest.raises(AssertionError):
        check_clearance(plan, flat)


# --- the interface itself -------------------------------------------------------------

def test_phases_of_cuts_at_changes_and_exchanges():
    t = np.arange(6) * 0.5
    phase = np.array(["stand", "stand", "single", "single", "single", "double"])
    contacts = np.array([BOTH, BOTH, ONE, ONE, ONE, BOTH])
    exchange = np.array([False, False, False, False, True, False])
    got = phases_of(t, phase, contacts, exchange)
    assert got == [Phase(0.0, 1.0, "stand", BOTH, 0, 2), Phase(1.0, 2.0, "single", ONE, 2, 4),
                   Phase(2.0, 2.5, "single", ONE, 4, 5), Phase(2.5, 2.5, "double", BOTH, 5, 6)]
    assert [ph.duration for ph in got] == [1.0, 1.0, 0.5, 0.0]
    with pytest.raises(ParameterError, match="contacts"):
        phases_of(t, phase, contacts[:, :1], exchange)


def test_a_gait_refuses_settings_of_another_gait():
    paper, preview = (resolve(gait_kind(k).gait) for k in ("paper", "preview"))
    with pytest.raises(ParameterError, match="takes a GaitParams, got PreviewGaitParams"):
        paper(PreviewGaitParams())
    with pytest.raises(ParameterError, match="takes a PreviewGaitParams"):
        preview(GaitParams())
    assert paper().settings == GaitParams()
    for gait in (paper(), preview()):
        with pytest.raises(ParameterError, match="plans for a BipedParams, got dict"):
            gait.plan({})

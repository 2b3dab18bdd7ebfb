"""The fuzzy trunk control on the preview walk (issue 22, item 4): t2biped.walk.trunk."""

from __future__ import annotations

import numpy as np
import pytest

from t2biped.errors import ParameterError
from t2biped.gaits.preview import PreviewGaitParams, hip_for_com, plan_preview_walk, smoothstep
from t2biped.robot.params import DEFAULT_PARAMS
from t2biped.walk.loop import walk_preview
from t2biped.walk.trunk import MAX_TRUNK_RATE, WalkTrunk, walk_trunk

G2 = PreviewGaitParams(steps=2)


@pytest.fixture(scope="module")
def paper_walk():
    return walk_preview(G2, "rigid", controller="t2flc", preset="paper")


def test_a_constant_lean_profile_is_the_scalar_trunk_pitch():
    """The per-sample path (a lean callable, hip solved row by row) against the scalar one."""
    g = PreviewGaitParams(steps=1, trunk_pitch=0.05)
    scalar = plan_preview_walk(g)
    profile = plan_preview_walk(g.replace(trunk_pitch=0.0), lean=lambda f: np.full(f["hip"].shape[0], 0.05))
    for name in ("q", "qd", "qdd", "trunk", "com"):
        assert np.allclose(getattr(profile, name), getattr(scalar, name), atol=1e-11), name
    assert np.allclose(profile.trunk_d[:, 2], 0.0, atol=1e-9)


def test_the_leaning_plan_keeps_the_multibody_com_on_the_cart(paper_walk):
    from t2biped.robot.model import stance_model, total_com

    plan = paper_walk.plan
    assert np.ptp(plan.trunk[:, 2]) > 0.2  # the paper preset leans the trunk by +-0.2 rad
    model = stance_model(DEFAULT_PARAMS)
    data = model.createData()
    c = np.array([total_com(model, data, q)[1][[0, 2]] for q in plan.q]) + np.c_[plan.base[:, 0], np.zeros(len(plan))]
    assert np.max(np.abs(c - plan.com)) < 1e-9
    # the lean moved the hip against the trunk: hip - upright hip opposes the lean
    shift = plan.trunk[:, 0] - plan.hip_upright
    big = np.abs(plan.trunk[:, 2]) > 0.1
    assert np.all(np.sign(shift[big]) == -np.sign(plan.trunk[big, 2]))


def test_the_leaning_plans_rates_are_the_derivatives_of_its_angles():
    """Central differences of q on a 5 ms sampling against qd, qdd (the lean's rate enters q2, q3)."""
    g = PreviewGaitParams(steps=1, sample_time=0.005, initial_standing=0.5, final_standing=0.5)
    trunk = walk_trunk("t2flc", "paper", g, DEFAULT_PARAMS)
    plan = plan_preview_walk(g, lean=trunk.plan_lean)
    dt = g.sample_time
    inner = np.flatnonzero(~(plan.exchange[1:-1] | plan.exchange[2:] | plan.exchange[:-2])) + 1
    fd = (plan.q[inner + 1] - plan.q[inner - 1]) / (2 * dt)
    fdd = (plan.qd[inner + 1] - plan.qd[inner - 1]) / (2 * dt)
    assert np.max(np.abs(fd - plan.qd[inner])) < 1e-3 * np.max(np.abs(plan.qd))
    assert np.max(np.abs(fdd - plan.qdd[inner])) < 2e-2 * np.max(np.abs(plan.qdd))
    assert np.max(np.abs(plan.trunk_d[:, 2])) > 0.3  # the lean does move


def test_the_blend_removes_the_exchange_jump_of_the_nominal_target():
    g = PreviewGaitParams(steps=3)
    plan = plan_preview_walk(g)
    trunk = walk_trunk("t2flc", "paper", g, DEFAULT_PARAMS)
    args = (plan.hip_upright, plan.base[:, 0], plan.ankles[:, 1, 0])
    blended = trunk.target(*args, plan.blend)
    rear_only = trunk.target(*args, np.zeros(len(plan)))
    ex = np.flatnonzero(plan.exchange)
    step = MAX_TRUNK_RATE * g.sample_time
    assert np.max(np.abs(rear_only[ex] - rear_only[ex - 1])) > 1.5 * step  # re-based, unramped: a jump (0.014 m)
    assert np.max(np.abs(np.diff(blended))) < step  # ramped over double support: below the rate limit


def test_smoothstep_has_flat_ends():
    x = np.linspace(0, 1, 2001)
    w = smoothstep(x)
    h = x[1] - x[0]
    assert w[0] == 0 and w[-1] == 1 and np.all(np.diff(w) >= 0)
    assert abs((w[1] - w[0]) / h) < 1e-5 and abs((w[-1] - w[-2]) / h) < 1e-5
    assert np.isclose(smoothstep(0.5), 0.5)


def test_no_trunk_target_step_exceeds_the_rate_limit_under_noise():
    r = walk_preview(PreviewGaitParams(steps=1), "rigid", controller="t2flc", preset="walk",
                     measurement_noise=1e-3, estimator="srukf", seed=3)
    step = np.abs(np.diff(r.arrays["trunk_target"]))
    limit = MAX_TRUNK_RATE * G2.sample_time
    assert np.max(step) <= limit * (1 + 1e-12)
    raw = np.abs(np.diff(r.arrays["trunk_target_raw"]))
    if np.max(raw) <= limit:  # measured: 6.7 mm at most here, so the limiter passes the target through
        assert np.array_equal(r.arrays["trunk_target"], r.arrays["trunk_target_raw"])
    assert r.summary["max_trunk_step"] == pytest.approx(np.max(step))


def test_the_rate_limiter_ramps_a_step_at_its_rate():
    """A walk whose FLC jumps the target once: the limited target closes the gap at max_rate T per sample."""
    from t2biped.control.whole_body import walker_model
    from t2biped.walk.trunk import WalkTrunkControl

    plan = plan_preview_walk(PreviewGaitParams(steps=1))
    jump = {"k": 20}
    trunk = WalkTrunk(lambda h, a: 0.0 if jump["k"] < 20 else 0.03, max_rate=0.1)
    ctl = WalkTrunkControl(trunk, plan, walker_model(DEFAULT_PARAMS))
    q = np.concatenate([plan.base[0], plan.q[0]])
    out = []
    for k in range(40):
        jump["k"] = k
        out.append(ctl(k, q, np.zeros(9), np.zeros(9))["target"])
    d = np.diff(out)
    assert np.allclose(d[19:25], 0.1 * plan.gait.sample_time) and np.isclose(out[-1], out[0] + 0.03)


def test_noise_free_the_flc_reads_the_plans_inputs(paper_walk):
    """The look-ahead of the noise-free walk against the plan's own inputs of sample k + 1."""
    a, plan = paper_walk.arrays, paper_walk.plan
    n = a["flc_inputs"].shape[0] - 1
    j = np.arange(1, n + 1)
    nominal = np.c_[plan.hip_upright[j] - plan.base[j, 0], plan.ankles[j, 1, 0] - plan.base[j, 0]]
    same = ~plan.exchange[j]  # across an exchange the prediction is in the old labels
    assert np.max(np.abs(a["flc_inputs"][:n][same] - nominal[same])) < 5e-3  # tracking error, mm
    assert paper_walk.summary["steps_walked"] == 2 and not paper_walk.summary["fell"]


def test_walk_controllers_and_presets_are_checked():
    with pytest.raises(ParameterError, match="PID baseline is not offered"):
        walk_trunk("pid", "walk", G2, DEFAULT_PARAMS)
    assert walk_trunk("ctc", "walk", G2, DEFAULT_PARAMS) is None
    with pytest.raises(ParameterError, match="preset must be"):
        walk_trunk("t2flc", 3, G2, DEFAULT_PARAMS)
    with pytest.raises(ParameterError, match="max_trunk_rate"):
        walk_trunk("t2flc", "walk", G2, DEFAULT_PARAMS, max_rate=0.0)


def test_a_lean_the_legs_cannot_follow_is_a_named_error():
    """1.5 rad of lean asks the CoM correction for a hip beyond the legs' 0.26 m reach."""
    g = PreviewGaitParams(steps=1)
    with pytest.raises(ParameterError, match="out of the legs' reach"):
        plan_preview_walk(g, lean=lambda f: np.full(f["hip"].shape[0], 1.5))
    with pytest.raises(ParameterError, match="finite pitches"):
        plan_preview_walk(g, lean=lambda f: np.full(f["hip"].shape[0], np.nan))


def test_simconfig_runs_the_fuzzy_walk_and_takes_a_preset_object():
    from t2biped.fuzzy import load_preset
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.loop.config import SimConfig
    from t2biped.walk.loop import preview_record

    c = SimConfig(gait_name="preview", controller="t1flc", preset="walk", estimator="none", process_noise=0,
                  measurement_noise=0, gait=GaitParams(steps=1))
    by_name = preview_record(c, 0)
    by_object = preview_record(c, 0, preset=load_preset("walk"))
    assert np.array_equal(by_name.arrays["lean_ref"], by_object.arrays["lean_ref"])
    assert by_name.meta["walk"]["controller"] == "t1flc" and by_name.meta["walk"]["steps_walked"] == 1
    for key in ("steps_walked", "fell", "fall_cause", "mzsm", "min_margin"):
        assert key in by_name.meta["walk"]


def test_cli_calibrate_preview_writes_the_walk_preset_and_run_refuses_pid(tmp_path, monkeypatch, capsys):
    import t2biped.tuning.calibrate_walk as cw
    from t2biped.cli import main
    from t2biped.fuzzy import load_preset

    shipped = load_preset("walk")
    monkeypatch.setattr(cw, "walk_preset_dict", lambda: shipped.to_dict())  # the procedure: the slow test
    out = tmp_path / "w.toml"
    assert main(["calibrate", "--gait", "preview", "--out", str(out)]) == 0
    assert load_preset(str(out)).to_dict()["output"] == shipped.to_dict()["output"]
    assert "--gait preview" in capsys.readouterr().out
    assert main(["run", "--gait", "preview", "--controller", "pid", "--noise", "none", "--estimator", "none",
                 "--out", str(tmp_path / "r.npz")]) == 2
    assert "no PID on the walk" in capsys.readouterr().err

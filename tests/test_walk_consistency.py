"""Consistency built into the preview walk: NIS beside the NEES, and the filter's process noise
chosen from the runs' own NIS (``--filter-q auto``; docs/walking.md "Under noise")."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from t2biped.gaits.preview import PreviewGaitParams
from t2biped.walk.sensing import JointKF, WalkSensing, WalkSRUKF, _model, nees_band, nis

T = 0.025


def _linear_truth(rng, runs, steps, accel_std, R):
    """Truths that follow the filters' model exactly (x(0) ~ N(0, R)), and their measurements."""
    F, G, Q = _model(T, accel_std)
    LQ, LR = np.linalg.cholesky(Q), np.linalg.cholesky(R)
    x = rng.normal(size=(runs, 14)) @ LR.T
    a = 3.0 * np.sin(np.arange(steps)[:, None] * 0.1 + np.arange(7))
    xs = [x]
    for k in range(steps - 1):
        x = x @ F.T + a[k] @ G.T + rng.normal(size=(runs, 14)) @ LQ.T
        xs.append(x)
    xs = np.stack(xs, 1)
    ys = xs + rng.normal(size=xs.shape) @ LR.T
    return xs, ys, a


def test_joint_kf_nis_on_a_linear_truth_is_in_its_monte_carlo_band():
    rng = np.random.default_rng(21)
    R = np.diag(WalkSensing().measurement_std(1e-3) ** 2)
    accel, runs, steps = 4.0, 200, 60
    xs, ys, a = _linear_truth(rng, runs, steps, accel, R)
    e = np.zeros((runs, steps))
    for r in range(runs):
        kf = JointKF(R, np.zeros(14), R, T, accel)
        for k in range(steps):
            if k:
                kf.predict(a[k - 1])
            kf.update(ys[r, k])
            e[r, k] = nis(kf.innovation, kf.innovation_cov)
    # closed form: the innovation covariance is S = P^- + R, and in steady state P^- is the Riccati
    # solution, so S converges to P_inf + R
    F, G, Q = _model(T, accel)
    S_inf = solve_discrete_are(F.T, np.eye(14), Q, R) + R
    np.testing.assert_allclose(kf.innovation_cov, kf.P_prior + R, rtol=1e-12)
    kf = JointKF(R, np.zeros(14), R, T, accel)
    for k in range(3000):
        kf.predict(np.zeros(7))
        kf.update(np.zeros(14))
    np.testing.assert_allclose(kf.innovation_cov, S_inf, rtol=1e-8, atol=1e-14)
    # NIS ~ chi^2_14 per sample: the mean over the runs at fixed samples lies in chi^2(14 runs)/runs (99 %)
    lo, hi = nees_band(14, runs, level=0.99)
    for k in (0, 5, 30, steps - 1):
        assert lo < e[:, k].mean() < hi, (k, e[:, k].mean(), lo, hi)
    lo, hi = nees_band(14, runs * steps, level=0.999)
    assert lo < e.mean() < hi
    # the SRUKF's innovation and its covariance are the KF's on this linear model
    uf, kf = WalkSRUKF(R, np.zeros(14), R, T, accel), JointKF(R, np.zeros(14), R, T, accel)
    for k in range(1, 20):
        uf.predict(a[k - 1]), kf.predict(a[k - 1])
        uf.update(ys[0, k]), kf.update(ys[0, k])
        np.testing.assert_allclose(uf.innovation, kf.innovation, atol=1e-10)
        np.testing.assert_allclose(uf.innovation_cov, kf.innovation_cov, rtol=1e-8, atol=1e-14)
    # an overconfident filter (sigma_a 10 times too small) has a NIS far above the band
    bad = []
    for r in range(20):
        kf = JointKF(R, np.zeros(14), R, T, accel / 10)
        for k in range(1, steps):
            kf.predict(a[k - 1])
            kf.update(ys[r, k])
        bad.append(nis(kf.innovation, kf.innovation_cov))
    assert np.mean(bad) > nees_band(14, 20, level=0.99)[1]


def test_a_noisy_walk_records_its_nis_and_a_noise_free_one_does_not():
    from t2biped.gaits.paper_step import GaitParams
    from t2biped.sim import SimConfig, simulate
    from t2biped.walk.loop import format_walk, walk_preview

    c = SimConfig(gait_name="preview", controller="ctc", estimator="joint-kf", plant="mujoco",
                  gait=GaitParams(steps=1))
    rec = simulate(c, seed=3)
    w = rec.meta["walk"]
    n = rec.arrays["nis"]
    assert n.shape == rec.arrays["nees"].shape and np.all(np.isfinite(n)) and np.all(n >= 0)
    assert w["nis_dim"] == 14 and w["nis_band"] == w["nees_band"]
    assert w["nis_mean"] == pytest.approx(float(np.mean(n)))
    assert "NIS mean" in format_walk(w)
    r = walk_preview(PreviewGaitParams(steps=1), "mujoco")
    assert "nis" not in r.arrays and "nis_mean" not in r.summary


def _synthetic_evaluate(true_accel: float, runs: int = 30, steps: int = 80, seed: int = 5):
    """NIS of the per-joint KF with sigma_a on truths that follow the model with ``true_accel``."""
    R = np.diag(WalkSensing().measurement_std(1e-3) ** 2)
    xs, ys, a = _linear_truth(np.random.default_rng(seed), runs, steps, true_accel, R)

    def evaluate(s):
        out = []
        for r in range(runs):
            kf, e = JointKF(R, np.zeros(14), R, T, s), np.zeros(steps)
            for k in range(steps):
                if k:
                    kf.predict(a[k - 1])
                kf.update(ys[r, k])
                e[k] = nis(kf.innovation, kf.innovation_cov)
            out.append(e)
        return out
    return evaluate


@pytest.mark.parametrize("true_accel", [3.0, 12.0])
def test_auto_lands_on_the_true_sigma_a_within_a_grid_cell(true_accel):
    from t2biped.walk.consistency import DEFAULT_GRID, choose_accel_std

    choice = choose_accel_std(_synthetic_evaluate(true_accel), DEFAULT_GRID)
    grid = list(DEFAULT_GRID)
    i = int(np.searchsorted(grid, true_accel))
    cell = grid[max(i - 1, 0): i + 2]   # the grid points around the truth (it may lie on one)
    assert choice["accel_std"] in cell, (choice["accel_std"], cell, [r["nis_mean"] for r in choice["table"]])
    assert choice["criterion"] == "nis" and len(choice["table"]) == len(grid)
    nis_means = [r["nis_mean"] for r in choice["table"]]
    assert all(b < a for a, b in zip(nis_means, nis_means[1:]))   # the NIS falls as sigma_a grows
    assert abs(np.log(choice["nis_mean"] / 14)) < 0.25


def test_auto_choice_is_deterministic_and_recorded(monkeypatch):
    import t2biped.walk.consistency as wc
    from t2biped.walk.loop import format_walk, walk_preview

    monkeypatch.setattr(wc, "AUTO_TRAIN_SEEDS", (1000, 1001))
    g = PreviewGaitParams(steps=1)
    s1, c1 = wc.auto_walk_sensing(g, "mujoco", grid=(2.0, 8.0), criterion="nis")
    s2, c2 = wc.auto_walk_sensing(g, "mujoco", grid=(2.0, 8.0), criterion="nis")
    assert c1 == c2 and s1 == s2 and s1.filter_accel_std == c1["accel_std"] and s1.filter_accel_std_double is None
    assert c1["train_seeds"] == [1000, 1001] and c1["nis_mc_band"] == list(nees_band(14, 2))
    r = walk_preview(g, "mujoco", measurement_noise=1e-3, sensing=s1, estimator="joint-kf", seed=0)
    assert r.summary["sensing"]["filter_accel_std"] == c1["accel_std"]
    r.summary["filter_q_auto"] = c1
    assert "--filter-q auto (NIS): sigma_a" in format_walk(r)
    with pytest.raises(Exception, match="needs a filter"):
        wc.auto_walk_sensing(g, "mujoco", estimator="none")


def test_cli_filter_q_auto_for_the_walk_and_a_variance_as_before(monkeypatch, tmp_path, capsys):
    import t2biped.walk.consistency as wc
    from t2biped.cli import build_parser, main
    from t2biped.records.run_files import load_run

    args = build_parser().parse_args(["run", "--filter-q", "1e-9"])
    assert args.filter_q == pytest.approx(1e-9)
    assert build_parser().parse_args(["run", "--filter-q", "auto"]).filter_q == "auto"
    assert main(["run", "--gait", "paper", "--filter-q", "auto", "--out", str(tmp_path / "a.npz")]) != 0  # the paper gait: refused
    monkeypatch.setattr(wc, "AUTO_TRAIN_SEEDS", (1000,))
    monkeypatch.setattr(wc, "DEFAULT_GRID", (4.0, 16.0))
    out = tmp_path / "w.npz"
    assert main(["run", "--gait", "preview", "--controller", "ctc", "--estimator", "joint-kf", "--noise", "paper",
                 "--plant", "mujoco", "--steps", "1", "--filter-q", "auto", "--out", str(out)]) == 0
    rec = load_run(out)
    ch = rec.meta["walk"]["filter_q_auto"]
    # the default rule: sigma_a per channel and hold class, recorded with the walk that used it
    assert ch["criterion"] == "channel-nees"
    assert set(ch["channel_accel_std"]) <= {4.0, 16.0} and len(ch["channel_accel_std_double"]) == 7
    assert rec.meta["walk"]["sensing"]["channel_accel_std"] == ch["channel_accel_std"]
    assert "--filter-q auto (CHANNEL-NEES)" in capsys.readouterr().out
    # a variance: Q = VAR I_14 in the walk's filters, recorded in the sensing
    out2 = tmp_path / "q.npz"
    assert main(["run", "--gait", "preview", "--controller", "ctc", "--estimator", "srukf", "--noise", "paper",
                 "--plant", "rigid", "--steps", "1", "--filter-q", "1e-3", "--out", str(out2)]) in (0, 1)
    assert load_run(out2).meta["walk"]["sensing"]["filter_q"] == pytest.approx(1e-3)


def test_channel_consistency_replays_the_filters_covariance():
    """The per-channel NEES and NIS of a walk, with the covariances replayed on the walk's schedule, add
    up to the 14-dimensional ones the walk recorded with the filter's own P (the model is block-diagonal
    over the channels and the mirror map permutes them, so P stays block-diagonal): equal to rounding."""
    from t2biped.walk.consistency import channel_consistency, choose_channel_accel_std
    from t2biped.walk.loop import walk_preview
    from t2biped.walk.sensing import WalkSensors

    sn = WalkSensing(channel_accel_std=(8, 4, 2, 4, 4, 11, 1), channel_accel_std_double=(6, 2, 4, 8, 16, 16, 1.4))
    r = walk_preview(PreviewGaitParams(steps=2), "rigid", measurement_noise=1e-3, sensing=sn, estimator="srukf",
                     seed=4)
    assert r.plan.exchange[:len(r.arrays["nees"])].any()
    R = WalkSensors(1e-3, sn, np.random.default_rng(0)).R
    ne, ni = channel_consistency(r, sn, R)
    np.testing.assert_allclose(ne.sum(1), r.arrays["nees"], rtol=1e-6)
    np.testing.assert_allclose(ni.sum(1), r.arrays["nis"], rtol=1e-6)
    # the choice per channel and class: the grid point whose mean is nearest 2 in log ratio
    table = [{"accel_std": s, "single": {"nees": np.full(7, 8.0 / s)}, "double": {"nees": np.full(7, 32.0 / s)}}
             for s in (1.0, 2.0, 4.0, 8.0, 16.0)]
    table[2]["single"]["nees"][6] = 0.1
    got = choose_channel_accel_std(table, "nees")
    assert got["single"] == [4.0] * 6 + [2.0] and got["double"] == [16.0] * 7


def test_consistency_figure_draws_nees_and_nis_against_their_bands(tmp_path):
    from t2biped.walk.consistency import consistency_series, format_runs, plot_consistency, walk_runs

    rs = walk_runs(steps=1, seeds=2, plant="mujoco")
    t, m = consistency_series(rs, "nis")
    assert len(t) == len(m) == min(len(r.arrays["nis"]) for r in rs)
    np.testing.assert_allclose(m, (rs[0].arrays["nis"][:len(t)] + rs[1].arrays["nis"][:len(t)]) / 2)
    path = plot_consistency(rs, tmp_path / "c.png", title="test")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "NIS mean" in format_runs(rs) and "walked 2/2" in format_runs(rs)
    # the paper's Q read per channel replaces the sigma_a model's Q, and only inside walk_runs
    from t2biped.walk.sensing import _model
    q = walk_runs(steps=1, seeds=1, plant="mujoco", filter_q=1e-3)
    assert not np.array_equal(q[0].arrays["nis"][:5], rs[0].arrays["nis"][:5])
    assert not np.allclose(_model(T, 8.0)[2], 1e-3 * np.eye(14))

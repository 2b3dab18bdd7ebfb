"""table3, filters and sweep: well-formed files whose numbers are those
recomputed, independently, from the saved run records."""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from t2biped.records.run_files import load_run
from t2biped.robot.zmp import margin

from t2biped.experiments.cli import add_parsers

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
T975 = {1: 12.706204736174698, 2: 4.302652729749464, 3: 3.182446305284263}


def cli(argv: list[str]) -> int:
    """What the lead's main() does: parse, dispatch, ValueError -> exit 2."""
    parser = argparse.ArgumentParser(prog="t2biped")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parsers(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"t2biped {args.command}: error: {exc}", file=sys.stderr)
        return 2


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def num(text: str) -> float:
    return math.nan if text == "" else float(text)


def ci(values: list[float]) -> tuple[float, float, float]:
    """Mean and 95% t-interval, by hand (T975 from tables)."""
    n = len(values)
    mean = sum(values) / n
    s = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = T975[n - 1] * s / math.sqrt(n)
    return mean, mean - half, mean + half


def records_by(folder: Path) -> dict[tuple, list]:
    out: dict[tuple, list] = {}
    for path in sorted(folder.glob("*.npz")):
        rec = load_run(path)
        c = rec.config
        key = (c["controller"], c["estimator"], c["preset"] if c["controller"] in ("t1flc", "t2flc") else "",
               c["process_noise"], rec.meta.get("replayed_estimator"), c["process_noise_on"])
        out.setdefault(key, []).append(rec)
    return out


def check_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000
    import matplotlib.image

    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400


@pytest.fixture(scope="module")
def table3_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("table3")
    code = cli(["table3", "--seeds", "3", "--presets", "paper", "--out", str(out), "--jobs", "2",
                "--save-runs", str(out / "runs"), "--no-progress", "--readings", "state,model"])
    assert code == 0
    return out


def test_table3_files_match_records(table3_dir):
    rows = read_csv(table3_dir / "table3.csv")
    assert [(r["reading"], r["configuration"], float(r["process_noise"])) for r in rows] == [
        (reading, c, n) for reading in ("state", "model")
        for c in ("pid", "ctc", "t1flc@paper", "t2flc@paper", "t1flc+srukf@paper", "t2flc+srukf@paper")
        for n in (0.0, 1e-3)]
    records = records_by(table3_dir / "runs")
    runs = read_csv(table3_dir / "table3_runs.csv")
    assert len(runs) == 72
    md = (table3_dir / "table3.md").read_text()
    for row in rows:
        assert int(row["n_ok"]) + int(row["n_failed"]) == int(row["n_runs"]) == 3
        key = (row["controller"], row["estimator"], row["preset"], float(row["process_noise"]), None,
               row["reading"])
        recs = records.get(key, [])
        assert len(recs) == int(row["n_ok"])  # only successful runs leave a record
        # The tip count, recounted from the records' true ZMP against the sole.
        tipped = [bool(np.any(margin(r["zmp_true"][:, 0], r.meta["heel_x"], r.meta["toe_x"]) < 0)) for r in recs]
        assert int(row["n_tipped"]) == sum(tipped)
        failed = [r for r in runs if r["configuration"] == row["configuration"] and r["reading"] == row["reading"]
                  and float(r["process_noise"]) == float(row["process_noise"]) and r["status"] == "failed"]
        assert len(failed) == int(row["n_failed"])
        if not recs:
            continue
        # Recompute eq. 34 from the true ZMP and the sole, not from meta.
        mz = [float(margin(r["zmp_true"][:, 0], r.meta["heel_x"], r.meta["toe_x"]).mean()) for r in recs]
        out = [float(np.mean(margin(r["zmp_true"][:, 0], r.meta["heel_x"], r.meta["toe_x"]) < 0))
               for r in recs]
        assert num(row["mzsm_mean"]) == pytest.approx(np.mean(mz), rel=1e-12, abs=1e-15)
        assert num(row["frac_outside_mean"]) == pytest.approx(np.mean(out), rel=1e-12, abs=1e-15)
        if len(recs) >= 2:
            mean, lo, hi = ci(mz)
            assert (num(row["mzsm_ci_low"]), num(row["mzsm_ci_high"])) == pytest.approx((lo, hi), rel=1e-9,
                                                                                       abs=1e-12)
            cell = f"{mean:.4f} [{lo:.4f}, {hi:.4f}]"
        else:
            cell = f"{np.mean(mz):.4f}"
        assert cell in md
        assert f"{row['n_ok']}/{row['n_failed']}" in md
        assert f"{row['n_tipped']}/{row['n_ok']} [" in md
    # The paper's values, in their own column.
    for value in ("0.0238", "-0.0003", "0.0347", "0.0040", "0.0346", "0.0341"):
        assert value in md
    pid = next(r for r in rows if r["configuration"] == "pid" and float(r["process_noise"]) == 0)
    assert float(pid["paper_mzsm"]) == 0.0238
    ctc = next(r for r in rows if r["configuration"] == "ctc")
    assert ctc["paper_mzsm"] == ""
    assert "## Reading `state`" in md and "## Reading `model`" in md and "## Reading `torque`" not in md
    # Markdown tables: per reading, header, rule, one line per configuration, same column count.
    table = [line for line in md.splitlines() if line.startswith("|")]
    assert len(table) == 2 * (2 + 6)
    assert len({line.count("|") for line in table}) == 1


@pytest.fixture(scope="module")
def filters_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("filters")
    code = cli(["filters", "--seeds", "3", "--estimators", "ekf,srukf,pf", "--particles", "50",
                "--out", str(out), "--jobs", "2", "--save-runs", str(out / "runs"), "--no-progress"])
    assert code == 0
    return out


def test_filters_files_match_records(filters_dir):
    rows = {r["estimator"]: r for r in read_csv(filters_dir / "filters.csv")}
    assert list(rows) == ["ekf", "srukf", "pf"]
    records = records_by(filters_dir / "runs")
    md = (filters_dir / "filters.md").read_text()
    for est, row in rows.items():
        recs = records.get(("t2flc", est, "paper", 1e-3, None, "model"), [])
        assert len(recs) == int(row["n_ok"]) and int(row["n_runs"]) == 3
        if not recs:
            assert row["mse_mean"] == ""
            continue
        err2 = np.array([((r["x_true"][:, :6] - r["x_est"][:, :6]) ** 2).mean(axis=0) for r in recs])
        for j in range(6):  # the paper's (1/Nr) sum_r, per sample
            assert num(row[f"mse_joint{j + 1}"]) == pytest.approx(err2[:, j].mean(), rel=1e-12)
        assert num(row["mse_mean"]) == pytest.approx(err2.mean(), rel=1e-12)
        assert num(row["mse_sum_joints"]) == pytest.approx(err2.mean(axis=0).sum(), rel=1e-12)
        assert 0 < num(row["time_estimator_mean_s"]) < num(row["time_run_mean_s"])
        if all(r.n_samples == 41 for r in recs):  # a fall ends a record early
            assert num(row["time_estimator_per_sample_s"]) == pytest.approx(
                num(row["time_estimator_mean_s"]) / 41, rel=1e-9)
        if len(recs) >= 2:
            mean, lo, hi = ci(list(err2.mean(axis=1)))
            assert f"{mean:.3e} [{lo:.3e}, {hi:.3e}]" in md
    assert float(rows["srukf"]["paper_mse"]) == 3.2e-4 and float(rows["ekf"]["paper_mse"]) == 5.5e-4
    assert float(rows["pf"]["paper_time_low_s"]) == 0.59
    assert "3.2e-04" in md and "5.5e-04" in md and "about as low as SRUKF" in md
    check_png(filters_dir / "figure3.png")
    check_png(filters_dir / "figure4.png")
    m = re.search(r"SRUKF run of seed (\d+)", md)
    assert m is not None


def test_filters_replay_mode_driver_matches_closed_loop(filters_dir, tmp_path):
    out = tmp_path / "replay"
    code = cli(["filters", "--seeds", "3", "--estimators", "srukf,ukf", "--driver", "srukf",
                "--out", str(out), "--jobs", "1", "--no-progress"])
    assert code == 0
    replay = {r["estimator"]: r for r in read_csv(out / "filters.csv")}
    closed = {r["estimator"]: r for r in read_csv(filters_dir / "filters.csv")}
    assert replay["srukf"]["mode"] == "replay" and replay["ukf"]["driver"] == "srukf"
    # Replaying the driving SRUKF on its own runs gives the closed loop's numbers.
    for col in ["mse_mean", "mzsm_mean", *[f"mse_joint{j}" for j in range(1, 7)]]:
        assert float(replay["srukf"][col]) == pytest.approx(float(closed["srukf"][col]), rel=1e-12)
    assert float(replay["ukf"]["mse_mean"]) == pytest.approx(float(replay["srukf"]["mse_mean"]), rel=1e-6)
    check_png(out / "figure3.png")


def test_sweep_files(tmp_path):
    code = cli(["sweep", "--configs", "ctc,t2flc+srukf", "--min", "1e-5", "--max", "1e-3",
                "--points", "3", "--seeds", "2", "--out", str(tmp_path), "--jobs", "2", "--no-progress"])
    assert code == 0
    rows = read_csv(tmp_path / "sweep.csv")
    assert [r["configuration"] for r in rows] == ["ctc"] * 3 + ["t2flc+srukf@paper"] * 3
    assert [float(r["variance"]) for r in rows] == pytest.approx([1e-5, 1e-4, 1e-3] * 2, rel=1e-12)
    assert all(float(r["process_noise"]) == float(r["measurement_noise"]) == float(r["variance"])
               for r in rows)
    runs = read_csv(tmp_path / "sweep_runs.csv")
    for row in rows:
        mine = [float(r["mzsm"]) for r in runs if r["configuration"] == row["configuration"]
                and float(r["process_noise"]) == float(row["variance"]) and r["status"] == "ok"]
        assert len(mine) == int(row["n_ok"])
        if mine:
            assert float(row["mzsm_mean"]) == pytest.approx(np.mean(mine), rel=1e-12, abs=1e-15)
    md = (tmp_path / "sweep.md").read_text()
    assert "Where each configuration breaks" in md and "t2flc+srukf@paper" in md
    check_png(tmp_path / "sweep.png")


def test_sweep_vary_process_holds_measurement_noise():
    from t2biped.experiments.configs import parse_config_list
    from t2biped.experiments.sweep import sweep_specs

    specs = sweep_specs(parse_config_list("ctc"), [1e-4, 1e-2], [0], vary="process", fixed=2e-3)
    assert [(s.config["process_noise"], s.config["measurement_noise"]) for s in specs] == [
        (1e-4, 2e-3), (1e-2, 2e-3)]


def test_break_points():
    from t2biped.experiments.sweep import break_points

    def row(v, mzsm, fell, n=4):
        return {"configuration": "c", "variance": v, "mzsm_mean": mzsm, "n_ok": n - fell,
                "n_fell": fell, "n_runs": n}

    rows = [row(1e-3, -0.01, 2), row(1e-5, 0.02, 0), row(1e-4, 0.01, 1)]
    assert break_points(rows, "c") == {"mzsm_negative": 1e-3, "first_fall": 1e-4, "half_fell": 1e-3}
    assert break_points([row(1e-5, 0.02, 0)], "c") == {"mzsm_negative": None, "first_fall": None,
                                                       "half_fell": None}


@pytest.mark.parametrize("argv, message", [
    (["sweep", "--configs", "t3flc"], "unknown controller 't3flc'"),
    (["sweep", "--configs", "ctc+kalman"], "unknown estimator 'kalman'"),
    (["sweep", "--min", "1e-2", "--max", "1e-4"], "--max"),
    (["sweep", "--min", "none"], "--min must be a variance > 0"),
    (["table3", "--noise", "loud"], "--noise"),
    (["table3", "--presets", "fancy"], "--presets"),
    (["filters", "--estimators", "ekf,kalman"], "unknown estimator 'kalman'"),
    (["table3", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"], "--jobs"),
])
def test_user_mistakes_raise_value_error(argv, message, capsys, tmp_path):
    assert cli([*argv, "--out", str(tmp_path), "--no-progress"]) == 2
    assert message in capsys.readouterr().err


def test_argparse_rejects_both_dask_options(tmp_path):
    with pytest.raises(SystemExit) as exc:
        cli(["table3", "--dask-local", "2", "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path)])
    assert exc.value.code == 2


def test_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert cli(["sweep", "--configs", "ctc", "--points", "1", "--min", "1e-4", "--max", "1e-4",
                "--seeds", "1", "--jobs", "1", "--out", str(f), "--no-progress"]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_scaling_benchmark_runs():
    from t2biped.experiments.bench import format_report, run_scaling_benchmark

    result = run_scaling_benchmark(workers=(1, 2), n_seeds=1, presets=("paper",))
    assert result["n_runs"] == 12 and result["identical_summaries"] is True
    assert [r["workers"] for r in result["rows"]] == [1, 2] and result["rows"][0]["speedup"] == 1.0
    text = format_report(result)
    assert "speed-up" in text and "identical across worker counts: yes" in text
    # bench runner's report: the 10-seed grid and the larger throughput grid, then the lockstep lines
    small, large = result, run_scaling_benchmark(workers=(1,), n_seeds=2, presets=("paper",))
    lockstep = {"n_runs": 600, "per_run_s": 13.1, "lockstep_s": 2.5, "speedup": 5.2, "identical": True,
                "walk_runs": 200, "walk_s": 0.6, "tune_eval_s": 0.09}
    report = format_report({"scaling": small, "scaling_large": large, "lockstep": lockstep})
    assert report.index("x 1 seeds = 12 runs") < report.index("x 2 seeds = 24 runs") < report.index("lockstep runner")

"""The results store, resume, interrupts and dead workers (issue 14).

Oracle everywhere: the files of an uninterrupted run. A resumed or
interrupted-then-resumed grid must give the same tables, byte for byte,
once the wall-clock columns (``time_*``) and the "Run on ... in T s" line
are taken out.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from t2biped.cli import main
from t2biped.experiments.runner import Backend, GridInterrupted, RunSpec, run_grid
from t2biped.experiments.store import ResultStore, StoreError, config_hash

SRC = Path(__file__).resolve().parents[1] / "src"
#: A small Table 3: 6 configurations x 2 noise levels x 4 seeds = 48 specs,
#: 30 runs (the noise-free cells are deterministic: one run each).
TABLE3 = ["table3", "--seeds", "4", "--presets", "paper", "--readings", "model", "--no-progress"]
from _tables import TABLES, comparable  # noqa: E402


def store_rows(path: Path) -> int:
    if not path.exists():
        return 0
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5)
    try:
        return db.execute("SELECT count(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:  # table not created yet
        return 0
    finally:
        db.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted Table 3 (serial), the oracle of every test here."""
    out = tmp_path_factory.mktemp("reference")
    assert main([*TABLE3, "--jobs", "1", "--out", str(out)]) == 0
    return out


# --------------------------------------------------------------------------
# the store itself
# --------------------------------------------------------------------------

def _specs(**options) -> list[RunSpec]:
    specs = []
    for noise in (0.0, 1e-3):
        cfg = {"controller": "t2flc", "estimator": "srukf", "preset": "paper",
               "process_noise": noise, "measurement_noise": noise}
        specs += [RunSpec(cfg, seed, group=f"t2flc+srukf w={noise}", options=dict(options))
                  for seed in range(3)]
    specs.append(RunSpec({"controller": "ctc", "estimator": "none", "kp": -1.0}, 9, group="bad-kp"))
    return specs


def _outcome(grid):
    return [(r.index, r.group, r.seed, r.summary, r.error_type, r.error, r.fell, r.deduplicated)
            for r in grid.results]


def test_store_round_trips_summaries_failures_and_copies_exactly(tmp_path):
    path = tmp_path / "results.sqlite"
    first = run_grid(_specs(), Backend(jobs=1), progress=False, store=path)
    # 3 deterministic seeds are one run, 3 noisy runs, 1 failure
    assert store_rows(path) == 5
    again = run_grid(_specs(), Backend(jobs=1), progress=False, store=path, resume=True)
    assert again.n_from_store == 5 and all(r.from_store or r.deduplicated for r in again.results)
    assert _outcome(again) == _outcome(first)
    # exact types too: ints stay ints, bools bools, the per-joint list a list of floats
    for a, b in zip(first.results, again.results):
        if a.ok:
            assert {k: type(v) for k, v in a.summary.items()} == {k: type(v) for k, v in b.summary.items()}
            assert a.timing == b.timing or b.deduplicated
    failed = [r for r in again.results if not r.ok]
    assert [(r.group, r.error_type) for r in failed] == [("bad-kp", "ParameterError")]


def test_resume_with_save_runs_reruns_only_the_runs_whose_record_is_missing(tmp_path):
    records = tmp_path / "records"
    path = tmp_path / "s.sqlite"
    specs = _specs(save_dir=str(records))[3:6]
    first = run_grid(specs, Backend(jobs=1), progress=False, store=path)
    assert all(r.saved and Path(r.saved).is_file() for r in first.results)
    Path(first.results[1].saved).unlink()
    again = run_grid(specs, Backend(jobs=1), progress=False, store=path, resume=True)
    assert [r.from_store for r in again.results] == [True, False, True]
    assert [r.saved for r in again.results] == [r.saved for r in first.results]
    assert [r.summary for r in again.results] == [r.summary for r in first.results]
    assert Path(first.results[1].saved).is_file()
    # without save_dir the stored runs are used, and no record path is claimed
    plain = run_grid(_specs()[3:6], Backend(jobs=1), progress=False, store=path, resume=True)
    assert plain.n_from_store == 3 and all(r.saved is None for r in plain.results)


def test_key_is_configuration_seed_and_result_options_not_the_record_folder():
    spec = _specs()[3]
    same = RunSpec(dict(spec.config), spec.seed, group="another label", options={"save_dir": "/x"})
    assert config_hash(same) == config_hash(spec)
    assert config_hash(RunSpec(dict(spec.config, preset="calibrated"), spec.seed)) != config_hash(spec)
    replay = RunSpec(dict(spec.config), spec.seed, kind="replay", options={"replay_estimator": "ukf"})
    assert config_hash(replay) != config_hash(RunSpec(dict(spec.config), spec.seed, kind="replay",
                                                      options={"replay_estimator": "ekf"}))


def test_rows_of_another_version_or_code_are_not_used(tmp_path):
    path = tmp_path / "s.sqlite"
    run_grid(_specs()[3:5], Backend(jobs=1), progress=False, store=path)
    db = sqlite3.connect(path)
    db.execute("UPDATE runs SET code = 'edited-source'")
    db.commit()
    db.close()
    grid = run_grid(_specs()[3:5], Backend(jobs=1), progress=False, store=path, resume=True)
    assert grid.n_from_store == 0 and store_rows(path) == 4


def test_a_file_that_is_not_a_store_is_a_usage_error(tmp_path, capsys):
    bad = tmp_path / "notes.txt"
    bad.write_text("not a database\n" * 100)
    with pytest.raises(StoreError, match="notes.txt"):
        ResultStore(bad)
    assert main([*TABLE3, "--jobs", "1", "--out", str(tmp_path / "o"), "--store", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "notes.txt" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("flags, message", [
    (["--resume", "--fresh"], "--fresh"),
    (["--no-store", "--resume"], "--no-store"),
])
def test_conflicting_store_flags_are_usage_errors(flags, message, tmp_path, capsys):
    assert main([*TABLE3, "--out", str(tmp_path), *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# --------------------------------------------------------------------------
# resume
# --------------------------------------------------------------------------

def test_resume_after_losing_part_of_the_store_gives_the_same_tables(reference, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(reference / "results.sqlite", out / "results.sqlite")
    db = sqlite3.connect(out / "results.sqlite")
    n = db.execute("SELECT count(*) FROM runs").fetchone()[0]
    db.execute("DELETE FROM runs WHERE seed IN (0, 3)")  # also the deterministic cells' run
    db.commit()
    kept = db.execute("SELECT count(*) FROM runs").fetchone()[0]
    db.close()
    assert 0 < kept < n == 30
    capsys.readouterr()
    assert main([*TABLE3, "--jobs", "2", "--out", str(out), "--resume"]) == 0
    assert f"{kept} taken from" in capsys.readouterr().out
    assert comparable(out) == comparable(reference)
    assert "(det.)" in (out / "table3.md").read_text()  # the copies came back as copies
    assert store_rows(out / "results.sqlite") == n
    # --fresh starts from an empty store
    assert main([*TABLE3, "--jobs", "1", "--out", str(out), "--fresh"]) == 0
    assert "taken from" not in capsys.readouterr().out
    assert comparable(out) == comparable(reference)


# --------------------------------------------------------------------------
# interrupts, in a real process
# --------------------------------------------------------------------------

def _start(args: list[str], delay: float | None = None) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(SRC), OPENBLAS_NUM_THREADS="1")
    if delay is not None:
        env["T2BIPED_TEST_CHUNK_DELAY_S"] = str(delay)
    return subprocess.Popen([sys.executable, "-m", "t2biped", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)


@pytest.mark.parametrize("where, signum, group", [
    (["--jobs", "1"], signal.SIGINT, False),
    (["--jobs", "2"], signal.SIGINT, True),   # a terminal's Ctrl-C: the whole process group, workers too
    (["--jobs", "2"], signal.SIGTERM, False),
    (["--dask-local", "2"], signal.SIGINT, True),
], ids=["serial-SIGINT", "joblib-Ctrl-C", "joblib-SIGTERM", "dask-Ctrl-C"])
def test_an_interrupted_grid_keeps_its_runs_and_resumes_to_the_same_tables(
        reference, tmp_path, where, signum, group):
    out = tmp_path / "out"
    proc = _start([*TABLE3, *where, "--out", str(out)], delay=0.5)
    try:
        deadline = time.monotonic() + 30
        while store_rows(out / "results.sqlite") == 0 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        assert store_rows(out / "results.sqlite") > 0
        (os.killpg if group else os.kill)(proc.pid, signum)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    resume = [line for line in stderr.splitlines() if "To resume:" in line]
    assert len(resume) == 1 and resume[0].endswith("--resume")
    assert signal.Signals(signum).name in resume[0]
    md = (out / "table3.md").read_text()
    first = md.splitlines()[0]
    assert first.startswith("PARTIAL: ") and "of 48 runs" in first
    k = int(first.split()[1])
    assert 0 < k < 48
    # every finished run is in the store, and exported in table3_runs.csv
    runs = list(csv.DictReader(io.StringIO((out / "table3_runs.csv").read_text())))
    assert len(runs) == k
    assert store_rows(out / "results.sqlite") == sum(1 for r in runs if r["deduplicated"] == "0")
    # the command printed resumes (run here in this process, serially for
    # the Dask case: a second cluster would only cost time)
    argv = resume[0].split("To resume: ", 1)[1].split()
    argv = argv[argv.index("t2biped") + 1:]
    assert argv == [*TABLE3, *where, "--out", str(out), "--resume"]
    if "--dask-local" in argv:
        argv[argv.index("--dask-local"):argv.index("--dask-local") + 2] = ["--jobs", "1"]
    assert main(argv) == 0
    assert comparable(out) == comparable(reference)


SLOW_IMPORT = """
import sys, time
class SlowPinocchio:
    def find_spec(self, name, path=None, target=None):
        if name == "pinocchio":
            sys.meta_path.remove(self)
            print("importing pinocchio", file=sys.stderr, flush=True)
            time.sleep(20)
sys.meta_path.insert(0, SlowPinocchio())
from t2biped.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("command", [["run", "--out", "run.npz"], ["replay", "--html", "x.html", "run.npz"]])
def test_run_and_replay_interrupted_while_importing_exit_130_with_one_line(command, tmp_path):
    """Ctrl-C while the heavy modules load (made slow here): main's handler,
    not a traceback from the import machinery."""
    env = dict(os.environ, PYTHONPATH=str(SRC), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", SLOW_IMPORT, *command], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr.readline() == "importing pinocchio\n"
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, (stdout, stderr)
    assert stderr.strip() == f"t2biped {command[0]}: interrupted by SIGINT"
    assert list(tmp_path.iterdir()) == []


def test_library_grid_raises_grid_interrupted_with_the_finished_runs(monkeypatch, tmp_path):
    from t2biped.experiments import runner

    calls = []
    real = runner.run_chunk

    def chunk_then_ctrl_c(chunk):
        calls.append(len(chunk))
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGINT)  # delivered to the main thread: this one
        return real(chunk)

    monkeypatch.setattr(runner, "run_chunk", chunk_then_ctrl_c)
    before = signal.getsignal(signal.SIGINT)
    path = tmp_path / "s.sqlite"
    with pytest.raises(GridInterrupted) as info:
        run_grid(_specs(), Backend(jobs=1, chunk_size=2), progress=False, store=path)
    grid = info.value.grid
    assert isinstance(info.value, KeyboardInterrupt)
    assert grid.interrupted == "SIGINT" and grid.partial and grid.n_specs == 7
    assert store_rows(path) == sum(1 for r in grid.results if not r.deduplicated) > 0
    assert signal.getsignal(signal.SIGINT) is before  # restored


# --------------------------------------------------------------------------
# a worker that dies
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def serial_outcome():
    return _outcome(run_grid(_specs(), Backend(jobs=1), progress=False))


def test_a_killed_loky_worker_is_replaced_and_its_chunks_resubmitted(tmp_path, capsys, serial_outcome):
    marker = tmp_path / "killed-once"
    grid = run_grid(_specs(test_kill_once=str(marker)), Backend(jobs=2, chunk_size=2), progress=False,
                    store=tmp_path / "s.sqlite")
    assert marker.exists()
    assert grid.retries == 1 and "worker process died" in grid.retry_notes[0]
    assert "resubmitting" in capsys.readouterr().err
    assert _outcome(grid) == serial_outcome


def test_retries_exhausted_leave_transient_failures_that_resume_completes(tmp_path, serial_outcome):
    marker = tmp_path / "killed-once"
    path = tmp_path / "s.sqlite"
    specs = _specs(test_kill_once=str(marker))
    grid = run_grid(specs, Backend(jobs=2, chunk_size=2, retries=0), progress=False, store=path)
    lost = [r for r in grid.results if r.transient]
    assert lost and all(r.error_type == "TerminatedWorkerError" and "--resume" in r.error for r in lost)
    assert store_rows(path) == sum(1 for r in grid.results if not (r.transient or r.deduplicated))
    resumed = run_grid(specs, Backend(jobs=2, chunk_size=2, retries=0), progress=False, store=path,
                       resume=True)
    assert resumed.retries == 0 and _outcome(resumed) == serial_outcome


def test_dask_reschedules_the_chunk_of_a_killed_worker(tmp_path, serial_outcome):
    pytest.importorskip("distributed")
    marker = tmp_path / "killed-once"
    t0 = time.monotonic()
    grid = run_grid(_specs(test_kill_once=str(marker)), Backend(dask_local=2, chunk_size=2),
                    progress=False, store=tmp_path / "s.sqlite")
    assert marker.exists() and time.monotonic() - t0 < 60
    assert _outcome(grid) == serial_outcome
    assert store_rows(tmp_path / "s.sqlite") == 5

"""The results store under faults: full disk, a held lock, read-only,
I/O errors, files that are not ours, device nodes, tampered rows (issue 23).

Oracle: the tables of an uninterrupted run. A grid stopped by a store
fault must write PARTIAL tables from the committed runs, print one line
naming the cause and the resume command, exit 75 (retryable) or 2 (the
user's to fix), and ``--resume`` once the fault is gone must give the
uninterrupted tables exactly.
"""

from __future__ import annotations

import csv
import io
import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from t2biped.cli import main
from t2biped.experiments import runner
from t2biped.experiments.store import (EXIT_TEMPFAIL, ResultStore, StoreError, StoreUnavailable,
                                       _unavailable)

SRC = Path(__file__).resolve().parents[1] / "src"
#: 4 Table 3 configurations... x 2 noise levels x 2 seeds = 24 specs, 18 runs, ~1 s serially.
TABLE3 = ["table3", "--seeds", "2", "--presets", "paper", "--readings", "model", "--no-progress",
          "--jobs", "1"]
from _tables import TABLES, comparable  # noqa: E402


def store_rows(path: Path) -> int:
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5)
    try:
        return db.execute("SELECT count(*) FROM runs").fetchone()[0]
    finally:
        db.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reference")
    assert main([*TABLE3, "--out", str(out)]) == 0
    return out


@pytest.fixture(autouse=True)
def fast_backoff(monkeypatch):
    monkeypatch.setattr(runner, "STORE_RETRY_BACKOFF_S", 0.05)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def _fail_writes(monkeypatch, error: str, *, from_call: int, until_call: int | None = None) -> list[int]:
    """Make ResultStore._write raise ``sqlite3.OperationalError(error)`` on
    calls from_call..until_call (1-based); returns the list of call sizes."""
    calls: list[int] = []
    real = ResultStore._write

    def write(self, rows):
        calls.append(len(rows))
        n = len(calls)
        if n >= from_call and (until_call is None or n <= until_call):
            self._db.execute("BEGIN IMMEDIATE")  # as SQLite does: fail inside the transaction
            raise sqlite3.OperationalError(error)
        return real(self, rows)

    monkeypatch.setattr(ResultStore, "_write", write)
    return calls


def _resume_argv(line: str) -> list[str]:
    assert "To resume: " in line and line.endswith("--resume")
    argv = line.split("To resume: ", 1)[1].split()
    return argv[argv.index("t2biped") + 1:]


# --------------------------------------------------------------------------
# a failing commit stops the grid like an interrupt
# --------------------------------------------------------------------------

@pytest.mark.parametrize("error, cause, status", [
    ("database or disk is full", "disk full", EXIT_TEMPFAIL),
    ("disk I/O error", "I/O error", EXIT_TEMPFAIL),
    ("attempt to write a readonly database", "read-only", 2),
])
def test_a_failing_commit_writes_partial_tables_and_the_resume_line(
        reference, tmp_path, monkeypatch, capsys, error, cause, status):
    out = tmp_path / "o"
    calls = _fail_writes(monkeypatch, error, from_call=3)
    assert main([*TABLE3, "--out", str(out)]) == status
    # two chunks committed, the third tried twice (one retry), then the grid stopped
    assert len(calls) == 4 and calls[2] == calls[3]
    line = _one_line(capsys.readouterr().err)
    assert f"results store {out / 'results.sqlite'}: {cause}" in line
    assert "stopped after" in line and "retried once" in line and "PARTIAL" in line
    assert "delete" not in line
    md = (out / "table3.md").read_text()
    first = md.splitlines()[0]
    assert first.startswith("PARTIAL: ") and "of 24 runs" in first and cause in first
    runs = list(csv.DictReader(io.StringIO((out / "table3_runs.csv").read_text())))
    committed = store_rows(out / "results.sqlite")
    assert committed == calls[0] + calls[1]
    assert sum(1 for r in runs if r["deduplicated"] == "0") == committed  # the tables = the store
    monkeypatch.undo()
    assert main(_resume_argv(line)) == 0
    assert comparable(out) == comparable(reference)


def test_a_fault_that_clears_on_the_retry_loses_nothing(reference, tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    calls = _fail_writes(monkeypatch, "database or disk is full", from_call=2, until_call=2)
    assert main([*TABLE3, "--out", str(out)]) == 0
    assert calls[1] == calls[2]  # the same chunk again
    assert "Traceback" not in capsys.readouterr().err
    assert comparable(out) == comparable(reference)


def test_library_grid_raises_the_fault_with_the_committed_runs(tmp_path, monkeypatch):
    from t2biped.experiments.runner import Backend, RunSpec, run_grid

    cfg = {"controller": "t2flc", "estimator": "srukf", "preset": "paper",
           "process_noise": 1e-3, "measurement_noise": 1e-3}
    specs = [RunSpec(cfg, seed, group="g") for seed in range(4)]
    _fail_writes(monkeypatch, "database or disk is full", from_call=2)
    with pytest.raises(StoreUnavailable, match="disk full") as info:
        run_grid(specs, Backend(jobs=1, chunk_size=2), progress=False, store=tmp_path / "s.sqlite")
    grid = info.value.grid
    assert info.value.retryable and info.value.exit_status == 75
    assert grid.store_fault == "disk full" and grid.partial
    assert [r.seed for r in grid.results] == [0, 1]
    assert store_rows(tmp_path / "s.sqlite") == 2


RLIMIT_RUN = textwrap.dedent("""
    import resource, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # write() then fails with EFBIG
    from t2biped.cli import main
    from t2biped.experiments import runner
    runner.STORE_RETRY_BACKOFF_S = 0.05
    limit = int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    sys.exit(main(sys.argv[2:]))
""")


def test_a_file_size_limit_hit_by_the_store_stops_the_grid_with_status_75(reference, tmp_path):
    """A real SQLite write error (no monkeypatch): the WAL outgrows
    RLIMIT_FSIZE in a subprocess, while the small table files still fit."""
    out = tmp_path / "o"
    out.mkdir()
    env = dict(os.environ, PYTHONPATH=str(SRC), OPENBLAS_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.run([sys.executable, "-c", RLIMIT_RUN, str(48 * 1024), *TABLE3, "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == EXIT_TEMPFAIL, proc.stderr
    line = _one_line(proc.stderr)
    assert "I/O error" in line or "disk full" in line
    first = (out / "table3.md").read_text().splitlines()[0]
    assert first.startswith("PARTIAL: ")
    assert main(_resume_argv(line)) == 0
    assert comparable(out) == comparable(reference)


# --------------------------------------------------------------------------
# a lock held by another process
# --------------------------------------------------------------------------

HOLD_LOCK = ("import sqlite3, sys, time; db = sqlite3.connect(sys.argv[1], isolation_level=None); "
             "db.execute('BEGIN IMMEDIATE'); print('held', flush=True); time.sleep(60)")


def _hold_lock(path: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "held\n"
    return proc


def _release(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait()


def test_a_lock_held_mid_grid_beyond_store_timeout_stops_it_naming_the_pid(
        reference, tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    holder: list[subprocess.Popen] = []
    real = ResultStore.put

    def put(self, results):
        if len(holder) == 0 and store_rows(self.path) > 0:  # a chunk is in: take the lock now
            holder.append(_hold_lock(self.path))
        return real(self, results)

    monkeypatch.setattr(ResultStore, "put", put)
    try:
        assert main([*TABLE3, "--out", str(out), "--store-timeout", "0.2"]) == EXIT_TEMPFAIL
    finally:
        for proc in holder:
            _release(proc)
    line = _one_line(capsys.readouterr().err)
    assert f"locked by PID {holder[0].pid}" in line and "--store-timeout" in line
    assert (out / "table3.md").read_text().startswith("PARTIAL: ")
    monkeypatch.undo()
    argv = _resume_argv(line)
    assert argv[argv.index("--store-timeout") + 1] == "0.2"
    assert main(argv) == 0
    assert comparable(out) == comparable(reference)


def test_a_store_locked_at_open_is_ours_not_a_foreign_file(reference, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    path = out / "results.sqlite"
    ResultStore(path).close()
    proc = _hold_lock(path)
    try:
        assert main([*TABLE3, "--out", str(out), "--store-timeout", "0.2"]) == EXIT_TEMPFAIL
    finally:
        _release(proc)
    line = _one_line(capsys.readouterr().err)
    assert f"locked by PID {proc.pid}" in line
    assert "not a t2biped results store" not in line and "delete" not in line


def test_a_read_only_store_at_open_gets_no_destructive_advice(tmp_path, monkeypatch, capsys):
    """Read-only is simulated (the tests may run as root, who writes
    anything): SQLite's SQLITE_READONLY at the first write of the open."""
    path = tmp_path / "results.sqlite"
    ResultStore(path).close()
    real = ResultStore._setup

    def setup(self):
        raise sqlite3.OperationalError("attempt to write a readonly database")

    monkeypatch.setattr(ResultStore, "_setup", setup)
    assert main([*TABLE3, "--out", str(tmp_path), "--resume"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "read-only" in line and "rows are intact" in line
    assert "not a t2biped results store" not in line and "delete" not in line
    monkeypatch.setattr(ResultStore, "_setup", real)
    assert store_rows(path) == 0  # untouched


def test_sqlite_errors_are_classified_by_their_code_name():
    def err(message, name):
        exc = sqlite3.OperationalError(message)
        exc.sqlite_errorname = name
        return exc

    cases = [("x", "SQLITE_FULL", "disk full", True), ("x", "SQLITE_BUSY", "locked by", True),
             ("x", "SQLITE_READONLY_DBMOVED", "read-only", False), ("x", "SQLITE_IOERR_WRITE", "I/O error", True)]
    for message, name, cause, retryable in cases:
        exc = _unavailable(Path("s.sqlite"), err(message, name), "writing", 3.0)
        assert exc.cause.startswith(cause) and exc.retryable is retryable
        assert exc.exit_status == (75 if retryable else 2)


# --------------------------------------------------------------------------
# files that are not a store
# --------------------------------------------------------------------------

def test_dev_null_as_store_is_refused_and_nothing_is_written_beside_it(tmp_path, capsys):
    journal = Path("/dev/null-journal")
    existed = journal.exists()
    for extra in ([], ["--fresh"]):
        assert main([*TABLE3, "--out", str(tmp_path / "o"), "--store", "/dev/null", *extra]) == 2
        line = _one_line(capsys.readouterr().err)
        assert "--store /dev/null is a device, not a regular file" in line
    assert Path("/dev/null").exists() and Path("/dev/null").is_char_device()
    assert journal.exists() == existed
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())
    with pytest.raises(StoreError, match="a device"):
        ResultStore("/dev/null")


def test_a_fifo_as_store_is_refused(tmp_path, capsys):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert main([*TABLE3, "--out", str(tmp_path / "o"), "--store", str(fifo)]) == 2
    assert "is a FIFO, not a regular file" in _one_line(capsys.readouterr().err)


def test_a_runs_table_of_another_layout_is_refused_at_open(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    db = sqlite3.connect(out / "results.sqlite")
    db.execute("CREATE TABLE runs(a, b)")
    db.commit()
    db.close()
    assert main([*TABLE3, "--out", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "not a t2biped results store" in line and "another layout" in line
    assert not (out / "table3.md").exists()


# --------------------------------------------------------------------------
# tampered rows
# --------------------------------------------------------------------------

@pytest.mark.parametrize("column, value, why", [
    ("summary", "[1,2,3]", "summary is a JSON list, not an object"),
    ("timing", "[]", "timing is not an object of numbers"),
    ("summary", "{not json", "summary is not valid JSON"),
    ("summary", '{"mzsm": 1}', "summary lacks"),
    ("timing", '{"total_s": "slow"}', "timing is not an object of numbers"),
])
def test_a_tampered_row_stops_resume_with_one_line_naming_store_and_row(
        reference, tmp_path, capsys, column, value, why):
    out = tmp_path / "o"
    out.mkdir()
    path = out / "results.sqlite"
    path.write_bytes((reference / "results.sqlite").read_bytes())
    db = sqlite3.connect(path)
    db.execute(f"UPDATE runs SET {column}=? WHERE rowid=1", (value,))
    db.commit()
    db.close()
    assert main([*TABLE3, "--out", str(out), "--resume"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"results store {path}: row 1 (" in line and why in line
    # without --resume the row is replaced and the tables are right again
    assert main([*TABLE3, "--out", str(out)]) == 0
    assert comparable(out) == comparable(reference)


def test_tables_that_do_not_fit_on_the_disk_give_the_resume_line_and_75(reference, tmp_path, monkeypatch, capsys):
    """A disk that fills up after the last commit: the tables cannot be
    written, the runs are all in the store; the resume writes them."""
    import errno

    from t2biped.experiments import output

    real = output.stage

    def stage(path, data, **kw):
        if str(path).endswith("table3.md"):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data, **kw)

    out = tmp_path / "o"
    monkeypatch.setattr(output, "stage", stage)
    assert main([*TABLE3, "--out", str(out)]) == EXIT_TEMPFAIL
    line = _one_line(capsys.readouterr().err)
    assert "No space left on device" in line and "no table was changed" in line
    assert not any((out / name).exists() for name in TABLES)  # none half-replaced
    monkeypatch.undo()
    assert main(_resume_argv(line)) == 0
    assert "18 taken from" in capsys.readouterr().out
    assert comparable(out) == comparable(reference)


def test_a_read_error_during_resume_names_the_store(reference, tmp_path, monkeypatch, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "results.sqlite").write_bytes((reference / "results.sqlite").read_bytes())

    class Locked:
        def __init__(self, db):
            self._db = db

        def execute(self, sql, *args):
            if sql.startswith("SELECT rowid, summary"):
                raise sqlite3.OperationalError("database is locked")
            return self._db.execute(sql, *args)

        def __getattr__(self, name):
            return getattr(self._db, name)

    real_setup = ResultStore._setup

    def setup(self):
        real_setup(self)
        self._db = Locked(self._db)

    monkeypatch.setattr(ResultStore, "_setup", setup)
    assert main([*TABLE3, "--out", str(out), "--resume", "--store-timeout", "0.1"]) == EXIT_TEMPFAIL
    line = _one_line(capsys.readouterr().err)
    assert "locked by" in line and "while reading" in line and "waited 0.1 s" in line

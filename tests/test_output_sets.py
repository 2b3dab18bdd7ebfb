"""Output sets replaced as a unit, and the experiments' path options.

A set of result files (table3.csv, table3.md, table3_runs.csv; filters and
sweep alike) is written to temporary files first and renamed only when
every one is complete: if any write fails, no target changes, no temporary
file is left, and the error names the file that failed.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

import t2biped.experiments.output as output
from t2biped.cli import main
from t2biped.records.safe_files import TEMP_PREFIX

OLD = {"table3.csv": "old csv", "table3.md": "old md", "table3_runs.csv": "old runs"}


def contents(folder: Path) -> dict[str, str]:
    """The folder's files, but the results store: it is not part of the set
    (each chunk's runs are committed to it as soon as they finish)."""
    return {p.name: p.read_text() for p in sorted(folder.iterdir())
            if not p.name.startswith("results.sqlite")}


@pytest.fixture
def failing_write(monkeypatch):
    """Make the real write of the file named ``failing_write.name`` run out of
    disk space halfway (the real stage() does the cleaning and naming)."""
    real_stage = output.stage

    class Control:
        name: str | None = None

    def stage(path, data, **kwargs):
        if Path(path).name == Control.name:
            payload = data.encode() if isinstance(data, str) else bytes(data)

            def write_half(fh):
                fh.write(payload[: len(payload) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            return real_stage(path, write_half, **kwargs)
        return real_stage(path, data, **kwargs)

    monkeypatch.setattr(output, "stage", stage)
    return Control


def write_table3_like(out: Path) -> list[Path]:
    """What table3.write_table3 does: two CSVs and a Markdown file, in turn."""
    return [output.write_csv(out / "table3.csv", [{"a": 1.5}], ["a"]),
            output.atomic_write_text(out / "table3.md", "| a |"),
            output.write_csv(out / "table3_runs.csv", [{"b": 2}], ["b"])]


@pytest.mark.parametrize("failing", sorted(OLD))
def test_a_failed_write_changes_no_file_of_the_set(failing, tmp_path, failing_write):
    for name, text in OLD.items():
        (tmp_path / name).write_text(text)
    failing_write.name = failing
    with pytest.raises(OSError) as exc:
        with output.output_set():
            write_table3_like(tmp_path)
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(tmp_path / failing)
    assert contents(tmp_path) == OLD  # nothing new, nothing half-written, no temporary file


def test_a_failed_first_write_of_a_new_set_leaves_nothing(tmp_path, failing_write):
    failing_write.name = "table3_runs.csv"
    with pytest.raises(OSError):
        with output.output_set():
            write_table3_like(tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_an_error_between_writes_changes_nothing(tmp_path):
    for name, text in OLD.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(RuntimeError, match="figure"):
        with output.output_set():
            write_table3_like(tmp_path)
            raise RuntimeError("figure rendering failed")
    assert contents(tmp_path) == OLD


def test_a_complete_set_replaces_every_file(tmp_path):
    for name, text in OLD.items():
        (tmp_path / name).write_text(text)
    with output.output_set() as written:
        paths = write_table3_like(tmp_path)
        staged = contents(tmp_path)  # staged only, until the block ends
        assert {k: v for k, v in staged.items() if not k.startswith(TEMP_PREFIX)} == OLD
        with output.output_set():  # nested: joins the outer set
            output.atomic_write_text(tmp_path / "table3.md", "second")  # the last write wins
    assert written == paths[:1] + paths[2:] + paths[1:2]
    new = contents(tmp_path)
    assert new["table3.md"] == "second" and new["table3.csv"] == "a\n1.5\n"
    assert not any(name.startswith(TEMP_PREFIX) for name in new)


def test_writes_outside_a_set_are_immediate(tmp_path):
    output.atomic_write_text(tmp_path / "x.md", "now")
    assert (tmp_path / "x.md").read_text() == "now"


def test_cli_table3_keeps_the_old_set_when_a_write_fails(tmp_path, failing_write, capsys):
    """The real table3 (one seed, one preset, no noise, serial)."""
    for name, text in OLD.items():
        (tmp_path / name).write_text(text)
    failing_write.name = "table3_runs.csv"
    code = main(["table3", "--seeds", "1", "--presets", "paper", "--noise", "none", "--jobs", "1",
                 "--no-progress", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    # a full disk is worth retrying (issue 23): 75, and the runs are in the store
    assert code == 75, err
    assert "No space left on device" in err and str(tmp_path / "table3_runs.csv") in err
    assert err.count("\n") == 1 and err.rstrip().endswith("--resume")
    assert ".tmp" not in err and "Traceback" not in err
    assert contents(tmp_path) == OLD
    # and without the failure the whole set is replaced
    failing_write.name = None
    assert main(["table3", "--seeds", "1", "--presets", "paper", "--noise", "none", "--jobs", "1",
                 "--no-progress", "--out", str(tmp_path)]) == 0
    assert all(contents(tmp_path)[name] != text for name, text in OLD.items())


# --- --out / --save-runs / --particles --------------------------------------------------

@pytest.mark.parametrize("command", ["table3", "filters", "sweep"])
def test_save_runs_that_is_a_file_names_save_runs(command, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main([command, "--seeds", "1", "--jobs", "1", "--no-progress", "--out", str(tmp_path / "o"),
                 "--save-runs", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--save-runs" in err and "--out" not in err and str(f) in err
    assert not (tmp_path / "o").exists() and f.read_text() == "x"


@pytest.mark.parametrize("command", ["table3", "filters", "sweep"])
def test_out_that_is_a_file_names_out(command, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main([command, "--seeds", "1", "--jobs", "1", "--no-progress", "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "not a directory" in err and "Traceback" not in err


def test_ensure_dir_names_what_it_checks(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValueError, match=r"^--save-runs .*file exists and is a regular file"):
        output.ensure_dir(f, "--save-runs")
    with pytest.raises(ValueError, match=r"^output folder .*not a directory"):
        output.ensure_dir(f)


@pytest.mark.parametrize("particles", ["1", "0", "-3"])
def test_particles_below_2_is_a_usage_error_before_any_run(particles, monkeypatch, capsys):
    import t2biped.experiments.filters as filters

    monkeypatch.setattr(filters, "run_filters", lambda *a, **k: pytest.fail("runs started"))
    with pytest.raises(SystemExit) as exc:
        main(["filters", "--particles", particles, "--seeds", "1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--particles" in err and "at least 2 particles" in err

"""Paths of every file t2biped writes or reads (t2biped.records.safe_files).

One class of fault per test, checked against every writer (run records,
HTML pages, tables, URDFs, presets) or reader: non-regular targets
(FIFO, /dev/null, socket) are refused and left as they are, non-regular
inputs are refused without blocking, a failed write leaves no temporary
file and names the target, empty paths are refused before any work, and
valid long names work.

/dev/null is never replaced even if a check regresses: the autouse fixture
below makes every rename or temporary file under /dev fail the test (these
tests may run as root, who could replace it).
"""

from __future__ import annotations

import errno
import os
import signal
import socket
import stat
import tempfile
from pathlib import Path

import pytest

import t2biped.records.safe_files as fileio
from t2biped.errors import PathError, URDFError
from t2biped.experiments import output
from t2biped.records.run_files import RunFileError, load_run, read_header, save_run
from t2biped.records.safe_files import TEMP_PREFIX, atomic_write, check_input_file, check_output_path
from t2biped.robot import urdf
from t2biped.tuning import calibrate
from t2biped.viz.demo import demo_record

DEV_NULL = "/dev/null"


@pytest.fixture(autouse=True)
def protect_dev(monkeypatch):
    """Fail loudly instead of replacing anything in /dev."""
    real_replace, real_rename, real_mkstemp = os.replace, os.rename, tempfile.mkstemp

    def guarded(real):
        def call(src, dst, *args, **kwargs):
            assert not os.fspath(dst).startswith("/dev/"), f"test tried to replace {dst}"
            return real(src, dst, *args, **kwargs)
        return call

    def mkstemp(*args, dir=None, **kwargs):
        assert dir is None or not os.fspath(dir).startswith("/dev"), f"temp file in {dir}"
        return real_mkstemp(*args, dir=dir, **kwargs)

    monkeypatch.setattr(os, "replace", guarded(real_replace))
    monkeypatch.setattr(os, "rename", guarded(real_rename))
    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    yield
    assert stat.S_ISCHR(os.stat(DEV_NULL).st_mode), "/dev/null is no longer a device"


@pytest.fixture
def alarm():
    """Turn a read that blocks (a FIFO opened for reading) into a failure."""
    def on_alarm(signum, frame):
        raise TimeoutError("blocked reading a non-regular file")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(20)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def record():
    return demo_record(9, 0.025)


def shipped_calibrated() -> dict:
    import tomllib

    from t2biped.fuzzy.preset import PRESET_DIR

    with open(PRESET_DIR / "calibrated.toml", "rb") as fh:
        return tomllib.load(fh)


@pytest.fixture
def fast_calibration(monkeypatch):
    """write_calibrated without the (long) calibration."""
    monkeypatch.setattr(calibrate, "calibrated_preset_dict", shipped_calibrated)


def listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def no_temp_files(folder: Path) -> bool:
    return not any(p.name.startswith(TEMP_PREFIX) or p.name.endswith(".tmp") for p in folder.iterdir())


# Every writer, as f(path) -> path written. A path that is a folder stands
# for the folder write_all writes biped7.urdf into.
def _write_run(path, record):
    return save_run(record, path)


def _write_html(path, record):
    from t2biped.viz import export_html

    return export_html(record, path)


WRITERS = {
    "save_run": _write_run,
    "export_html": _write_html,
    "atomic_write": lambda path, record: atomic_write(path, b"data"),
    "atomic_write_text": lambda path, record: output.atomic_write_text(path, "text"),
    "write_csv": lambda path, record: output.write_csv(path, [{"a": 1.0}], ["a"]),
    "save_figure": lambda path, record: output.save_figure(_figure(), path),
    "write_calibrated": lambda path, record: calibrate.write_calibrated(path),
}


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1])
    return fig


def make_special(kind: str, path: Path) -> Path:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "socket":
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.bind(str(path))
        sock.close()
    else:
        raise AssertionError(kind)
    return path


# --- 1. non-regular output targets ---------------------------------------------

@pytest.mark.parametrize("writer", sorted(WRITERS))
@pytest.mark.parametrize("kind", ["fifo", "socket"])
def test_every_writer_refuses_a_non_regular_target(writer, kind, tmp_path, record, fast_calibration):
    target = make_special(kind, tmp_path / "s")
    with pytest.raises(ValueError, match=r"not a regular file") as exc:
        WRITERS[writer](target, record)
    assert str(target) in str(exc.value)
    mode = os.stat(target).st_mode
    assert (stat.S_ISFIFO(mode) if kind == "fifo" else stat.S_ISSOCK(mode))
    assert listing(tmp_path) == ["s"]


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_every_writer_refuses_dev_null_and_leaves_it(writer, record, fast_calibration):
    with pytest.raises(ValueError, match=r"/dev/null.*character device"):
        WRITERS[writer](DEV_NULL, record)


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_every_writer_refuses_a_symlink_to_a_fifo(writer, tmp_path, record, fast_calibration):
    fifo = make_special("fifo", tmp_path / "f")
    (tmp_path / "link").symlink_to(fifo)
    with pytest.raises(ValueError, match="FIFO"):
        WRITERS[writer](tmp_path / "link", record)
    assert (tmp_path / "link").is_symlink() and stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_urdf_folder_with_a_fifo_changes_nothing(tmp_path):
    old = tmp_path / "biped7.urdf"
    old.write_text("old")
    make_special("fifo", tmp_path / "biped7_stance.urdf")
    with pytest.raises(PathError, match=r"biped7_stance\.urdf.*FIFO"):
        urdf.write_all(tmp_path)
    assert old.read_text() == "old" and listing(tmp_path) == ["biped7.urdf", "biped7_stance.urdf"]
    with pytest.raises(PathError, match="character device"):
        urdf.write_all(DEV_NULL)


def test_output_set_refuses_a_fifo_before_renaming_anything(tmp_path):
    (tmp_path / "a.csv").write_text("old")
    make_special("fifo", tmp_path / "b.md")
    with pytest.raises(PathError, match=r"b\.md.*FIFO"):
        with output.output_set():
            output.atomic_write_text(tmp_path / "a.csv", "new")
            output.atomic_write_text(tmp_path / "b.md", "new")
    assert (tmp_path / "a.csv").read_text() == "old" and no_temp_files(tmp_path)


def test_cli_run_refuses_dev_null_before_simulating(monkeypatch, capsys):
    import t2biped.sim
    from t2biped.cli import main

    monkeypatch.setattr(t2biped.sim, "simulate", lambda *a, **k: pytest.fail("simulated"))
    assert main(["run", "--out", DEV_NULL]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/dev/null" in err and "character device" in err


# --- 2. non-regular inputs --------------------------------------------------------

READERS = {
    "load_run": load_run,
    "read_header": read_header,
    "check_input_file": check_input_file,
}


@pytest.mark.parametrize("reader", sorted(READERS))
def test_fifo_input_is_refused_without_blocking(reader, tmp_path, alarm):
    fifo = make_special("fifo", tmp_path / "run.npz")
    with pytest.raises(ValueError, match=r"run\.npz is a FIFO") as exc:
        READERS[reader](fifo)
    assert str(fifo) in str(exc.value)


def test_fifo_found_by_the_npz_suffix_is_refused(tmp_path, alarm):
    make_special("fifo", tmp_path / "run.npz")
    with pytest.raises(RunFileError, match="FIFO"):
        load_run(tmp_path / "run")  # the name without .npz


def test_device_and_socket_inputs_are_refused(tmp_path, alarm):
    with pytest.raises(RunFileError, match="character device"):
        load_run(DEV_NULL)
    with pytest.raises(RunFileError, match="socket"):
        load_run(make_special("socket", tmp_path / "s"))


def test_other_readers_refuse_a_fifo(tmp_path, alarm):
    from t2biped.fuzzy import load_preset
    from t2biped.robot.model import load_urdf

    with pytest.raises(URDFError, match="FIFO"):
        load_urdf(make_special("fifo", tmp_path / "robot.urdf"))
    with pytest.raises(ValueError, match="FIFO"):
        load_preset(make_special("fifo", tmp_path / "p.toml"))


def test_cli_replay_of_a_fifo_exits_2(tmp_path, capsys, alarm):
    from t2biped.cli import main

    fifo = make_special("fifo", tmp_path / "run.npz")
    assert main(["replay", str(fifo), "--html", str(tmp_path / "out.html")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(fifo) in err and "FIFO" in err and "Traceback" not in err
    assert listing(tmp_path) == ["run.npz"]


# --- 3. failed writes: nothing left behind, the target named ---------------------------

@pytest.fixture
def full_disk(monkeypatch):
    """Every temporary file t2biped writes fails with ENOSPC after some bytes."""
    real_fdopen = os.fdopen

    class FullFile:
        def __init__(self, fh):
            self._fh = fh

        def write(self, data):
            self._fh.write(bytes(data)[:10])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        def __getattr__(self, name):
            return getattr(self._fh, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self._fh.close()

    monkeypatch.setattr(fileio.os, "fdopen", lambda fd, *a, **k: FullFile(real_fdopen(fd, *a, **k)))


def _check_full_disk_error(exc: OSError, target: Path) -> None:
    assert exc.errno == errno.ENOSPC
    assert exc.filename == str(target)
    assert ".tmp" not in str(exc) and TEMP_PREFIX not in str(exc)


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_full_disk_keeps_the_old_file_and_leaves_no_temp(writer, tmp_path, record, full_disk,
                                                         fast_calibration):
    target = tmp_path / ("out.npz" if writer == "save_run" else "out")
    target.write_bytes(b"old")
    with pytest.raises(OSError) as exc:
        WRITERS[writer](target, record)
    _check_full_disk_error(exc.value, target)
    assert target.read_bytes() == b"old" and listing(tmp_path) == [target.name]


def test_full_disk_urdf_changes_neither_file(tmp_path, full_disk):
    (tmp_path / "biped7.urdf").write_text("old")
    with pytest.raises(OSError) as exc:
        urdf.write_all(tmp_path)
    _check_full_disk_error(exc.value, tmp_path / "biped7.urdf")
    assert listing(tmp_path) == ["biped7.urdf"] and (tmp_path / "biped7.urdf").read_text() == "old"


@pytest.mark.parametrize("command", ["urdf", "calibrate"])
def test_cli_full_disk_exits_2_naming_the_target(command, tmp_path, full_disk, fast_calibration, capsys):
    from t2biped.cli import main

    out = tmp_path if command == "urdf" else tmp_path / "p.toml"
    assert main([command, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    assert str(tmp_path / ("biped7.urdf" if command == "urdf" else "p.toml")) in err
    assert ".tmp" not in err and listing(tmp_path) == []


def test_cli_calibrate_into_a_directory_exits_2_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    from t2biped.cli import main

    monkeypatch.setattr(calibrate, "calibrated_preset_dict", lambda *a, **k: pytest.fail("calibrated"))
    folder = tmp_path / "presets"
    folder.mkdir()
    assert main(["calibrate", "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(folder) in err and "directory" in err and ".tmp" not in err
    assert listing(tmp_path) == ["presets"] and listing(folder) == []


def test_a_failing_rename_leaves_no_temp(tmp_path, monkeypatch):
    def no_rename(src, dst):
        raise OSError(errno.EXDEV, os.strerror(errno.EXDEV))

    monkeypatch.setattr(fileio.os, "replace", no_rename)
    with pytest.raises(OSError) as exc:
        atomic_write(tmp_path / "x", b"data")
    assert exc.value.filename == str(tmp_path / "x") and listing(tmp_path) == []


# --- 4. empty paths ----------------------------------------------------------------

@pytest.mark.parametrize("writer", sorted(WRITERS))
@pytest.mark.parametrize("path", ["", "   "])
def test_every_writer_refuses_an_empty_path(writer, path, record, fast_calibration):
    with pytest.raises(ValueError, match="empty"):
        WRITERS[writer](path, record)


def test_empty_paths_of_readers_and_folders(tmp_path):
    with pytest.raises(RunFileError, match="empty"):
        load_run("")
    with pytest.raises(PathError, match="empty"):
        urdf.write_all("")
    with pytest.raises(PathError, match="empty"):
        output.ensure_dir("")
    with pytest.raises(PathError, match="no file name"):
        check_output_path(".")


def test_save_run_refuses_an_empty_path_before_any_work(record, monkeypatch, tmp_path):
    import t2biped.records.run_files as rio

    monkeypatch.setattr(rio, "_header", lambda r: pytest.fail("serialized before checking the path"))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RunFileError, match="run file is empty"):
        save_run(record, "")
    assert listing(tmp_path) == []


@pytest.mark.parametrize("argv", [
    ["run", "--out", ""], ["urdf", "--out", ""], ["calibrate", "--out", ""],
    ["replay", "x.npz", "--html", ""], ["replay", ""], ["replay", "--compare", "", "b.npz"],
    ["table3", "--out", ""], ["filters", "--save-runs", ""], ["sweep", "--out", " "],
])
def test_cli_empty_paths_are_usage_errors(argv, tmp_path, monkeypatch, capsys):
    from t2biped.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "empty path" in err and "Traceback" not in err and listing(tmp_path) == []


# --- 5. long file names ---------------------------------------------------------------

def _name_max(folder: Path) -> int:
    return os.pathconf(folder, "PC_NAME_MAX")


@pytest.mark.parametrize("length", [242, 250, 255])
@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_valid_long_names_work(writer, length, tmp_path, record, fast_calibration):
    if length > _name_max(tmp_path):
        pytest.skip("file system allows shorter names")
    suffix = ".npz" if writer == "save_run" else ""
    target = tmp_path / ("n" * (length - len(suffix)) + suffix)
    assert WRITERS[writer](target, record) == target
    assert target.is_file() and listing(tmp_path) == [target.name]


def test_long_urdf_folder_and_html_name(tmp_path, record):
    from t2biped.viz import export_html

    folder = tmp_path / ("d" * 255)
    assert [p.name for p in urdf.write_all(folder)] == ["biped7.urdf", "biped7_stance.urdf", "biped7_mujoco.xml"]
    page = tmp_path / ("p" * 250 + ".html")
    assert export_html(record, page) == page and page.stat().st_size > 1000


def test_temporary_names_are_short_and_in_the_target_folder(tmp_path):
    staged = fileio.stage(tmp_path / ("x" * 255), b"data")
    try:
        tmp = Path(staged.tmp)
        assert tmp.parent == tmp_path and tmp.name.startswith(TEMP_PREFIX) and len(tmp.name) < 30
    finally:
        fileio.discard([staged])
    assert listing(tmp_path) == []


def test_written_files_follow_the_umask(tmp_path):
    mask = os.umask(0o027)
    try:
        atomic_write(tmp_path / "x", b"data")
    finally:
        os.umask(mask)
    assert stat.S_IMODE((tmp_path / "x").stat().st_mode) == 0o640


def test_cli_calibrate_default_writes_the_current_folder_not_the_shipped_preset(tmp_path, monkeypatch,
                                                                              fast_calibration, capsys):
    from t2biped.cli import main

    shipped = calibrate.PRESET_DIR / "calibrated.toml"
    before = shipped.read_bytes()
    monkeypatch.chdir(tmp_path)
    assert main(["calibrate"]) == 0
    assert (tmp_path / "calibrated.toml").is_file() and shipped.read_bytes() == before
    assert "t2biped run --gait paper --preset calibrated.toml" in capsys.readouterr().out  # run defaults to the walk
    assert main(["calibrate", "--shipped", "--out", "x.toml"]) == 2

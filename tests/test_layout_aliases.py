"""The old import paths of the issue-20 move (robot/, records/) are aliases: the *same module object*.

E-rewrite: alias-test (the rewrite script keeps this file's old paths, and deletes it with --drop-aliases
together with the alias modules it tests).
"""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import t2biped

SRC = Path(t2biped.__file__).resolve().parent

#: old path -> new path, the aliases left at the old paths (the move's whole mapping).
MOVED = {
    "t2biped.params": "t2biped.robot.params",
    "t2biped.urdf": "t2biped.robot.urdf",
    "t2biped.mjcf": "t2biped.robot.mjcf",
    "t2biped._xml": "t2biped.robot._xml",
    "t2biped.model": "t2biped.robot.model",
    "t2biped.uncertainty": "t2biped.robot.uncertainty",
    "t2biped.io": "t2biped.records.run_files",
    "t2biped.record": "t2biped.records.record",
    "t2biped.fileio": "t2biped.records.safe_files",
    "t2biped.metrics": "t2biped.records.metrics",
}


def _public_function(module) -> str:
    """A function the module defines itself (not one it imports), to patch."""
    names = [n for n, v in vars(module).items()
             if callable(v) and getattr(v, "__module__", None) == module.__name__ and not isinstance(v, type)]
    assert names, f"{module.__name__} defines no function"
    return sorted(names)[0]


@pytest.mark.parametrize("old, new", MOVED.items())
def test_old_path_is_the_new_module_object(old, new):
    a, b = importlib.import_module(old), importlib.import_module(new)
    assert a is b
    assert a.__name__ == new  # the module keeps its new name (pickles and logs name the new path)
    assert getattr(t2biped, old.rpartition(".")[2]) is b  # `from t2biped import io` is it too


@pytest.mark.parametrize("old, new", MOVED.items())
def test_alias_module_is_the_documented_one_liner(old, new):
    text = (SRC / (old.split(".", 1)[1] + ".py")).read_text()
    assert text.splitlines()[0] == f'"""moved to {new}"""'
    assert "sys.modules[__name__] = _mod" in text
    assert len(text.splitlines()) <= 6, "an alias holds no code of its own"


@pytest.mark.parametrize("old, new", MOVED.items())
@pytest.mark.parametrize("through", ["old", "new"])
def test_monkeypatch_through_either_name_is_seen_by_both(monkeypatch, old, new, through):
    mod = importlib.import_module(new)
    name = _public_function(mod)

    def fake(*args, **kwargs):
        return "patched"

    monkeypatch.setattr(f"{old if through == 'old' else new}.{name}", fake)
    assert getattr(importlib.import_module(old), name) is fake
    assert getattr(importlib.import_module(new), name) is fake


def test_a_patch_through_the_old_name_changes_what_the_new_module_does(monkeypatch, tmp_path):
    # save_run looks its _header up at call time: patched through the old name t2biped.io, it
    # is the one t2biped.records.run_files.save_run calls; unpatched, the file is written.
    from t2biped.records.run_files import load_run, save_run
    from t2biped.viz.demo import demo_record

    record = demo_record(5, 0.025)

    def header(rec):
        raise LookupError(f"patched header of seed {rec.seed}")

    with monkeypatch.context() as m:
        m.setattr("t2biped.io._header", header)
        with pytest.raises(LookupError, match="patched header"):
            save_run(record, tmp_path / "a.npz")
    assert not (tmp_path / "a.npz").exists()
    assert load_run(save_run(record, tmp_path / "b.npz")).seed == record.seed


@pytest.mark.parametrize("first", ["old", "new"])
def test_same_object_whichever_path_a_fresh_interpreter_imports_first(first):
    order = ("old", "new") if first == "old" else ("new", "old")
    code = (f"import importlib, sys\nmoved = {MOVED!r}\n"
            f"a = {{o: importlib.import_module(o if '{order[0]}' == 'old' else n) for o, n in moved.items()}}\n"
            f"b = {{o: importlib.import_module(n if '{order[0]}' == 'old' else o) for o, n in moved.items()}}\n"
            "bad = [o for o in moved if a[o] is not b[o] or sys.modules[o] is not sys.modules[moved[o]]]\n"
            "print(bad)\nsys.exit(1 if bad else 0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr

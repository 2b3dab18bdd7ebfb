"""The old import paths of the issue-20 move (robot/, records/, dynamics/, control/) are aliases: the *same
module object*; the two old modules whose names became packages (``t2biped.dynamics``, ``t2biped.control``)
are the packages, re-exporting the old modules' names (the same objects).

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
    "t2biped.integration": "t2biped.dynamics.integration",
    "t2biped.exchange": "t2biped.dynamics.exchange",
    "t2biped.exchange_maps": "t2biped.dynamics.exchange_maps",
    "t2biped.touchdown": "t2biped.dynamics.touchdown",
    "t2biped.zmp": "t2biped.robot.zmp",
    "t2biped.ik_box": "t2biped.control.ik_box",
    "t2biped.stability": "t2biped.control.stability",
}
#: old module whose name is now a package -> the module it became.
NOW_PACKAGES = {"t2biped.dynamics": "t2biped.dynamics.process", "t2biped.control": "t2biped.control.joint"}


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


def _load_rewrite_script():
    import importlib.util

    path = Path("/work/notes/E-rewrite.py")
    if not path.exists():
        pytest.skip("the rewrite script lives in the session's notes, not in the repository")
    spec = importlib.util.spec_from_file_location("e_rewrite", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _repo_sources():
    """``(name, package parts, text)`` of every module of src/ and tests/: a module of src/ resolves its
    relative imports against its package; a test's imports are absolute."""
    for path in sorted(SRC.rglob("*.py")):
        yield path.name, path.relative_to(SRC.parent).parts[:-1], path.read_text()
    for path in sorted((SRC.parent.parent / "tests").rglob("*.py")):
        yield path.name, (), path.read_text()


def _names_imported_from(package: str, sources) -> dict[str, set[str]]:
    """Every name the ``sources`` import from ``package``, submodules left out: file -> names."""
    import ast

    pkg_subs = {p.stem for p in (SRC / package.split(".")[1]).glob("*.py") if p.stem != "__init__"}
    out: dict[str, set[str]] = {}
    for name, parts, text in sources:
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ImportFrom):
                base = list(parts[: len(parts) - node.level + 1]) if node.level else []
                if ".".join(base + ([node.module] if node.module else [])) == package:
                    out.setdefault(name, set()).update(a.name for a in node.names if a.name not in pkg_subs)
    return out


@pytest.mark.parametrize("old, new", NOW_PACKAGES.items())
def test_a_package_reexports_the_old_modules_names_as_the_same_objects(old, new):
    pkg, mod = importlib.import_module(old), importlib.import_module(new)
    assert pkg is not mod and hasattr(pkg, "__path__")  # the package itself, not an alias
    defined = {n for n, v in vars(mod).items() if getattr(v, "__module__", None) == new and not n.startswith("_")}
    names = set(getattr(mod, "__all__", ())) | defined  # the private ones: the test below
    assert {"BipedProcess", "PID"} & defined
    for name in names:
        assert getattr(pkg, name) is getattr(mod, name), f"{old}.{name}"


@pytest.mark.parametrize("old, new", NOW_PACKAGES.items())
def test_every_name_imported_from_the_old_module_is_reexported(old, new):
    # the walk helpers' files keep `from .dynamics import BipedProcess` until the rewrite: whatever
    # any file of src/ or tests/ imports from the package must be there (private names included).
    pkg = importlib.import_module(old)
    wanted = {name: f for f, names in _names_imported_from(old, _repo_sources()).items() for name in names}
    missing = {name: f for name, f in wanted.items() if not hasattr(pkg, name)}
    assert not missing, f"{old} lacks {missing}"


def test_the_import_scan_finds_the_old_modules_users():
    # the scan above must be able to fail: it sees a relative import of a name through the package,
    # skips a submodule, and finds the names the loop imports from t2biped.control today.
    probe = [("p.py", ("t2biped", "loop"), "def f():\n    from ..control import _x, ik_box\n"
                                              "from t2biped.control.joint import PID\n")]
    assert _names_imported_from("t2biped.control", probe) == {"p.py": {"_x"}}
    used = set().union(*_names_imported_from("t2biped.control", _repo_sources()).values())
    assert {"ComputedTorqueGains", "PIDGains"} <= used  # config.py (owned by the walk) is on the old path


def test_the_rewrite_moves_names_to_the_module_and_drops_the_reexports(tmp_path):
    er = _load_rewrite_script()
    pkg = tmp_path / "src" / "t2biped"
    (pkg / "plants").mkdir(parents=True)
    (pkg / "dynamics").mkdir()
    (pkg / "plants" / "rigid.py").write_text(
        "from ..dynamics import BipedProcess, integration\nfrom ..control import PID as P  # why\n"
        "from t2biped.dynamics.integration import measure\nfrom ..integration import choose\n"
        "x = 't2biped.dynamics.process.BipedProcess, t2biped.control.PID, t2biped.dynamics'\n")
    init = (SRC / "dynamics" / "__init__.py").read_text()
    (pkg / "dynamics" / "__init__.py").write_text(init)
    for p in tmp_path.rglob("*.py"):
        new = er.rewrite_file(p, tmp_path)
        if new is not None:
            p.write_text(new)
    assert (pkg / "plants" / "rigid.py").read_text() == (
        "from ..dynamics import integration\nfrom ..dynamics.process import BipedProcess\n"
        "from ..control.joint import PID as P  # why\n"
        "from t2biped.dynamics.integration import measure\nfrom ..dynamics.integration import choose\n"
        "x = 't2biped.dynamics.process.BipedProcess, t2biped.control.joint.PID, t2biped.dynamics.process'\n")
    assert (pkg / "dynamics" / "__init__.py").read_text() == init  # the package's own re-exports stay ...
    assert all(er.rewrite_file(p, tmp_path) is None for p in tmp_path.rglob("*.py"))  # idempotent
    er.drop_aliases(tmp_path, dry=False)
    dropped = (pkg / "dynamics" / "__init__.py").read_text()  # ... until --drop-aliases
    assert "import" not in dropped.split('"""')[-1] and er.REEXPORT_BEGIN not in dropped
    assert dropped.split('"""')[1] == init.split('"""')[1]  # the docstring kept

"""The package layout of issue 20: robot/, records/, dynamics/ and control/ stand on their own, and a built
wheel carries them.

The old paths' aliases are tested in ``test_layout_aliases.py``; this module stays once they are gone.
E-rewrite: keep (it names the old paths on purpose: to find them).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import t2biped

SRC = Path(t2biped.__file__).resolve().parent
REPO = SRC.parent.parent

#: the modules of the two packages (dotted, without the package itself).
NEW_PACKAGES = {
    "robot": ("params", "urdf", "mjcf", "_xml", "model", "uncertainty", "zmp"),
    "records": ("run_files", "record", "safe_files", "metrics", "report"),
    "dynamics": ("process", "integration", "exchange", "exchange_maps", "touchdown"),
    "control": ("joint", "ik_box", "stability", "whole_body", "trunk"),
    "walk": ("loop", "_steps", "sensing", "consistency", "measure", "readings", "trunk"),
    "loop": ("config", "build", "registry"),
    "tuning": ("calibrate", "calibrate_walk"),
    "figures": ("drawing",),
    "gaits": ("base", "paper", "paper_step", "paper_walk", "leg_ik", "preview"),
}
#: the top-level names they had before the move (aliases at the old paths).
OLD_NAMES = ("params", "urdf", "mjcf", "_xml", "model", "uncertainty", "io", "record", "fileio", "metrics",
             "integration", "exchange", "exchange_maps", "touchdown", "zmp", "ik_box", "stability",
             "preview_walk", "_walk_steps", "walk_sensing", "walk_consistency", "walk_measure", "walk_readings",
             "walk_trunk", "calibrate", "calibrate_walk", "whole_body", "trunk", "config", "build", "report",
             "drawing", "gait", "walk_plan", "leg_ik")
#: old modules whose names are now packages: the package re-exports the old module's names until the
#: rewrite; a moved module imports them from the new module, never through the package.
OLD_MODULES_NOW_PACKAGES = ("dynamics", "control")


def _imported_modules(text: str, package: tuple[str, ...]) -> set[str]:
    """Every module a module of ``package`` imports (lazy imports included), relative ones resolved,
    as dotted names. ``from X import a`` yields both ``X`` and ``X.a`` (``a`` may be a module)."""
    out = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = list(package[: len(package) - node.level + 1]) if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)
    return out


@pytest.mark.parametrize("package, module", [(p, m) for p, ms in NEW_PACKAGES.items() for m in ms])
def test_moved_module_names_no_old_path(package, module):
    text = (SRC / package / f"{module}.py").read_text()
    old = {f"t2biped.{n}" for n in OLD_NAMES}
    assert not (_imported_modules(text, ("t2biped", package)) & old), f"{package}/{module} imports an alias"
    assert not _names_from_reexporting_packages(text, ("t2biped", package)), \
        f"{package}/{module} imports a name through a package's re-exports"


def _names_from_reexporting_packages(text: str, package: tuple[str, ...]) -> set[str]:
    """``pkg.name`` for every ``from <dynamics|control> import name`` of a name that is no submodule."""
    out = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom):
            base = list(package[: len(package) - node.level + 1]) if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            for pkg in OLD_MODULES_NOW_PACKAGES:
                if target == f"t2biped.{pkg}":
                    out.update(f"{target}.{a.name}" for a in node.names if a.name not in NEW_PACKAGES[pkg])
    return out


def test_reexport_check_sees_a_name_through_the_package():
    probe = ("from ..dynamics import BipedProcess\nfrom ..dynamics import integration\n"
             "from .joint import PID\nfrom ..control.joint import PID\n")
    assert _names_from_reexporting_packages(probe, ("t2biped", "control")) == {"t2biped.dynamics.BipedProcess"}


def test_resolver_sees_a_relative_import_of_an_old_path():
    # The check above must be able to fail: in t2biped/robot/, a lazy ..io resolves to t2biped.io.
    probe = "def f():\n    from ..io import load_run\n    from .. import fileio\n    from .params import X\n"
    found = _imported_modules(probe, ("t2biped", "robot"))
    assert {"t2biped.io", "t2biped.fileio", "t2biped.robot.params"} <= found
    assert "t2biped.params" not in found


def test_new_packages_import_without_loading_any_old_path():
    # records.metrics reads t2biped.zmp and t2biped.loop.registry, which may still import through the
    # aliases until the rewrite script has run over every branch: every other module stands alone.
    mods = [f"t2biped.{p}.{m}" for p, ms in NEW_PACKAGES.items() for m in ms if m != "metrics"]
    code = ("import importlib, sys\n"
            f"for m in {mods!r}: importlib.import_module(m)\n"
            f"print([n for n in {[f't2biped.{n}' for n in OLD_NAMES]!r} if n in sys.modules])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", f"loaded through an alias: {out.stdout}"


def test_registry_paths_name_modules_that_exist():
    import importlib

    from t2biped.loop.registry import GAIT_KINDS, PLANT_KINDS

    paths = [k.factory for k in PLANT_KINDS.values()] + [k.runner for k in GAIT_KINDS.values() if k.runner]
    assert paths
    for p in paths:
        module, _, name = p.partition(":")
        assert callable(getattr(importlib.import_module(module), name)), p


@pytest.mark.slow
def test_a_built_wheel_carries_the_packages_and_the_presets(tmp_path):
    """A non-editable install gets what an editable one reads from the tree: the new packages, the
    aliases and the fuzzy presets (package data)."""
    # Built from a copy: setuptools leaves build/ and *.egg-info in the folder it builds.
    tree = tmp_path / "tree"
    shutil.copytree(SRC.parent, tree / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, tree / name)
    env = dict(os.environ, PIP_NO_INPUT="1")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(tree)], check=True, timeout=600, env=env, capture_output=True)
    (wheel,) = tmp_path.glob("t2biped-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    want = {f"t2biped/{p}/{m}.py" for p, ms in NEW_PACKAGES.items() for m in ms}
    want |= {f"t2biped/{p}/__init__.py" for p in NEW_PACKAGES}
    want |= {f"t2biped/fuzzy/presets/{p.name}" for p in (SRC / "fuzzy" / "presets").glob("*.toml")}
    want |= {f"t2biped/{p.name}" for p in SRC.glob("*.py")}  # the aliases among them
    assert len(want) > 20
    assert not want - names, sorted(want - names)


def test_the_rewrite_tool_moves_old_imports_and_is_idempotent(tmp_path):
    """tools/rewrite_imports.py on a user's script written against the old paths: the result imports, and a
    second run changes nothing."""
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parents[1] / "tools" / "rewrite_imports.py"
    script = tmp_path / "user.py"
    script.write_text("from t2biped.params import BipedParams\nimport t2biped.io as tio\n"
                      "from t2biped.dynamics import BipedProcess\n"
                      "# the t2biped.control package, t2biped.control.joint\n"
                      "print(BipedParams.__module__, tio.__name__, BipedProcess.__module__)\n")
    first = subprocess.run([sys.executable, str(tool), str(tmp_path)], capture_output=True, text=True, check=True)
    assert "changed 1 places in 1 files" in first.stderr, first.stderr  # one change a file, printed per line
    text = script.read_text()
    assert "from t2biped.robot.params import BipedParams" in text and "import t2biped.records.run_files as tio" in text
    assert "from t2biped.dynamics.process import BipedProcess" in text
    assert "the t2biped.control package, t2biped.control.joint" in text  # a package's name stays
    ran = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True)
    assert ran.stdout.split() == ["t2biped.robot.params", "t2biped.records.run_files", "t2biped.dynamics.process"]
    second = subprocess.run([sys.executable, str(tool), str(tmp_path)], capture_output=True, text=True, check=True)
    assert script.read_text() == text and second.stdout == "", second.stdout

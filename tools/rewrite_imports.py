#!/usr/bin/env python3
"""Rewrite the old import paths of t2biped's issue-20 moves (robot/, records/; dynamics/, control/; walk/, loop/) in a tree.

usage: python tools/rewrite_imports.py TREE [--dry-run] [--drop-aliases] [--exclude GLOB ...] [--exclude-from FILE] [--print-mapping]

What it rewrites (every file under TREE, except .git/, .venv/, *.egg-info/, build/):

* in ``*.py``: relative imports, resolved against the file's own package, at
  any depth: ``from .params import X`` (in ``t2biped/``), ``from ..params
  import X`` (in ``t2biped/gaits/``), ``from . import params, sim`` (split
  into ``from .robot import params`` + ``from . import sim``), ``from . import
  io as tio`` (``from .records import run_files as tio``);
  ``from t2biped import io`` likewise;
* in ``*.py``, ``*.md``, ``*.rst``, ``*.txt``, ``*.toml``, ``*.cfg``, ``*.ini``,
  ``*.sh``, ``*.yml``/``*.yaml`` and extension-less scripts (``.ci/run``): every absolute dotted
  path, ``t2biped.params`` -> ``t2biped.robot.params`` (import lines,
  ``"t2biped.io:load_run"`` registry strings, ``monkeypatch.setattr("t2biped.io.x", ...)``,
  ``:mod:`` references in docstrings and docs), and the file paths
  ``t2biped/io.py`` -> ``t2biped/records/run_files.py``.

Not rewritten: the alias modules themselves (a file that is an alias of the
mapping's form), and any file containing the marker ``E-rewrite: keep`` (the
alias tests, which must name the old paths).

``--drop-aliases`` also deletes the alias modules at the old paths and every
file with the marker ``E-rewrite: alias-test``: run it once no branch uses
the old paths any more. ``--dry-run`` prints the changes and writes nothing.
Idempotent: a second run changes nothing (the new paths never match an old
one). Prints one line per change: ``path:line: old -> new``.
"""

from __future__ import annotations

import argparse
import ast
import fnmatch
import os
import re
import sys
from pathlib import Path

PACKAGE = "t2biped"

#: old module -> new module (absolute, dotted).
MAPPING = {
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
    # task F: dynamics/, control/, and zmp into robot/
    "t2biped.integration": "t2biped.dynamics.integration",
    "t2biped.exchange": "t2biped.dynamics.exchange",
    "t2biped.exchange_maps": "t2biped.dynamics.exchange_maps",
    "t2biped.touchdown": "t2biped.dynamics.touchdown",
    "t2biped.zmp": "t2biped.robot.zmp",
    "t2biped.ik_box": "t2biped.control.ik_box",
    "t2biped.stability": "t2biped.control.stability",
    # the walk loop into walk/; the loop's configuration and factories into loop/; the rest of the top
    "t2biped.preview_walk": "t2biped.walk.loop",
    "t2biped._walk_steps": "t2biped.walk._steps",
    "t2biped.walk_sensing": "t2biped.walk.sensing",
    "t2biped.walk_consistency": "t2biped.walk.consistency",
    "t2biped.walk_measure": "t2biped.walk.measure",
    "t2biped.walk_readings": "t2biped.walk.readings",
    "t2biped.walk_trunk": "t2biped.walk.trunk",
    "t2biped.calibrate": "t2biped.tuning.calibrate",
    "t2biped.calibrate_walk": "t2biped.tuning.calibrate_walk",
    "t2biped.whole_body": "t2biped.control.whole_body",
    "t2biped.trunk": "t2biped.control.trunk",
    "t2biped.config": "t2biped.loop.config",
    "t2biped.build": "t2biped.loop.build",
    "t2biped.report": "t2biped.records.report",
    "t2biped.drawing": "t2biped.figures.drawing",
    "t2biped.gait": "t2biped.gaits.paper_step",
    "t2biped.walk_plan": "t2biped.gaits.paper_walk",
    "t2biped.leg_ik": "t2biped.gaits.leg_ik",
}

#: an old module whose name is now a package (task F): old module -> (its new module, the package's
#: submodules). The package re-exports the old module's names between the markers below until
#: ``--drop-aliases``; an import of a *name* from the package is rewritten to the new module
#: (``from .dynamics import BipedProcess`` -> ``from .dynamics.process import BipedProcess``), an
#: import of a submodule (``from .dynamics import integration``) and ``t2biped.dynamics.<submodule>``
#: are left as they are.
PACKAGE_MOVES = {
    "t2biped.dynamics": ("t2biped.dynamics.process",
                         ("process", "integration", "exchange", "exchange_maps", "touchdown")),
    "t2biped.control": ("t2biped.control.joint", ("joint", "ik_box", "stability", "whole_body", "trunk")),
}
REEXPORT_BEGIN = "# E-rewrite: re-exports begin"
REEXPORT_END = "# E-rewrite: re-exports end"

TEXT_SUFFIXES = {".py", ".md", ".rst", ".txt", ".toml", ".cfg", ".ini", ".sh", ".yml", ".yaml"}
SKIP_DIRS = {".git", ".venv", "venv", "build", "dist", "__pycache__", ".pytest_cache", "node_modules"}
KEEP_MARKER = "E-rewrite: keep"
ALIAS_TEST_MARKER = "E-rewrite: alias-test"

# Dotted: not preceded by a word character or a dot (so t2biped.robot.params never
# matches, nor mypkg_t2biped.io); not followed by a word character (t2biped.records
# is not t2biped.record). File paths: t2biped/io.py.
_DOTTED = {old: re.compile(r"(?<![\w.])" + re.escape(old) + r"(?!\w)") for old in MAPPING}
_PATHS = {old.replace(".", "/") + ".py": new.replace(".", "/") + ".py" for old, new in MAPPING.items()}
_PATH_RE = {old: re.compile(r"(?<![\w.])" + re.escape(old) + r"(?![\w])") for old in _PATHS}
# t2biped.dynamics followed by a name (t2biped.dynamics.BipedProcess, "t2biped.dynamics:BipedProcess"):
# the name moves with the module. Not a submodule (t2biped.dynamics.process: the path is valid), not
# t2biped.dynamics_x, and not the bare package name (t2biped.dynamics is a package now: the docs name it).
_PKG_DOTTED = {old: re.compile(r"(?<![\w.])" + re.escape(old) + r"(?=[.:][A-Za-z_])(?![.:](?:" + "|".join(subs)
                               + r")\b)") for old, (_, subs) in PACKAGE_MOVES.items()}
_PATHS.update({old.replace(".", "/") + ".py": new.replace(".", "/") + ".py"
               for old, (new, _) in PACKAGE_MOVES.items()})
_PATH_RE.update({old: re.compile(r"(?<![\w.])" + re.escape(old) + r"(?![\w])") for old in _PATHS
                 if old not in _PATH_RE})


def alias_source(old: str, new: str) -> str:
    """The alias module left at ``old``: the old name is the new module object."""
    parent, _, leaf = new.rpartition(".")
    rel_parent = "." + parent.split(".", 1)[1] if "." in parent else "."
    return (f'"""moved to {new}"""\n'
            "import sys\n\n"
            f"from {rel_parent} import {leaf} as _mod\n\n"
            "sys.modules[__name__] = _mod\n")


def is_alias(text: str) -> bool:
    return text.startswith('"""moved to t2biped.') and "sys.modules[__name__] = _mod" in text


def module_package(path: Path, tree: Path) -> list[str] | None:
    """The dotted package a .py file's relative imports resolve against, or None outside t2biped."""
    parts = path.relative_to(tree).parts
    if PACKAGE not in parts[:-1]:
        return None
    i = len(parts) - 2 - list(reversed(parts[:-1])).index(PACKAGE)  # the last 't2biped' folder
    return list(parts[i:-1])


def relative_name(package: list[str], target: list[str]) -> str:
    """``target`` (absolute parts) as a relative module name seen from ``package``."""
    c = 0
    while c < len(package) and c < len(target) - 1 and package[c] == target[c]:
        c += 1
    return "." * (len(package) - c + 1) + ".".join(target[c:])


def resolve(package: list[str], level: int, module: str | None) -> list[str] | None:
    if level == 0:
        return module.split(".") if module else None
    if level - 1 > len(package) - 1:
        return None
    base = package[: len(package) - (level - 1)]
    return base + (module.split(".") if module else [])


def _rewrite_from(node: ast.ImportFrom, package: list[str] | None, lines: list[str]) -> list[str] | None:
    """New text for one ``from ... import`` statement, or None if it names no old module."""
    if node.level and package is None:
        return None
    base = resolve(package or [], node.level, node.module)
    if base is None:
        return None
    first, last = node.lineno - 1, node.end_lineno - 1
    indent = re.match(r"\s*", lines[first]).group(0)
    absolute = node.level == 0
    dotted = ".".join(base)

    def spell(target: list[str]) -> str:
        return ".".join(target) if absolute else relative_name(package, target)

    if dotted in PACKAGE_MOVES:  # from .dynamics import BipedProcess -> from .dynamics.process import ...
        return _rewrite_package_from(node, package, lines, dotted, spell, indent)
    if dotted in MAPPING:  # from .params import X  ->  from .robot.params import X
        head = re.compile(r"(from\s+)" + re.escape("." * node.level + (node.module or "")) + r"(\s+import\b)")
        text = "\n".join(lines[first:last + 1])
        new_text, n = head.subn(lambda m: m.group(1) + spell(MAPPING[dotted].split(".")) + m.group(2), text, 1)
        return new_text.split("\n") if n else None
    moved = [a for a in node.names if f"{dotted}.{a.name}" in MAPPING]
    if not moved:
        return None
    # from . import params, sim  ->  from .robot import params / from . import sim
    out = []
    kept = [a for a in node.names if a not in moved]
    if kept:
        names = ", ".join(a.name + (f" as {a.asname}" if a.asname else "") for a in kept)
        out.append(f"{indent}from {'.' * node.level}{node.module or ''} import {names}")
    for a in moved:
        new = MAPPING[f"{dotted}.{a.name}"].split(".")
        bound = a.asname or a.name
        alias = "" if new[-1] == bound else f" as {bound}"
        out.append(f"{indent}from {spell(new[:-1])} import {new[-1]}{alias}")
    tail = lines[last][node.end_col_offset:]
    if tail.strip():  # a trailing comment stays on the last line
        out[-1] += tail
    return out


def _rewrite_package_from(node, package, lines, dotted, spell, indent) -> list[str] | None:
    """``from <pkg> import a, integration``: the names go to the new module, the submodules stay."""
    new_module, subs = PACKAGE_MOVES[dotted]
    names = [a for a in node.names if a.name not in subs]
    if not names or any(a.name == "*" for a in names):
        return None
    kept = [a for a in node.names if a.name in subs]

    def spelled(aliases):
        return ", ".join(a.name + (f" as {a.asname}" if a.asname else "") for a in aliases)

    first, last = node.lineno - 1, node.end_lineno - 1
    out = []
    if kept:
        out.append(f"{indent}from {'.' * node.level}{node.module or ''} import {spelled(kept)}")
    out.append(f"{indent}from {spell(new_module.split('.'))} import {spelled(names)}")
    tail = lines[last][node.end_col_offset:]
    if tail.strip():
        out[-1] += tail
    return out


def rewrite_python_imports(text: str, package: list[str] | None) -> str:
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return text
    lines = text.split("\n")
    edits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            new = _rewrite_from(node, package, lines)
            if new is not None:
                edits.append((node.lineno - 1, node.end_lineno - 1, new))
    for first, last, new in sorted(edits, reverse=True):
        lines[first:last + 1] = new
    return "\n".join(lines)


def rewrite_text(text: str) -> str:
    for old, rx in _DOTTED.items():
        text = rx.sub(MAPPING[old], text)
    for old, rx in _PKG_DOTTED.items():
        text = rx.sub(PACKAGE_MOVES[old][0], text)
    for old, rx in _PATH_RE.items():
        text = rx.sub(_PATHS[old], text)
    return text


def rewrite_file(path: Path, tree: Path) -> str | None:
    """The new text of ``path``, or None when it does not change."""
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return None
    if KEEP_MARKER in text or ALIAS_TEST_MARKER in text or is_alias(text) or REEXPORT_BEGIN in text:
        return None
    new = text
    if path.suffix == ".py":
        new = rewrite_python_imports(new, module_package(path, tree))
    new = rewrite_text(new)
    if path.suffix == ".rst":
        new = fix_underlines(new)
    return None if new == text else new


_UNDERLINE = re.compile(r"([=\-~^\"'`#*+])\1*\Z")


def fix_underlines(text: str) -> str:
    """reST: a title made longer by a rewrite gets an underline (and overline) as long as it."""
    lines = text.split("\n")
    for i in range(len(lines) - 1):
        title, under = lines[i], lines[i + 1]
        if title.strip() and not _UNDERLINE.match(title) and _UNDERLINE.match(under) and len(under) < len(title):
            lines[i + 1] = under[0] * len(title)
            if i > 0 and lines[i - 1] == under:
                lines[i - 1] = lines[i + 1]
    return "\n".join(lines)


def candidates(tree: Path, excludes: list[str]):
    for d, dirs, files in os.walk(tree):
        dirs[:] = sorted(x for x in dirs if x not in SKIP_DIRS and not x.endswith(".egg-info"))
        for f in sorted(files):
            p = Path(d) / f
            rel = p.relative_to(tree).as_posix()
            if any(fnmatch.fnmatch(rel, g) for g in excludes):
                continue
            if p.suffix in TEXT_SUFFIXES or (not p.suffix and p.parent.name in (".ci", "bin", "scripts")):
                yield p


def diff_lines(rel: str, old: str, new: str):
    import difflib
    a, b = old.split("\n"), new.split("\n")
    for tag, i1, i2, j1, j2 in difflib.SequenceMatcher(None, a, b, autojunk=False).get_opcodes():
        if tag != "equal":
            yield f"{rel}:{i1 + 1}: {' | '.join(x.strip() for x in a[i1:i2])} -> {' | '.join(x.strip() for x in b[j1:j2])}"


def drop_reexports(text: str) -> str:
    """A package's ``__init__`` without the lines from REEXPORT_BEGIN to REEXPORT_END (both included)."""
    out, inside = [], False
    for line in text.split("\n"):
        if line.strip() == REEXPORT_BEGIN:
            inside = True
        elif inside and line.strip() == REEXPORT_END:
            inside = False
        elif not inside:
            out.append(line)
    return "\n".join(out)


def drop_aliases(tree: Path, dry: bool) -> list[str]:
    out = []
    for old in MAPPING:
        for p in tree.rglob(old.replace(".", "/") + ".py"):
            if any(part in SKIP_DIRS for part in p.parts) or not is_alias(p.read_text(encoding="utf-8")):
                continue
            out.append(f"{p.relative_to(tree)}: alias deleted")
            if not dry:
                p.unlink()
    for old in PACKAGE_MOVES:
        for p in tree.rglob(old.replace(".", "/") + "/__init__.py"):
            if any(part in SKIP_DIRS for part in p.parts):
                continue
            text = p.read_text(encoding="utf-8")
            kept = drop_reexports(text)
            if kept != text:
                out.append(f"{p.relative_to(tree)}: re-exports deleted")
                if not dry:
                    p.write_text(kept, encoding="utf-8")
    for p in candidates(tree, []):
        if p.suffix == ".py" and ALIAS_TEST_MARKER in p.read_text(encoding="utf-8", errors="replace"):
            out.append(f"{p.relative_to(tree)}: alias test deleted")
            if not dry:
                p.unlink()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tree", nargs="?", type=Path)
    ap.add_argument("--dry-run", action="store_true", help="print the changes, write nothing")
    ap.add_argument("--drop-aliases", action="store_true", help="also delete the alias modules and alias tests")
    ap.add_argument("--exclude", action="append", default=[], metavar="GLOB",
                    help="skip files whose path relative to TREE matches (repeatable)")
    ap.add_argument("--exclude-from", type=Path, metavar="FILE",
                    help="skip files matching any GLOB of FILE (one a line, # comments)")
    ap.add_argument("--print-mapping", action="store_true", help="print 'old -> new' lines and exit")
    args = ap.parse_args(argv)
    if args.print_mapping:
        for old, new in MAPPING.items():
            print(f"{old} -> {new}")
        for old, (new, subs) in PACKAGE_MOVES.items():
            print(f"{old} -> {new} (names; {old} is the package of {', '.join(subs)})")
        return 0
    if args.tree is None or not args.tree.is_dir():
        ap.error(f"TREE must be a folder, got {args.tree}")
    tree = args.tree.resolve()
    if args.exclude_from:
        args.exclude += [g.strip() for g in args.exclude_from.read_text().splitlines()
                         if g.strip() and not g.lstrip().startswith("#")]
    n_files = n_lines = 0
    for p in candidates(tree, args.exclude):
        new = rewrite_file(p, tree)
        if new is None:
            continue
        rel = p.relative_to(tree).as_posix()
        changes = list(diff_lines(rel, p.read_text(encoding="utf-8"), new))
        for line in changes:
            print(line)
        n_files += 1
        n_lines += len(changes)
        if not args.dry_run:
            p.write_text(new, encoding="utf-8")
    dropped = drop_aliases(tree, args.dry_run) if args.drop_aliases else []
    for line in dropped:
        print(line)
    print(f"{'would change' if args.dry_run else 'changed'} {n_lines} places in {n_files} files"
          + (f"; {len(dropped)} alias files {'to delete' if args.dry_run else 'deleted'}" if args.drop_aliases else ""),
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The test run sees only its own environment: no module may come from another site-packages.

A green CI once hid a missing dependency because the developers' global site-packages were visible.
This test imports the whole project and fails if any loaded module's file lies outside the running
environment (``sys.prefix``), the standard library, or this repository.
"""
from __future__ import annotations

import importlib
import pkgutil
import sys
import sysconfig
from pathlib import Path

import graspgf_drake
import systems

REPO = Path(__file__).resolve().parents[1]


def _allowed_roots() -> list[Path]:
    roots = [Path(sys.prefix).resolve(), REPO]
    for key in ("stdlib", "platstdlib"):
        roots.append(Path(sysconfig.get_paths()[key]).resolve())
    return roots


def _outside(path: Path, roots: list[Path]) -> bool:
    path = path.resolve()
    in_std = [r for r in roots[2:] if path.is_relative_to(r)]
    if in_std and "site-packages" not in path.relative_to(in_std[0]).parts:
        return False  # the standard library proper (not the base interpreter's site-packages)
    return not any(path.is_relative_to(r) for r in roots[:2])


def test_every_import_comes_from_this_environment():
    for pkg in (graspgf_drake, systems):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if info.name.endswith("__main__"):
                continue
            importlib.import_module(info.name)
    roots = _allowed_roots()
    foreign = sorted({str(Path(m.__file__).resolve()) for m in list(sys.modules.values())
                      if getattr(m, "__file__", None) and _outside(Path(m.__file__), roots)})
    assert not foreign, f"modules imported from outside the environment {sys.prefix}: {foreign[:10]}"


def test_no_foreign_site_packages_on_sys_path():
    if sys.prefix == sys.base_prefix:
        return  # not a virtual environment: the interpreter's own site-packages is the environment
    prefix = Path(sys.prefix).resolve()
    foreign = [p for p in sys.path if "site-packages" in p and not Path(p).resolve().is_relative_to(prefix)]
    assert not foreign, f"site-packages outside the virtual environment {prefix} are visible: {foreign}"

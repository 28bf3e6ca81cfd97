"""The package as installed from a wheel: every module and the thesis tables are inside it, and
nothing reads files next to the source at run time except the git provenance, which degrades to
None outside a checkout.  (``make wheel-check`` installs the wheel into a fresh venv and runs it.)"""

from __future__ import annotations

import ast
import importlib.util
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "musclepipe"
SOURCES = sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _build_wheel(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(ROOT / "pyproject.toml", src)
    shutil.copytree(PACKAGE, src / "musclepipe", ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, timeout=600)
    (wheel,) = (tmp_path / "dist").glob("musclepipe-*.whl")
    return wheel


def test_wheel_holds_every_module_the_thesis_tables_and_the_command(tmp_path):
    with zipfile.ZipFile(_build_wheel(tmp_path)) as whl:
        names = set(whl.namelist())
        entry_points = next(whl.read(n).decode() for n in names if n.endswith(".dist-info/entry_points.txt"))
    missing = {p.relative_to(ROOT).as_posix() for p in SOURCES} - names
    assert not missing, missing
    assert "musclepipe/model/data/thesis_tables.csv" in names
    assert "musclepipe = musclepipe.cli.main:main" in entry_points


def test_only_the_git_provenance_and_the_jit_cache_locate_files_by_their_own_path():
    """Package data goes through importlib.resources.  Two modules need their own path: the git
    provenance (the checkout around the package) and numerics/jitcache (numba's cache sits in
    __pycache__ beside the kernel sources it hashes; both degrade gracefully in a wheel)."""
    users = {p.relative_to(PACKAGE).as_posix() for p in SOURCES
             if any(isinstance(n, ast.Name) and n.id == "__file__" for n in ast.walk(ast.parse(p.read_text())))}
    assert users == {"pipeline/provenance.py", "numerics/jitcache.py"}, users


def _provenance_copy(folder: Path):
    """pipeline/provenance.py loaded from ``folder/musclepipe/pipeline`` (as in site-packages)."""
    dest = folder / "musclepipe" / "pipeline"
    dest.mkdir(parents=True)
    shutil.copy(PACKAGE / "pipeline" / "provenance.py", dest)
    spec = importlib.util.spec_from_file_location("provenance_copy", dest / "provenance.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_git_state_is_none_outside_a_checkout(tmp_path):
    assert _provenance_copy(tmp_path).git_state() == {"commit": None, "dirty": None, "changed": None}


def test_git_state_names_the_commit_inside_this_checkout():
    from musclepipe.pipeline.provenance import git_state

    commit = git_state()["commit"]
    assert commit is not None and len(commit) == 40 and int(commit, 16) >= 0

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

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "musclepipe"
SOURCES = sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _build_wheel(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src)
    # follows the musclepipe/configs link, as `tar -h` does in `make wheel-check`
    shutil.copytree(PACKAGE, src / "musclepipe", ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, timeout=600)
    (wheel,) = (tmp_path / "dist").glob("musclepipe-*.whl")
    return wheel


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    return _build_wheel(tmp_path_factory.mktemp("wheel"))


@pytest.mark.slow
def test_wheel_holds_every_module_the_thesis_tables_and_the_command(wheel):
    with zipfile.ZipFile(wheel) as whl:
        names = set(whl.namelist())
        entry_points = next(whl.read(n).decode() for n in names if n.endswith(".dist-info/entry_points.txt"))
    missing = {p.relative_to(ROOT).as_posix() for p in SOURCES} - names
    assert not missing, missing
    assert "musclepipe/model/data/thesis_tables.csv" in names
    assert "musclepipe = musclepipe.cli.main:main" in entry_points


@pytest.mark.slow
def test_wheel_ships_every_config_the_license_and_the_readme(wheel):
    with zipfile.ZipFile(wheel) as whl:
        names = set(whl.namelist())
        configs = {n.removeprefix("musclepipe/configs/"): whl.read(n) for n in names if n.startswith("musclepipe/configs/")}
        metadata = next(whl.read(n).decode() for n in names if n.endswith(".dist-info/METADATA"))
        license_text = next(whl.read(n).decode() for n in names if n.endswith(".dist-info/licenses/LICENSE"))
    assert configs == {p.name: p.read_bytes() for p in (ROOT / "configs").glob("*.toml")}
    assert "License-Expression: MIT" in metadata and license_text.startswith("MIT License")
    assert "Description-Content-Type: text/markdown" in metadata
    body = metadata.split("\n\n", 1)[1]  # the long description: the README, whole
    assert body.strip() == (ROOT / "README.md").read_text().strip()


def test_the_package_configs_are_the_checkout_configs_not_a_copy():
    """One copy: in a checkout musclepipe/configs is a link to configs/ (the wheel holds the files)."""
    from musclepipe.pipeline.shipped import shipped_dir, shipped_names

    assert shipped_dir().resolve() == (ROOT / "configs").resolve()
    assert (PACKAGE / "configs").is_symlink()
    assert set(shipped_names()) >= {"thesis", "quick-release", "figures", "sensitivity-thesis", "identify-protocol",
                                    "example"}


def test_citation_names_the_thesis_and_the_tool_under_the_license():
    import yaml

    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software" and cff["license"] == "MIT"
    (thesis,) = [r for r in cff["references"] if r["type"] == "thesis"]
    assert thesis["authors"][0]["family-names"] == "Zeren" and thesis["year"] == 2007
    assert "Simulink" in thesis["title"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


@pytest.mark.parametrize("path", ["data/sensitivity/x.parquet", "reports/identify-design/protocol.toml",
                                  "reports/sensitivity/indices.csv", "reports/REPORT.html", "data/runs/a.parquet"])
def test_the_outputs_of_make_reproduce_are_ignored_by_git(path):
    r = subprocess.run(["git", "check-ignore", "-q", "--no-index", path], cwd=ROOT, timeout=30)
    assert r.returncode == 0, f"{path} is not in .gitignore"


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

    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT, check=True)
    assert git_state()["commit"] == head.stdout.strip()


def test_no_module_but_the_cli_has_a_main():
    """Every entry point is a `musclepipe` command: no `python -m musclepipe.x` besides the CLI."""
    mains = {p.relative_to(PACKAGE).as_posix() for p in SOURCES
             if p.name == "__main__.py" or 'if __name__ == "__main__"' in p.read_text()}
    assert mains == {"cli/main.py"}, mains

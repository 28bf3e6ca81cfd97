"""numba's cache is cleared when the kernel's sources change (numba watches only each
function's own file; the indices live in layout.py)."""

from __future__ import annotations

import subprocess
import sys

from musclepipe.numerics import jitcache


def _fake_cache(d):
    d.mkdir(parents=True, exist_ok=True)
    files = [d / "lanes.run_lanes-412.py311.nbi", d / "lanes.run_lanes-412.py311.1.nbc", d / "kernel._rhs-9.py311.nbi"]
    for f in files:
        f.write_bytes(b"stale")
    other = d / "solve.cpython-311.pyc"  # not numba's: left alone
    other.write_bytes(b"x")
    return files, other


def test_stale_cache_files_are_removed_once_and_stamped(tmp_path, monkeypatch):
    d = tmp_path / "__pycache__"
    files, other = _fake_cache(d)
    monkeypatch.setattr(jitcache, "cache_dirs", lambda: [d])
    removed = jitcache.invalidate_stale()
    assert sorted(removed) == sorted(files) and not any(f.exists() for f in files) and other.exists()
    assert (d / jitcache.STAMP).read_text() == jitcache.sources_digest()
    files, _ = _fake_cache(d)  # written by numba from today's sources: kept
    assert jitcache.invalidate_stale() == [] and all(f.exists() for f in files)


def test_an_edit_of_any_kernel_source_clears_the_cache(tmp_path, monkeypatch):
    d = tmp_path / "__pycache__"
    monkeypatch.setattr(jitcache, "cache_dirs", lambda: [d])
    jitcache.invalidate_stale()
    files, _ = _fake_cache(d)
    monkeypatch.setattr(jitcache, "sources_digest", lambda: "layout.py edited")
    assert sorted(jitcache.invalidate_stale()) == sorted(files)


def test_digest_covers_layout_and_the_model_layer():
    names = {p.name for p in jitcache.source_files()}
    assert {"layout.py", "kernel.py", "lanes.py", "parts.py", "relations.py", "parameters.py"} <= names
    assert {f"{m}.py" for m in jitcache.JIT_MODULES} <= names


def test_numba_cache_dir_is_honoured(tmp_path):
    out = subprocess.run([sys.executable, "-c", "from musclepipe.numerics import jitcache; print(jitcache.cache_dirs()[-1])"],
                         env={"NUMBA_CACHE_DIR": str(tmp_path), "PATH": ""}, capture_output=True, text=True, check=True)
    assert out.stdout.strip().startswith(str(tmp_path) + "/numerics_")

"""A dataset that heals itself: fsync, checksums, damaged files found, quarantined, recomputed;
a full or read-only disk in analyze and compare."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import random
import shutil
import subprocess
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from musclepipe.cli.main import app
from musclepipe.cli.tabular import markdown_rows
from musclepipe.pipeline import complete_ids
from musclepipe.pipeline import io as mio
from musclepipe.pipeline.integrity import check_file, read_record
from musclepipe.pipeline.store import dataset
from test_sweep_run import bits  # column -> raw bytes (NaN-safe, bit-exact)

CONFIG = """
[sweep]
name = "heal"
models = 4
frequencies = [20, 100]
loads = [0.0, 1.0]
duration = 0.2
"""


def invoke(*args):
    return CliRunner().invoke(app, [*map(str, args)])


def assert_exit(r, code: int) -> None:
    """Exited with ``code`` through typer (no exception escaped: CliRunner would keep its
    traceback out of the output)."""
    assert r.exit_code == code and (r.exception is None or isinstance(r.exception, SystemExit)), (r.output, r.exception)
    assert "Traceback" not in r.output


def sweep(cfg, data):
    return invoke("sweep", cfg, "--data", data, "--jobs", "1")


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    root = tmp_path_factory.mktemp("heal")
    cfg = root / "heal.toml"
    cfg.write_text(CONFIG)
    r = sweep(cfg, root / "data")
    assert r.exit_code == 0, r.output
    return cfg, root / "data"


@pytest.fixture
def data(template, tmp_path):
    cfg, src = template
    dst = tmp_path / "data"
    shutil.copytree(src, dst)  # sidecars (dot names) included
    return cfg, dst


def tables(data: Path) -> dict:
    """run_id -> the run's columns as raw bytes (not its metadata, which holds times and pids)."""
    return {i: bits(pq.read_table(p)) for i, p in complete_ids(data).items()}


def damage(path: Path, how: str) -> None:
    if how == "truncated":
        with open(path, "r+b") as f:
            f.truncate(1000)
    elif how == "zero-byte":
        path.write_bytes(b"")
    else:  # garbage of the same size
        path.write_bytes(random.Random(1).randbytes(path.stat().st_size))


# ----------------------------------------------------------------------------- writing


def test_atomic_write_fsyncs_the_file_before_and_its_folder_after_the_rename(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.path.isdir(f"/proc/self/fd/{fd}")))
        real_fsync(fd)

    def replace(a, b):
        events.append(("rename", None))
        real_replace(a, b)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    mio.write_bytes_atomic(tmp_path / "new" / "f.bin", b"x" * 100)
    # the new folder's entry, then the file, the rename, its folder
    assert events == [("fsync", True), ("fsync", False), ("rename", None), ("fsync", True)]


def test_each_file_records_its_size_and_sha256_and_page_checksums(data):
    _, d = data
    for path in complete_ids(d).values():
        raw = path.read_bytes()
        assert read_record(path) == {"file": path.name, "size": len(raw), "sha256": hashlib.sha256(raw).hexdigest()}
        col = pq.ParquetFile(path).metadata.row_group(0).column(2)
        assert col.data_page_offset > 0
    assert invoke("verify", "--data", d).exit_code == 0


# ----------------------------------------------------------------------------- damaged files


@pytest.mark.parametrize("how", ["truncated", "zero-byte", "garbage"])
@pytest.mark.parametrize("command", ["status", "analyze", "sweep", "verify"])
def test_a_damaged_run_file_is_quarantined_reported_in_one_line_and_recomputed(data, how, command):
    cfg, d = data
    before = tables(d)
    victim_id, victim = sorted(complete_ids(d).items())[0]
    rel = victim.relative_to(d)
    damage(victim, how)
    assert victim_id not in complete_ids(d)  # never counted as complete
    assert len(dataset(d).to_table(columns=["run_id"])) == 3 * 2001  # readers skip it
    args = {"sweep": ("sweep", cfg, "--data", d, "--jobs", "1")}.get(command, (command, "--data", d))
    r = invoke(*args)
    assert_exit(r, 1 if command == "verify" else 0)
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("damaged ")]
    assert lines == [lines[0]] and lines[0].startswith(f"damaged {rel}: ") and "quarantine" in lines[0], r.stderr
    q = d / "quarantine" / rel
    assert q.exists() and q.with_name(q.name + ".reason").read_text().count("\n") == 1
    if command != "sweep":
        assert not victim.exists()
        r = sweep(cfg, d)
    assert r.stdout.startswith("sweep heal: 4 runs: 1 computed, 3 already complete"), r.stdout
    after = tables(d)
    assert after == before  # the same bits
    assert invoke("verify", "--data", d).exit_code == 0


def data_page_offsets(path: Path) -> list[int]:
    """Byte offsets inside the data pages of every column (past each chunk's first 64 bytes,
    where the page header is: there a flip is a thrift error, not a checksum's catch)."""
    md = pq.ParquetFile(path).metadata
    out = []
    for i in range(md.num_columns):
        c = md.row_group(0).column(i)
        end = (c.dictionary_page_offset or c.data_page_offset) + c.total_compressed_size
        out.extend(range(c.data_page_offset + 64, end))
    return out


def test_single_byte_flips_inside_data_pages_are_all_caught_by_the_page_checksums(data, tmp_path):
    _, d = data
    src = sorted(complete_ids(d).values())[0]
    raw = src.read_bytes()
    rng = random.Random(11)
    offsets = rng.sample(data_page_offsets(src), 60)
    flipped = tmp_path / "flipped.parquet"
    caught = silent_without = 0
    for off in offsets:
        b = bytearray(raw)
        b[off] ^= 1 << rng.randrange(8)
        flipped.write_bytes(bytes(b))
        try:
            pq.read_table(flipped, page_checksum_verification=True)
        except OSError as exc:  # the checksum's own error, not any bug's
            assert "CRC checksum verification failed" in str(exc), (off, exc)
            caught += 1
        try:
            pq.read_table(flipped)
            silent_without += 1
        except OSError:  # a flip that breaks the decoding itself
            pass
    assert caught == len(offsets), f"{caught} of {len(offsets)} flips detected"
    assert silent_without > len(offsets) // 2  # without the checksums most flips go unseen
    assert check_file(flipped) is None  # the cheap check cannot see a flip ...
    assert check_file(flipped, full=True) is not None  # ... the full one does


def test_verify_finds_a_flipped_byte_quarantines_it_and_sweep_recomputes_it(data):
    cfg, d = data
    before = tables(d)
    victim = sorted(complete_ids(d).values())[0]
    b = bytearray(victim.read_bytes())
    b[data_page_offsets(victim)[500]] ^= 0x10
    victim.write_bytes(bytes(b))
    assert invoke("status", "--data", d).exit_code == 0 and victim.exists()  # cheap: unseen
    r = invoke("verify", "--data", d)
    assert_exit(r, 1)
    assert "SHA-256 differs" in r.stderr and "1 damaged" in r.stdout
    assert not victim.exists()
    assert sweep(cfg, d).exit_code == 0
    after = tables(d)
    assert after == before


def test_a_zero_byte_sweep_manifest_is_reported_and_written_again(data):
    """Its config changed since (so it cannot be rebuilt at once, tests/test_robust_outputs.py):
    the next sweep of the config writes it."""
    cfg, d = data
    (manifest,) = (d / "sweeps").glob("*.json")
    manifest.write_bytes(b"")
    text = cfg.read_text()  # the module's config: put back below
    try:
        cfg.write_text(text + "\n# edited\n")
        r = invoke("status", "--data", d)
    finally:
        cfg.write_text(text)
    assert_exit(r, 0)
    assert "no sweeps" not in r.output
    assert f"damaged sweeps/{manifest.name}: zero-byte file" in r.stderr
    assert "no readable sweep manifest" in r.stdout
    assert sweep(cfg, d).exit_code == 0
    assert json.loads(manifest.read_text())["name"] == "heal"
    st = invoke("status", "--data", d).stdout
    assert ["heal", manifest.name.split(".")[1], "4", "4", "0", "0"] in [r[:6] for r in markdown_rows(st)]


# ----------------------------------------------------------------------------- full or read-only disk


@contextlib.contextmanager
def full_disk(path: Path, monkeypatch, readonly: bool = False):
    """A tiny tmpfs at ``path``, filled up (or mounted read-only); where mounting is impossible
    (not root), writes under ``path`` raise ENOSPC/EROFS instead."""
    path.mkdir(parents=True, exist_ok=True)
    opts = "size=64k" + (",ro" if readonly else "")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True).returncode == 0
    try:
        if mounted and not readonly:
            with open(path / "filler", "wb", buffering=0) as f, contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * 4096)
        elif not mounted:
            real = os.replace
            code = errno.EROFS if readonly else errno.ENOSPC

            def refuse(a, b):
                if str(path) in str(b):
                    raise OSError(code, os.strerror(code), str(a))
                return real(a, b)

            monkeypatch.setattr(os, "replace", refuse)
        yield
    finally:
        if mounted:
            subprocess.run(["umount", str(path)], check=True)


def leftovers(path: Path) -> list[str]:
    return sorted(p.name for p in path.rglob("*") if p.name != "filler") if path.exists() else []


@pytest.mark.parametrize("readonly", [False, True])
def test_analyze_on_a_full_or_read_only_disk_says_so_in_one_line_and_leaves_nothing(data, monkeypatch, readonly):
    _, d = data
    processed = d / "processed"
    with full_disk(processed, monkeypatch, readonly):
        r = invoke("analyze", "--data", d)
        assert_exit(r, 1)
        (line,) = r.stderr.splitlines()
        assert line.startswith("error: analyze: cannot write ") and "points.parquet" in line
        assert ("Read-only file system" if readonly else "No space left on device") in line
        assert leftovers(processed) == []  # no half-written points, no temporary file
    assert invoke("analyze", "--data", d).exit_code == 0  # the same command, on a disk with room


@pytest.mark.parametrize("readonly", [False, True])
def test_compare_on_a_full_or_read_only_disk_says_so_in_one_line_and_leaves_nothing(swept, tmp_path, monkeypatch, readonly):
    """On a dataset with every thesis cell (compare refuses one without them before it writes)."""
    d = tmp_path / "data"
    shutil.copytree(swept, d)
    assert invoke("analyze", "--data", d).exit_code == 0
    out = tmp_path / "reports"
    with full_disk(out, monkeypatch, readonly):
        r = invoke("compare", "--data", d, "--out", out / "comparison.csv")
        assert_exit(r, 1)
        line = r.stderr.splitlines()[-1]
        assert line.startswith("error: compare: cannot write ") and "comparison.csv" in line, r.stderr
        assert "wrote" not in r.stdout
        assert leftovers(out) == []


def test_run_sweep_from_python_heals_first_and_recomputes(tmp_path):
    """The API path (no CLI): a truncated run file is quarantined by run_sweep itself, listed in
    the summary, and its run recomputed with the same bits."""
    from musclepipe.pipeline import config_from_dict, expand, load_run, run_sweep
    from musclepipe.pipeline.store import complete_ids

    cfg = config_from_dict({"sweep": {"name": "api", "models": [1], "frequencies": [100], "loads": [0.0],
                                      "duration": 0.2}})
    runs = expand(cfg)
    data = tmp_path / "data"
    run_sweep(cfg, runs, data, jobs=1)
    (rid, path), = complete_ids(data).items()
    before = load_run(data, rid).se_force_N.to_numpy().copy()
    with open(path, "r+b") as fh:
        fh.truncate(1000)
    s = run_sweep(cfg, runs, data, jobs=1)
    assert s.quarantined == [str(path)] and s.computed == 1
    assert (data / "quarantine" / path.relative_to(data)).exists()
    assert (load_run(data, rid).se_force_N.to_numpy() == before).all()


def test_a_flipped_byte_in_a_summary_file_is_not_read_as_a_number(tmp_path):
    """Summary rows are read with page checksums verified: a flipped byte in a summary file's
    data pages leaves that file out (its runs count as not summarised) instead of changing a row."""
    from musclepipe.pipeline import config_from_dict, expand, run_sweep
    from musclepipe.pipeline.summaries import damaged_summary_files, read_summaries, summary_files

    cfg = config_from_dict({"sweep": {"name": "flip", "models": [1], "frequencies": [20, 100], "loads": [0.0],
                                      "duration": 0.2, "output": {"traces": False}}})
    data = tmp_path / "data"
    run_sweep(cfg, expand(cfg), data, jobs=1)
    files = summary_files(data)
    victim = files[0]
    assert read_summaries(data).num_rows == 2
    gone = set(pq.read_table(victim, columns=["run_id"]).column("run_id").to_pylist())
    offsets = [o for o in data_page_offsets(victim)]
    b = bytearray(victim.read_bytes())
    b[offsets[len(offsets) // 2]] ^= 0x10
    victim.write_bytes(bytes(b))
    assert damaged_summary_files(data) == [victim]
    left = set(read_summaries(data).column("run_id").to_pylist())
    assert left and not (left & gone)

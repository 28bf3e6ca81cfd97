"""Hostile sweep manifests: parsed with a depth bound, checked against
their schema and their own recorded SHA-256; a bad one is quarantined and rebuilt from the
summaries, as a zero-byte one is; ``verify`` on a read-only directory says what it did.  A
manifest nested 100,000 deep, a ``runs`` list holding a number, and a manifest edited by hand
are each found, with no traceback.
"""

from __future__ import annotations

import contextlib
import errno
import gc
import json
import os
import subprocess
from pathlib import Path

import pytest
from test_damaged_pages import data, flip_value_page, template  # noqa: F401 (fixtures)
from test_integrity import assert_exit, invoke

from musclepipe.cli.tabular import markdown_rows
from musclepipe.pipeline.summaries import summary_files


def _deep(doc: dict) -> bytes:
    return b"[" * 100_000 + b"]" * 100_000


def _runs_hold_a_number(doc: dict) -> bytes:
    return json.dumps({**doc, "runs": [5, *doc["runs"][1:]]}).encode()


def _describe_edited(doc: dict) -> bytes:  # valid schema, right digest: only the seal tells
    runs = [dict(doc["runs"][0], describe="model=5 f=20Hz"), *doc["runs"][1:]]
    return json.dumps({**doc, "runs": runs}, indent=1).encode()


def _a_run_removed(doc: dict) -> bytes:  # the runs no longer those its seal was made from
    return json.dumps({**doc, "runs": doc["runs"][1:]}).encode()


def _renamed(doc: dict) -> bytes:  # its name no longer its file's
    return json.dumps({**doc, "name": "other"}).encode()


def _no_name(doc: dict) -> bytes:
    return json.dumps({k: v for k, v in doc.items() if k != "name"}).encode()


CASES = {"deep": (_deep, "nested 100000 deep"), "number": (_runs_hold_a_number, "run 0 is a int"),
         "describe": (_describe_edited, "edited since it was written"),
         "removed": (_a_run_removed, "edited since it was written"),
         "renamed": (_renamed, "are not its file's"),
         "no-name": (_no_name, "no 'name'")}


@pytest.mark.parametrize("command", ["status", "sweep"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_a_bad_manifest_is_one_line_quarantined_and_rebuilt(data, case, command):  # noqa: F811
    from musclepipe.pipeline.jsonfiles import read_manifest

    cfg, d = data
    (manifest,) = (d / "sweeps").glob("*.json")
    doc = json.loads(manifest.read_text())
    assert read_manifest(manifest) == doc  # sound as written (sealed)
    write, reason = CASES[case]
    manifest.write_bytes(write(doc))
    args = ("status", "--data", d) if command == "status" else ("sweep", cfg, "--data", d, "--jobs", "1")
    r = invoke(*args)
    assert_exit(r, 0)
    (line,) = [x for x in r.stderr.splitlines() if "sweeps/" in x]
    assert line.startswith(f"damaged sweeps/{manifest.name}: ") and reason in line, line
    assert line.endswith("rebuilt from the config its runs record"), line
    assert read_manifest(manifest) is not None and json.loads(manifest.read_text())["runs"] == doc["runs"]
    st = invoke("status", "--data", d)
    assert_exit(st, 0)
    assert ["pages", doc["digest"], "6", "6", "0", "0"] in [row[:6] for row in markdown_rows(st.stdout)]
    assert st.stderr == ""  # sound again: nothing more to say


def test_json_depth_ignores_brackets_inside_strings():
    from musclepipe.pipeline.jsonfiles import MAX_JSON_DEPTH, json_depth

    assert json_depth(b'{"a": ["[[[[", {"b": "}}}"}]}') == 3
    assert json_depth(b'"\\"[[["') == 0
    assert MAX_JSON_DEPTH >= 3


def test_a_deep_or_odd_failure_record_is_read_as_unreadable(data):  # noqa: F811
    import pyarrow.parquet as pq

    _, d = data
    victim = summary_files(d)[0]
    run_id = pq.read_table(victim, columns=["run_id"]).column("run_id").to_pylist()[0]
    flip_value_page(victim)  # its runs are missing: status -v reads their failure records
    (d / "failed").mkdir()
    (d / "failed" / f"{run_id}.json").write_bytes(b'{"error":' + b"[" * 50_000 + b"]" * 50_000 + b"}")
    r = invoke("status", "--data", d, "-v")
    assert_exit(r, 0)
    assert ["pages", run_id, "failed", "model=4"] == [c[:7] if i == 3 else c for i, c in enumerate(
        next(row for row in markdown_rows(r.stdout) if row[1] == run_id)[:4])]
    assert "unreadable failure record" in r.stdout
    (d / "failed" / f"{run_id}.json").write_text("[1, 2]")  # JSON, not an object
    r = invoke("status", "--data", d, "-v")
    assert_exit(r, 0)
    assert "unreadable failure record" in r.stdout


def _open_files() -> list[str]:
    """The paths this process holds open (Linux's /proc/self/fd)."""
    links = []
    for fd in Path("/proc/self/fd").iterdir():
        try:
            links.append(os.readlink(fd))
        except OSError:  # closed since listed (the listing's own descriptor)
            pass
    return links


@contextlib.contextmanager
def read_only_copy(src_data: Path, at: Path, monkeypatch):
    """``src_data`` copied to ``at/data`` on a tmpfs then remounted read-only; where mounting is
    impossible (not root), renames under ``at`` fail with EROFS instead."""
    at.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(at)],
                             capture_output=True).returncode == 0
    subprocess.run(["cp", "-a", str(src_data), str(at / "data")], check=True)
    flip_value_page(summary_files(at / "data")[0])
    try:
        if mounted:
            subprocess.run(["mount", "-o", "remount,ro", str(at)], check=True)
        else:
            real = os.replace

            def refuse(a, b):
                if str(at) in str(b):
                    raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(a))
                return real(a, b)

            monkeypatch.setattr(os, "replace", refuse)
        yield at / "data"
    finally:
        if mounted:
            gc.collect()  # a reader that is garbage still holds its file until collected
            if subprocess.run(["umount", str(at)]).returncode != 0:  # "target is busy"
                ours = [link for link in _open_files() if link.startswith(f"{at}/")]
                subprocess.run(["umount", "--lazy", str(at)], check=True)  # never left mounted
                assert not ours, f"this process still holds files on the read-only copy: {ours}"


def test_verify_on_a_read_only_directory_says_left_in_place_only(data, tmp_path, monkeypatch):  # noqa: F811
    _, d = data
    with read_only_copy(d, tmp_path / "ro", monkeypatch) as ro:
        r = invoke("verify", "--data", ro)
        assert_exit(r, 1)
        (line,) = r.stderr.splitlines()
        assert "left in place" in line
        assert "moved to" not in r.stdout and "1 damaged (1 left in place" in r.stdout, r.stdout
        st = invoke("status", "--data", ro)
        assert_exit(st, 0)
        assert len(st.stderr.splitlines()) == 1, st.stderr  # one line for the one damaged file
        assert ["pages", "", "6", "4", "0", "2"] == [c if i != 1 else "" for i, c in
                                                     enumerate(markdown_rows(st.stdout)[0][:6])]

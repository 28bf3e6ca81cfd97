"""A summary file is complete only if it reads whole.

One byte flipped in a value page of a summary file (not in its ``run_id`` column) must not
leave the file's runs counted as complete.  The quick check every command runs reads every page
of the summary files (their checksums verified): the file's runs count as missing, the next
``sweep`` recomputes them with the same bits, and ``analyze``, ``tables`` and ``compare`` refuse
the partial dataset in one line until it has.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from test_integrity import assert_exit, invoke

from musclepipe.pipeline.summaries import read_summaries, summarised_ids, summary_files

CONFIG = """
[sweep]
name = "pages"
models = 4
frequencies = [20, 100]
loads = [0.0, 1.0, 2.0]
duration = 0.2
[sweep.output]
traces = false
"""


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    root = tmp_path_factory.mktemp("pages")
    cfg = root / "pages.toml"
    cfg.write_text(CONFIG)
    r = invoke("sweep", cfg, "--data", root / "data", "--jobs", "1", "--chunk-size", "2")
    assert r.exit_code == 0, r.output
    return cfg, root / "data"


@pytest.fixture
def data(template, tmp_path):
    cfg, src = template
    shutil.copytree(src, tmp_path / "data")
    return cfg, tmp_path / "data"


def flip_value_page(path: Path, column: str = "saturation_point_N") -> None:
    """One bit of the last byte of ``column``'s data page (its compressed values, past the
    page header) flipped."""
    md = pq.ParquetFile(path).metadata
    names = [md.row_group(0).column(i).path_in_schema for i in range(md.num_columns)]
    c = md.row_group(0).column(names.index(column))
    at = (c.dictionary_page_offset or c.data_page_offset) + c.total_compressed_size - 1
    raw = bytearray(path.read_bytes())
    raw[at] ^= 0x10
    path.write_bytes(bytes(raw))


def rows(data: Path):
    return read_summaries(data).to_pandas().set_index("run_id").sort_index()


def test_a_flipped_value_byte_makes_the_files_runs_missing_and_sweep_recomputes_them(data):
    cfg, d = data
    before = rows(d)
    victim = summary_files(d)[0]
    held = set(pq.read_table(victim, columns=["run_id"]).column("run_id").to_pylist())
    flip_value_page(victim)
    assert pq.read_table(victim, columns=["run_id"], page_checksum_verification=True).num_rows == 2  # run_id reads
    assert not (summarised_ids(d) & held)  # ... yet the file's runs are not summarised
    r = invoke("sweep", cfg, "--data", d, "--jobs", "1")
    assert_exit(r, 0)
    assert f"{len(held)} computed, {6 - len(held)} already complete" in r.stdout
    assert f"damaged summary/{victim.name}" in r.stderr and "CRC" in r.stderr
    pd.testing.assert_frame_equal(rows(d), before, check_exact=True)  # the same numbers again (NaN == NaN)


@pytest.mark.parametrize("command", ["analyze", "tables", "compare"])
def test_readers_refuse_a_partial_dataset_in_one_line_until_it_is_swept(data, command, tmp_path):
    cfg, d = data
    victim = summary_files(d)[0]
    flip_value_page(victim)
    extra = ["--out", tmp_path / "cmp.csv"] if command == "compare" else []
    for attempt in ("found now", "in the quarantine"):
        r = invoke(command, "--data", d, *extra)
        assert_exit(r, 1)
        (line,) = r.stderr.splitlines()
        assert line.startswith(f"error: {command}: refusing a partial dataset: "), (attempt, line)
        assert "2 runs of the damaged summary file" in line and victim.name in line and "musclepipe sweep" in line
    assert not (d / "processed" / "points.parquet").exists() and not (tmp_path / "cmp.csv").exists()
    assert invoke("sweep", cfg, "--data", d, "--jobs", "1").exit_code == 0
    assert_exit(invoke("analyze", "--data", d), 0)
    assert "analysed 6 runs" in invoke("analyze", "--data", d).stdout


def test_status_counts_the_runs_of_a_damaged_summary_file_missing(data):
    _, d = data
    flip_value_page(summary_files(d)[1], "peak_se_force_N")
    r = invoke("status", "--data", d)
    assert_exit(r, 0)
    assert "| pages |" in r.stdout and "| 6 | 4 | 0 | 2 |" in r.stdout, r.stdout

"""The quick-release files: the thesis methods' table and the diagnosis (CSV, read back by
``musclepipe report --quick-release DIR``), the simulator's round trip (CSV; a test of our code,
not a method) and the notes (Markdown)."""

from __future__ import annotations

from pathlib import Path

from musclepipe.analysis.quickrelease.diagnosis import diagnosis
from musclepipe.analysis.quickrelease.inversion import roundtrip_table
from musclepipe.analysis.quickrelease.prose import notes_markdown
from musclepipe.analysis.quickrelease.runs import source
from musclepipe.analysis.quickrelease.scoring import quick_release_table
from musclepipe.pipeline.io import write_bytes_atomic, write_csv_atomic


#: What :func:`write_report` writes (``musclepipe report --quick-release DIR`` reads the CSVs).
TABLE_CSV = "quick_release.csv"
DIAGNOSIS_CSV = "quick_release_diagnosis.csv"
ROUNDTRIP_CSV = "quick_release_roundtrip.csv"
NOTES_MD = "quick_release_notes.md"


def write_report(directory: str | Path = "reports", data=None) -> dict[str, Path]:
    """Write the thesis methods' table, the diagnosis, the round trip and the notes into ``directory``, from the runs of
    ``data`` (a data directory swept with ``configs/quick-release.toml``, default ``data``, or a
    RunSource)."""
    src = source(data)
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    table = quick_release_table(src)
    csv = d / TABLE_CSV
    write_csv_atomic(table, csv, index=False, float_format="%.10g")  # each file whole or not at all
    diag = d / DIAGNOSIS_CSV
    write_csv_atomic(diagnosis(src), diag, index=False, float_format="%.10g")
    rt = roundtrip_table(src)
    trip = d / ROUNDTRIP_CSV
    write_csv_atomic(rt, trip, index=False, float_format="%.10g")
    md = d / NOTES_MD
    write_bytes_atomic(md, notes_markdown(table, roundtrip=rt, src=src).encode())
    return {"csv": csv, "diagnosis": diag, "roundtrip": trip, "notes": md}

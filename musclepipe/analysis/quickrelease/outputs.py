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
from musclepipe.pipeline.io import write_atomic, write_bytes_atomic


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
    table = quick_release_table(src)
    diag, rt = diagnosis(src), roundtrip_table(src)
    paths = {"csv": d / TABLE_CSV, "diagnosis": d / DIAGNOSIS_CSV, "roundtrip": d / ROUNDTRIP_CSV, "notes": d / NOTES_MD}
    notes = notes_markdown(table, roundtrip=rt, src=src)
    # every number is computed before the first file is written; each file whole or not at all
    for key, frame in (("csv", table), ("diagnosis", diag), ("roundtrip", rt)):
        write_atomic(paths[key], lambda tmp, frame=frame: frame.to_csv(tmp, index=False, float_format="%.10g"))
    write_bytes_atomic(paths["notes"], notes.encode())
    return paths

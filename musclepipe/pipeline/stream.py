"""A run written to a file as it is computed, for runs longer than memory.

:func:`simulate_to` takes :func:`musclepipe.simulate`'s arguments and a path (``.parquet`` or
``.csv``) and writes the run slice by slice (:class:`musclepipe.numerics.sliced.SlicedRun`):
each slice, as soon as it is computed, becomes one Parquet row group (``ParquetWriter``, the
settings and page checksums of :func:`musclepipe.pipeline.io.write_parquet`) or the next rows
of the CSV file (as :func:`musclepipe.pipeline.export.write_frame` writes them).  The file has
the schema, metadata and samples of the in-memory path, bit for bit (tested); it is written to a
temporary name, fsynced and renamed into place (:func:`musclepipe.pipeline.io.write_atomic`), so
an error or a signal leaves no partial file.  Memory is bounded by the slice
(:data:`musclepipe.numerics.sliced.SLICE_BYTES`), not by the duration.

``musclepipe run`` streams when the run held whole would need more than the memory budget
(:mod:`musclepipe.numerics.limits`) or more than :data:`STREAM_BYTES` (:func:`streaming_reason`),
and says so on stderr; ``.mat`` files and ``--rrd`` recordings need the whole run and keep the
in-memory path (refused past the budget).  docs/limits.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from musclepipe.errors import InputError
from musclepipe.model.protocols import ReflexPhase
from musclepipe.numerics import frames, limits
from musclepipe.numerics.sliced import SlicedRun, StreamPoints

#: ``musclepipe run`` streams a run whose in-memory estimate exceeds this even when it fits the
#: budget: above it the memory stays near the slice's instead of growing with the run.
STREAM_BYTES = 1 << 30

#: The formats written slice by slice (a .mat file is written whole by scipy.io.savemat).
FORMATS = (".parquet", ".csv")

#: Slices written before the file's final size is projected from them (the first slice holds the
#: file's header and the run's start, which may compress differently from the rest).
PROJECT_AFTER = 3

#: How far the projection must exceed the room left before the stream is stopped.  A settling
#: run compresses better as it goes, so early slices overestimate: Model 4 at 100 Hz, 5 N, the
#: projection after 3 slices is 1.66x the final 87.7 MB of a 200-s run, and the first slices give
#: 76 B a sample where a 5000-s file averages 21.6 B (3.5x).  Past the guard, a disk that does
#: fill still ends the stream in one line with nothing left (``cannot write ... (write)``).
MARGIN = 4.0


class DiskGuard:
    """Stops a stream early, with nothing written, once the file it writes would outgrow the
    free space of its disk: after each slice the file's size is projected to the whole run
    (the latest slice's bytes per sample x the samples to come), and a projection over
    :data:`MARGIN` times what is written plus what is free ends the write with one line.  Without it a run that cannot fit (``run -T 1e6``:
    1e10 samples) would fill the disk for hours before failing."""

    def __init__(self, tmp: Path, n_samples: int) -> None:
        self.tmp, self.n_samples, self.slices = tmp, n_samples, 0
        self.written, self.done = 0, 0

    def check(self, samples_done: int) -> None:
        import os
        import shutil

        written = os.path.getsize(self.tmp)
        # bytes per sample of the latest slice: the first ones (the header, the run's start)
        # compress worse than the steady rest
        rate = (written - self.written) / max(1, samples_done - self.done)
        self.slices, self.written, self.done = self.slices + 1, written, samples_done
        if self.slices < PROJECT_AFTER or samples_done >= self.n_samples:
            return
        projected = written + rate * (self.n_samples - samples_done)
        free = shutil.disk_usage(self.tmp.parent).free
        if projected > MARGIN * (written + free):
            raise InputError(f"the streamed file would grow to about "
                             f"{limits.human(projected)} ({limits.human(written)} for the first {samples_done:,} of "
                             f"{self.n_samples:,} samples), far more than the {limits.human(free)} free on "
                             f"{str(self.tmp.parent)!r}; stopped, nothing written (a shorter duration, fewer "
                             "columns, or another disk)")


@dataclass(frozen=True)
class Streamed:
    """What :func:`simulate_to` wrote: the file, its samples and slices, and the quantities
    read off the stream (equal to those of the whole frame)."""

    path: Path
    n_samples: int
    slice_samples: int
    saturation_point_N: float
    ending_point_mm: float
    peak_se_force_N: float
    last: dict  # column -> its value at the last sample


def streaming_reason(need: float) -> str | None:
    """Why a run that needs ``need`` bytes held whole is written in slices (one line), or None
    when it is not."""
    if not limits.fits(need):
        return f"held whole it would need {limits.human(need)}, more than the memory budget"
    if need > STREAM_BYTES:
        return f"held whole it would need {limits.human(need)}, more than {limits.human(STREAM_BYTES)}"
    return None


def _parquet(tmp: Path, run: SlicedRun, size: int, meta: dict, points: StreamPoints) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from musclepipe.pipeline.io import METADATA_KEY, encode_metadata, writer_options

    writer = None
    guard = DiskGuard(tmp, run.n_samples)
    try:
        for k0, rows in run.slices(size):
            points.add(k0, rows)
            # the in-memory path's conversion (write_parquet), slice by slice
            table = pa.Table.from_pandas(frames.build(run.columns, rows, run.dt, first=k0),
                                         preserve_index=False).replace_schema_metadata({})
            if writer is None:
                schema = table.schema.with_metadata({METADATA_KEY: encode_metadata(meta)})
                writer = pq.ParquetWriter(tmp, schema, **writer_options(schema))
            writer.write_table(table, row_group_size=len(table))  # one row group per slice
            del table  # the slice's buffer is the next slice's
            guard.check(k0 + rows.shape[1])
    finally:
        if writer is not None:
            writer.close()


def _csv(tmp: Path, run: SlicedRun, size: int, meta: dict, points: StreamPoints) -> None:
    from musclepipe.pipeline.export import CSV_FLOAT_FORMAT, csv_comment

    guard = DiskGuard(tmp, run.n_samples)
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(csv_comment(meta))
        for k0, rows in run.slices(size):
            points.add(k0, rows)
            frames.build(run.columns, rows, run.dt, first=k0).to_csv(f, index=False, header=k0 == 0,
                                                                     float_format=CSV_FLOAT_FORMAT)
            f.flush()
            guard.check(k0 + rows.shape[1])


def write_sliced(run: SlicedRun, path: str | Path, metadata: dict | None = None,
                 slice_samples: int | None = None) -> Streamed:
    """Write ``run`` to ``path`` slice by slice (:func:`simulate_to`)."""
    from musclepipe.pipeline.io import write_atomic

    path = Path(path)
    if path.suffix not in FORMATS:
        raise InputError(f"path {str(path)!r} must end in {' or '.join(FORMATS)} to be written in slices "
                         "(a .mat file is written whole: musclepipe.simulate, then musclepipe.pipeline.export)")
    size = run.slice_samples(slice_samples)
    meta = {**run.attrs, **(metadata or {})}
    points = StreamPoints(run)
    write = _parquet if path.suffix == ".parquet" else _csv
    write_atomic(path, lambda tmp: write(tmp, run, size, meta, points))
    return Streamed(path, points.n_samples, size, points.saturation_point(), points.ending_point(),
                    points.peak_se_force_N, points.last)


def simulate_to(path: str | Path, model, frequency, load=0.0, duration=None, overrides=None, *, twitch=False,
                end=None, reflex_phase=ReflexPhase.PRODUCT, substeps=None, columns=None, relations=None,
                metadata: dict | None = None, slice_samples: int | None = None, excitation=None) -> Streamed:
    """Simulate one run, as :func:`musclepipe.simulate` with the same arguments and checks, and
    write its samples to ``path`` (``.parquet`` or ``.csv``) as they are computed, in slices of
    ``slice_samples`` samples (default: :data:`~musclepipe.numerics.sliced.SLICE_BYTES` of them); memory is bounded by the slice, not by
    the duration.  The file equals the one ``simulate`` and ``musclepipe run`` write in memory
    (schema, ``musclepipe`` metadata updated with ``metadata``, samples bit for bit), and appears
    whole or not at all (its folder is created if missing, as every write of
    :mod:`musclepipe.pipeline.io`).  Returns a :class:`Streamed` (the saturation and ending
    points read off the stream).  Raises :class:`~musclepipe.errors.InputError` for bad input,
    :class:`~musclepipe.errors.SimulationDiverged` (nothing written) and
    :class:`~musclepipe.pipeline.io.WriteFailed` (an OSError naming the path)."""
    run = SlicedRun(model, frequency, load, duration, overrides, twitch=twitch, end=end, reflex_phase=reflex_phase,
                    substeps=substeps, columns=columns, relations=relations, excitation=excitation)
    return write_sliced(run, path, metadata, slice_samples)

"""``musclepipe run``'s outputs, written all or none, and its handling of Ctrl-C / SIGTERM.

Every output path is checked before the simulation starts: its folder must exist
(``run`` does not create folders: a typo in ``--out`` should not plant a tree of directories
somewhere; ``sweep`` owns its data directory and makes that), be a folder one can write to, and
the path must be UTF-8 (Parquet and rerun take text paths; a byte that is not UTF-8 cannot reach
them).  Then the samples file (Parquet, CSV or MATLAB .mat, by ``--out``'s suffix) goes to a temporary
name beside ``--out``, the recording is written, and only then that file is renamed into place: an error or a signal at any point leaves
neither file (an existing one is left as it was).
"""

from __future__ import annotations

import contextlib
import os
import signal
from dataclasses import dataclass
from pathlib import Path

from musclepipe.errors import InputError, MusclepipeError


def _show(path: Path) -> str:
    return repr(str(path))  # a byte that is not UTF-8 shows as '\udcXX', on one line


def _check_path(option: str, path: Path, suffix: str) -> None:
    if suffix == "frame":  # --out: any format musclepipe.pipeline.export writes
        from musclepipe.pipeline.export import FORMATS

        if path.suffix not in FORMATS:
            raise InputError(f"{option} {_show(path)} must end in {', '.join(FORMATS)} (Parquet, CSV or MATLAB)")
    elif path.suffix != suffix:
        raise InputError(f"{option} {_show(path)} must end in {suffix}")
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(f"{option} {_show(path)}: cannot write a path that is not UTF-8") from None
    if path.is_dir():
        raise InputError(f"{option} {_show(path)} is a directory")
    folder = path.parent
    if not folder.is_dir():
        what = "is not a directory" if folder.exists() else "does not exist (run does not create folders)"
        raise InputError(f"{option} {_show(path)}: cannot write, its folder {_show(folder)} {what}")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{option} {_show(path)}: cannot write into {_show(folder)} (permission denied)")


class RunOutputs:
    """The samples (``--out``: .parquet, .csv or .mat, :mod:`musclepipe.pipeline.export`) and the
    optional recording (``--rrd``) of one run."""

    def __init__(self, out: Path, rrd: Path | None) -> None:
        _check_path("--out", out, "frame")
        if rrd is not None:
            _check_path("--rrd", rrd, ".rrd")
        self.out, self.rrd = out, rrd

    def write(self, df, metadata: dict) -> None:
        from musclepipe.pipeline.export import write_frame

        tmp = self.out.with_name(f".{self.out.name}.{os.getpid()}.tmp{self.out.suffix}")
        rrd_written = False
        step = f"cannot write --out {_show(self.out)}"
        try:
            write_frame(df, tmp, metadata)  # in the format --out's suffix names
            if self.rrd is not None:
                from musclepipe.analysis.recording import write_recording

                step = f"cannot write --rrd {_show(self.rrd)}"
                write_recording(df, self.rrd)
                rrd_written = True
            step = f"cannot rename {_show(tmp)} to --out {_show(self.out)}"
            os.replace(tmp, self.out)
        except BaseException as exc:
            tmp.unlink(missing_ok=True)
            if rrd_written:
                self.rrd.unlink(missing_ok=True)  # type: ignore[union-attr]
            if isinstance(exc, OSError):
                raise MusclepipeError(f"{step}: {exc.strerror or exc}; nothing was written") from None
            if isinstance(exc, MusclepipeError):
                raise MusclepipeError(f"{exc}; nothing was written") from None
            raise

    @property
    def streamable(self) -> bool:
        """Whether these outputs can be written in slices: a .parquet or .csv --out and no --rrd
        (a recording and a .mat file are made of the whole run)."""
        from musclepipe.pipeline.stream import FORMATS

        return self.rrd is None and self.out.suffix in FORMATS

    def simulate(self, model, frequency, kwargs: dict, metadata: dict, factor: float) -> str:
        """Simulate (``kwargs``: :func:`musclepipe.simulate`'s options), write the outputs and say
        what was written (``run``'s message).  The run is held whole and written as before, or,
        when :func:`musclepipe.pipeline.stream.streaming_reason` gives a reason and the outputs
        allow it, written in slices, which one line on stderr says.  ``factor``: the memory the
        in-memory path holds, in units of its results (:func:`musclepipe.numerics.limits.holding`)."""
        import typer

        from musclepipe.numerics import limits
        from musclepipe.numerics.sliced import SlicedRun
        from musclepipe.pipeline import stream

        with limits.holding(factor):
            run = SlicedRun(model, frequency, **kwargs)
            why = stream.streaming_reason(run.in_memory_bytes())
            if why is not None and not self.streamable:  # held whole: refused past the budget
                run.check_held_whole(hint=f"{'--rrd' if self.rrd else 'a .mat file'} needs the whole run in memory; "
                                          "a .parquet or .csv --out without --rrd is written in slices")
                why = None
            if why is None:
                from musclepipe.numerics.quantities import ending_point, saturation_point
                from musclepipe.numerics.solve import simulate

                df = simulate(model, frequency, **kwargs)
                points = saturation_point(df), ending_point(df)
                self.write(df, metadata)
                n = len(df)
            else:
                size = run.slice_samples()
                typer.echo(f"streaming: {why}; writing {_show(self.out)} in slices of {size:,} samples", err=True)
                try:
                    done = stream.write_sliced(run, self.out, metadata, size)
                except OSError as exc:  # io.WriteFailed: names the file and the operation
                    raise MusclepipeError(f"{exc}; nothing was written") from None
                points, n = (done.saturation_point_N, done.ending_point_mm), done.n_samples
        from musclepipe.cli.run_line import run_message

        return run_message(self.out, n, points, df if why is None else None)


class Terminated(BaseException):
    """SIGTERM, raised like KeyboardInterrupt is for SIGINT."""


@dataclass
class Stopped:
    code: int = 0
    name: str = ""
    signals: int = 0


@contextlib.contextmanager
def interruptible():
    """Turn Ctrl-C and SIGTERM inside the block into ``stopped.code`` 130 / 143 (no traceback).

    The first signal stops every kernel call at its next sample hit, in whichever thread it runs
    (:func:`musclepipe.numerics.watch.cancel_all`: ``identify``'s fit runs its starts in threads
    that no ``KeyboardInterrupt`` reaches), and raises in the main thread; later signals only
    stop again, so that the clean-up they interrupt still runs.  A kernel call in the main thread
    is watched (:mod:`musclepipe.numerics.watch`), so the signal is handled within a fraction of a
    second; :meth:`RunOutputs.write` removes what it began."""
    from musclepipe.numerics import watch

    stopped = Stopped()

    def handler(signum, frame) -> None:
        stopped.signals += 1
        watch.cancel_all()
        if stopped.signals == 1:
            raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)
                if signal.getsignal(sig) is not signal.SIG_IGN}  # ignored (nohup) stays ignored
    try:
        yield stopped
    except KeyboardInterrupt:
        _ignore_signals()  # a second Ctrl-C must not raise while the run's files are removed
        stopped.code, stopped.name = 130, "interrupted"
    except Terminated:
        _ignore_signals()
        stopped.code, stopped.name = 143, "terminated"
    finally:
        watch.reset()
        if not stopped.code:  # stopped: both stay ignored until the exit (finalisation would put SIG_DFL back)
            for sig, old in previous.items():
                signal.signal(sig, old)


def call_in_thread(fn):
    """``fn()`` in a thread of its own while the main thread waits in short joins, so that a
    signal's handler runs at once (inside :func:`interruptible`: it stops every kernel call).

    A process-directed signal may be delivered to any thread; its Python handler runs only when
    the main thread next executes bytecode.  A main thread blocked without a timeout (``identify``'s
    fit waits on its starts' futures) therefore ran it only when the fit ended, minutes later.
    When the wait is interrupted, the worker is asked to stop (:func:`musclepipe.numerics.watch.cancel_all`)
    and joined before the exception goes on; further signals do not cut that join short."""
    import threading

    from musclepipe.numerics import watch

    box: dict = {}
    done = threading.Event()  # not Thread.join: an interrupted join marks a live thread stopped (bpo-45274)

    def work() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - raised again in the main thread below
            box["error"] = exc
        finally:
            done.set()

    threading.Thread(target=work, name="musclepipe-command", daemon=True).start()
    try:
        while not done.wait(watch.POLL_S):
            pass
    except BaseException:
        watch.cancel_all()
        while not done.is_set():
            try:
                done.wait(watch.POLL_S)
            except BaseException:  # noqa: BLE001, S112 - the first signal is already on its way
                continue
        raise
    if "error" in box:
        raise box["error"]
    return box.get("value")


def _ignore_signals() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)

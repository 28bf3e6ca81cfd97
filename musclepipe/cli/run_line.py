"""What ``musclepipe run`` says: the line after a run (for a quick release, the release, not the
hold) and, on a terminal, that numba is compiling a model's kernel for the first time."""

from __future__ import annotations

import contextlib
import sys


def run_message(out, n_samples: int, points: tuple[float, float], df=None) -> str:
    """``wrote FILE (N samples); ...``: the saturation and ending points (thesis §5.1), or, for a
    quick release (Model 9's held-then-free end, §5.9), the force at the release and what the
    muscle did after it, from the run's frame ``df`` (None for a run written in slices)."""
    head = f"wrote {out} ({n_samples} samples)"
    meta = {} if df is None else df.attrs.get("musclepipe", {})
    if meta.get("end") != "held_then_free":
        return f"{head}; saturation point {points[0]:.4f} N, ending point {points[1]:.4f} mm"
    from musclepipe.numerics.quantities import hold_end

    release = hold_end(meta)
    after = df[df.time_s > release]
    shortest = int(after.total_length_mm.to_numpy().argmin())
    return (f"{head}; held to the release at {release + meta['parameters']['filter_period']:g} s "
            f"(saturation point {points[0]:.4f} N there); then, against ef = {meta['load_N']:g} N, the "
            f"total length went from {df.total_length_mm[df.time_s <= release].iloc[-1]:.2f} mm to its shortest "
            f"{after.total_length_mm.iloc[shortest]:.2f} mm at {after.time_s.iloc[shortest]:.4f} s and ended at "
            f"{df.total_length_mm.iloc[-1]:.2f} mm")


@contextlib.contextmanager
def compile_notice(model: int, stream=None):
    """On a terminal, say ``compiling Model N (first use, about 20 s)`` once when numba starts to
    compile (its ``numba:compile`` event fires on a cache miss only: a cached kernel says nothing)."""
    stream = sys.stderr if stream is None else stream
    if not stream.isatty():
        yield
        return
    from numba.core import event

    class Notice(event.Listener):
        said = False

        def on_start(self, ev):
            if not self.said:
                self.said = True
                print(f"compiling Model {model} (first use, about 20 s)", file=stream, flush=True)

        def on_end(self, ev):
            pass

    with event.install_listener("numba:compile", Notice()):
        yield

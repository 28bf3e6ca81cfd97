"""Run ids as 64-bit integers: a run id *is* 16 hex digits (8 bytes), so a sweep's driver keeps
its runs and what is complete on disk as sorted ``uint64`` arrays (:mod:`.plan`).  A leaf: the
store, summaries, record and plan modules all read ids through it."""

from __future__ import annotations

import numpy as np

_HEX = np.full(256, 255, dtype=np.uint8)
for _i, _c in enumerate(b"0123456789abcdef"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"ABCDEF"):
    _HEX[_c] = 10 + _i
_SHIFTS = np.arange(60, -1, -4, dtype=np.uint64)


def ids_u64(run_ids) -> np.ndarray:
    """Hex run ids (16 digits) -> uint64, in order."""
    return np.fromiter((int(i, 16) for i in run_ids), dtype=np.uint64, count=len(run_ids))


def u64_hex(values) -> list[str]:
    return [f"{v:016x}" for v in np.asarray(values, dtype=np.uint64).tolist()]


def arrow_u64(column) -> np.ndarray:
    """A pyarrow string (or dictionary) column of run ids -> uint64, without a Python string
    per id: the 16 bytes of each id are read from the column's buffer and decoded at once."""
    import pyarrow as pa
    import pyarrow.compute as pc

    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    out = []
    for a in chunks:
        if pa.types.is_dictionary(a.type):
            a = a.dictionary_decode()
        if len(a) == 0:
            continue
        a = a.cast(pa.string())
        lengths = pc.binary_length(a)
        if a.null_count or pc.min(lengths).as_py() != 16 or pc.max(lengths).as_py() != 16:
            out.append(ids_u64(a.to_pylist()))  # not our ids: the slow way, with its own errors
            continue
        offsets = np.frombuffer(a.buffers()[1], dtype=np.int32)[a.offset:a.offset + len(a) + 1]
        raw = np.frombuffer(a.buffers()[2], dtype=np.uint8)[offsets[0]:offsets[-1]].reshape(-1, 16)
        nib = _HEX[raw]
        if (nib == 255).any():
            raise ValueError("a run id that is not 16 hex digits")
        out.append((nib.astype(np.uint64) << _SHIFTS).sum(axis=1, dtype=np.uint64))
    return np.concatenate(out) if out else np.zeros(0, dtype=np.uint64)


def isin_sorted(sorted_values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``np.isin(x, sorted_values)`` for a sorted array: a binary search per element."""
    out = np.zeros(len(x), dtype=bool)
    if len(sorted_values) == 0 or len(x) == 0:
        return out
    step = 1 << 20  # a block at a time: the positions (8 bytes each) of a million, not of all
    for i in range(0, len(x), step):
        xs = x[i:i + step]
        pos = np.searchsorted(sorted_values, xs)
        pos[pos == len(sorted_values)] = 0
        out[i:i + step] = sorted_values[pos] == xs
    return out


__all__ = ["ids_u64", "u64_hex", "arrow_u64", "isin_sorted"]

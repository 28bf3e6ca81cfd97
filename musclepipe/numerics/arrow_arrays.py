"""Arrow arrays made from their buffers, for the writers on a summaries-only sweep's path.

``pyarrow.array`` asks pandas, on its first call in a process, whether its input is a pandas
object: it imports pandas (its cost: docs/performance.md), which a sweep's driver and workers
never need otherwise.  :func:`array` builds the
same arrays (``pa.array(values, type)``: None is null, NaN stays a float) from numpy buffers
through ``pa.Array.from_buffers``, which asks nothing (``tests/test_arrow_arrays.py`` compares
the two on every type here, and runs a sweep with pandas refused)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pyarrow as pa

#: the fixed-width types the summary rows and the sweep record use, as numpy dtypes
_NUMPY = {pa.int8(): np.int8, pa.int16(): np.int16, pa.int32(): np.int32, pa.int64(): np.int64,
          pa.uint64(): np.uint64, pa.float32(): np.float32, pa.float64(): np.float64, pa.bool_(): np.bool_}


def _validity(values: Sequence) -> tuple[pa.Buffer | None, int]:
    """The validity bitmap (LSB first) of values whose None are null, and the null count."""
    if None not in values:  # the usual case, at C speed
        return None, 0
    valid = np.fromiter((v is not None for v in values), dtype=np.bool_, count=len(values))
    return pa.py_buffer(np.packbits(valid, bitorder="little")), len(values) - int(valid.sum())


def array(values: Sequence | np.ndarray, type: pa.DataType) -> pa.Array:
    """``pa.array(values, type)`` for the types of :data:`_NUMPY` and ``pa.string()``, without
    pyarrow's pandas import; any other type goes to ``pa.array`` itself."""
    if isinstance(values, np.ndarray) and type in _NUMPY and values.dtype.kind in "biuf":
        mask, nulls = None, 0
        data = np.ascontiguousarray(values, dtype=_NUMPY[type])
    elif type in _NUMPY:
        mask, nulls = _validity(values)
        fill = False if type == pa.bool_() else 0
        data = np.array([fill if v is None else v for v in values] if nulls else values, dtype=_NUMPY[type])
    elif type == pa.string():
        mask, nulls = _validity(values)
        encoded = [b"" if v is None else v.encode() for v in values]  # str only, as pa.array
        offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
        np.cumsum(np.fromiter(map(len, encoded), dtype=np.int64, count=len(encoded)), out=offsets[1:])
        if offsets[-1] > np.iinfo(np.int32).max:  # past a string array's 32-bit offsets: pyarrow chunks it
            return pa.array(values, type)
        return pa.Array.from_buffers(type, len(encoded), [mask, pa.py_buffer(offsets.astype(np.int32)),
                                                          pa.py_buffer(b"".join(encoded))], nulls)
    else:
        return pa.array(values, type)
    if type == pa.bool_():
        data = np.packbits(data, bitorder="little")
    return pa.Array.from_buffers(type, len(values), [mask, pa.py_buffer(data)], nulls)

"""Best-effort control of the number of OpenBLAS threads.

numpy's batched ``matmul`` on many small matrices runs one BLAS call per
frequency line; letting OpenBLAS thread each tiny call is slower and, on a
busy 2-core machine, erratic (its idle threads spin and compete with the
FFT and product threads: measured 2x slower end to end). The streamed
spectral accumulation therefore runs its own threads (the GIL is released
in ``matmul`` and the FFT) and sets OpenBLAS to one thread for the duration
of the call (process-wide, as threadpoolctl does), restoring it afterwards.
Without the OpenBLAS symbols this is a no-op.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading
from contextlib import contextmanager

import numpy as np

_funcs: tuple | None = None
_lock = threading.Lock()
_depth = 0
_saved = 0


def _find():
    global _funcs
    if _funcs is not None:
        return _funcs or None
    _funcs = ()
    libdir = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "numpy.libs")
    for path in sorted(glob.glob(os.path.join(libdir, "*openblas*.so*"))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in (
            ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
            ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
            ("openblas_get_num_threads", "openblas_set_num_threads"),
        ):
            get = getattr(lib, get_name, None)
            put = getattr(lib, set_name, None)
            if get is not None and put is not None:
                get.restype = ctypes.c_int
                put.argtypes = [ctypes.c_int]
                put.restype = None
                _funcs = (get, put)
                return _funcs
    return None


@contextmanager
def single_thread_blas():
    """Run the block with OpenBLAS limited to one thread (re-entrant, thread-safe)."""
    global _depth, _saved
    f = _find()
    if f is None:
        yield
        return
    get, put = f
    with _lock:
        if _depth == 0:
            _saved = int(get())
            put(1)
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                put(max(1, _saved))

"""Limit the BLAS libraries to one thread for the duration of a block.

numpy's batched ``matmul`` on many small matrices runs one BLAS call per
frequency line; letting OpenBLAS thread each tiny call is slower and, on a
busy 2-core machine, erratic (its idle threads spin and compete with the
FFT and product threads: measured 2x slower end to end). The streamed
spectral accumulation therefore runs its own threads (the GIL is released
in ``matmul`` and the FFT) and sets BLAS to one thread for the duration of
the call, restoring it afterwards.

The limit goes through :mod:`threadpoolctl`, which finds every BLAS loaded
in the process (numpy's and scipy's OpenBLAS, MKL, BLIS, conda builds) by the
symbols each one exports; the limit is process-wide, as BLAS thread counts are.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from threadpoolctl import ThreadpoolController

__all__ = ["single_thread_blas"]

_lock = threading.Lock()
_depth = 0
_limiter: Any = None


@contextmanager
def single_thread_blas() -> Iterator[None]:
    """Run the block with every loaded BLAS limited to one thread (re-entrant, thread-safe).

    threadpoolctl's own limiter restores the counts it saw on entry, so two
    threads entering and leaving in turn could restore each other's limit of
    one: here only the outermost entry sets the limit and the last exit
    restores it.
    """
    global _depth, _limiter
    with _lock:
        if _depth == 0:
            # the libraries are looked up at every outermost entry: a BLAS loaded since (scipy.linalg's) is limited too
            _limiter = ThreadpoolController().limit(limits=1, user_api="blas")
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _limiter.restore_original_limits()
                _limiter = None

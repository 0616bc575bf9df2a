"""Lazy 2-D arrays: channels x samples computed from the cards only for the range asked.

A :class:`LazyArray` has ``shape``, ``dtype``, ``ndim``, ``len()`` and
``[...]`` like a numpy array, and ``np.asarray(x)`` materialises it, but
``x[:, a:b]``, ``x[i]`` and ``x[i, a:b]`` decode, orient and align only
columns ``a..b-1`` of the rows asked.  So the functions of :mod:`oma` that
read a ``numpy.memmap`` block by block stream the cards without ever holding
the record: memory is one block, whatever the record length.

The values are those a materialised array would hold: every output sample
depends only on its two neighbours on the logger's own clock (linear
interpolation), so the block edges do not change anything.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

#: columns computed per piece when a large range is asked (memory: rows x this x 8 bytes)
PIECE_SAMPLES = 1 << 20
#: blocks larger than this (bytes of data + masks) are returned without being cached: a
#: materialised record (``np.asarray``) must not be held twice
CACHE_MAX_BYTES = 64 * 1024 * 1024

Block = tuple[np.ndarray, np.ndarray, np.ndarray]


class BlockSource:
    """Rows x columns of a channel set, computed on request, the last request cached.

    Parameters
    ----------
    n_rows, n_samples : the full shape.
    compute : ``compute(a, b, rows)`` -> (data (len(rows), b-a), valid (len(rows), b-a) bool,
        saturated (len(rows), b-a) bool) for columns ``a..b-1`` (0 <= a <= b <= n_samples) and
        the sorted row indices ``rows``.
    dtype : dtype of ``data``.
    groups : rows that are computed together anyway (e.g. the components of one logger): a
        request for one of them computes the group, so that the next row is cached.
    keep : blocks kept (least recently used dropped first); memory is ``keep`` blocks.

    ``data``, ``valid`` and ``saturated`` are views that share this source: reading
    ``data[:, a:b]`` then ``valid[:, a:b]`` (as :func:`oma.spectral.spectral_matrix` does)
    decodes the cards once.
    """

    def __init__(self, n_rows: int, n_samples: int, compute: Callable[[int, int, Sequence[int]], Block],
                 dtype=np.float64, groups: Optional[Sequence[Sequence[int]]] = None, keep: int = 1):
        self.n_rows, self.n_samples = int(n_rows), int(n_samples)
        self.compute = compute
        self.dtype = np.dtype(dtype)
        self._group_of = {}
        for g in groups or [[r] for r in range(self.n_rows)]:
            for r in g:
                self._group_of[int(r)] = tuple(int(x) for x in g)
        self.keep = max(1, int(keep))
        self._cache: list[tuple[int, int, tuple[int, ...], Block]] = []  # most recent last
        self.fresh = False  # the last block returned is nobody else's (not cached): no copy needed
        #: number of columns computed so far x rows (for tests and benchmarks: the decode work)
        self.computed = 0

    def block(self, a: int, b: int, rows: Sequence[int]) -> Block:
        """(data, valid, saturated) of ``rows`` over columns ``a..b-1``; see the class docstring."""
        rows = [int(r) for r in rows]
        for i in range(len(self._cache) - 1, -1, -1):
            c = self._cache[i]
            if c[0] <= a and b <= c[1] and set(rows) <= set(c[2]):
                if i != len(self._cache) - 1:
                    self._cache.append(self._cache.pop(i))
                pos = {r: j for j, r in enumerate(c[2])}
                sel = [pos[r] for r in rows]
                self.fresh = False
                data, valid, sat = c[3]
                cols = slice(a - c[0], b - c[0])
                return data[sel, cols], valid[sel, cols], sat[sel, cols]
        want = sorted({g for r in rows for g in self._group_of.get(r, (r,))})
        m = max(0, b - a)
        data = np.empty((len(want), m), dtype=self.dtype)
        valid = np.empty((len(want), m), dtype=bool)
        sat = np.empty((len(want), m), dtype=bool)
        for p0 in range(a, b, PIECE_SAMPLES):
            p1 = min(b, p0 + PIECE_SAMPLES)
            d, v, s = self.compute(p0, p1, want)
            data[:, p0 - a : p1 - a], valid[:, p0 - a : p1 - a], sat[:, p0 - a : p1 - a] = d, v, s
        self.computed += m * len(want)
        pos = {r: i for i, r in enumerate(want)}
        sel = [pos[r] for r in rows]
        if data.nbytes + valid.nbytes + sat.nbytes > CACHE_MAX_BYTES:
            # the caller gets the only copy (see LazyArray.__getitem__)
            self.fresh = True
        else:
            self.fresh = False
            self._cache.append((a, b, tuple(want), (data, valid, sat)))
            del self._cache[: -self.keep]
        if sel == list(range(len(want))):
            return data, valid, sat
        return data[sel], valid[sel], sat[sel]

    def clear(self) -> None:
        """Drop the cached blocks."""
        self._cache = []


class LazyArray:
    """A (n_rows, n_samples) array computed on request from a :class:`BlockSource`.

    ``kind`` is ``"data"`` (the source's dtype), ``"valid"`` or ``"saturated"`` (bool).
    Indexing with an integer or slice, a list of rows, then an integer or slice of columns
    computes only those; any other index (boolean masks, ``None``, ...) materialises the whole
    array first.  ``np.asarray(x)`` materialises it (``x.nbytes`` bytes).
    """

    ndim = 2

    def __init__(self, source: BlockSource, kind: str):
        if kind not in ("data", "valid", "saturated"):
            raise ValueError(f"kind must be 'data', 'valid' or 'saturated', got {kind!r}")
        self.source = source
        self.kind = kind
        self._k = ("data", "valid", "saturated").index(kind)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.source.n_rows, self.source.n_samples)

    @property
    def dtype(self) -> np.dtype:
        return self.source.dtype if self.kind == "data" else np.dtype(bool)

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def nbytes(self) -> int:
        """Bytes of the materialised array."""
        return self.size * self.dtype.itemsize

    def __len__(self) -> int:
        return self.shape[0]

    def __repr__(self) -> str:
        return f"LazyArray({self.kind}, shape={self.shape}, dtype={self.dtype})"

    def _rows(self, key) -> tuple[Optional[list[int]], bool]:
        """Row indices for ``key`` and whether the row axis is dropped; (None, _) if not simple."""
        n = self.shape[0]
        if isinstance(key, (int, np.integer)) and not isinstance(key, (bool, np.bool_)):
            i = int(key)
            if not -n <= i < n:
                raise IndexError(f"row {i} out of range for {n} rows")
            return [i % n], True
        if isinstance(key, slice):
            return list(range(n))[key], False
        if isinstance(key, (list, tuple, np.ndarray)):
            k = np.asarray(key)
            if k.ndim != 1:
                return None, False
            if k.dtype == bool:
                if k.size != n:
                    raise IndexError(f"boolean row index of {k.size} for {n} rows")
                return np.flatnonzero(k).tolist(), False
            if k.size == 0:
                return [], False
            if not np.issubdtype(k.dtype, np.integer):
                return None, False
            if k.min() < -n or k.max() >= n:
                raise IndexError(f"row index out of range for {n} rows")
            return (k % n).tolist(), False
        return None, False

    def __getitem__(self, key) -> np.ndarray:
        k = key if isinstance(key, tuple) else (key,)
        if len(k) > 2 or any(x is None or x is Ellipsis for x in k):
            return np.asarray(self)[key]
        rk = k[0] if len(k) > 0 else slice(None)
        ck = k[1] if len(k) > 1 else slice(None)
        rows, drop_row = self._rows(rk)
        n = self.shape[1]
        local: slice | np.ndarray  # the columns asked within [a, b): a slice, or offsets for a non-unit step
        if rows is None:
            return np.asarray(self)[key]
        if isinstance(ck, (int, np.integer)) and not isinstance(ck, (bool, np.bool_)):
            j = int(ck)
            if not -n <= j < n:
                raise IndexError(f"column {j} out of range for {n} samples")
            j %= n
            a, b, local, drop_col = j, j + 1, slice(None), True
        elif isinstance(ck, slice):
            idx = range(*ck.indices(n))
            drop_col = False
            if len(idx) == 0:
                a, b, local = 0, 0, slice(None)
            elif idx.step == 1:
                a, b, local = idx.start, idx.stop, slice(None)
            else:
                a, b = min(idx[0], idx[-1]), max(idx[0], idx[-1]) + 1
                local = np.asarray(idx) - a
        else:
            return np.asarray(self)[key]
        if not rows or b <= a:
            m = 1 if drop_col else (len(range(*ck.indices(n))) if isinstance(ck, slice) else 0)
            out = np.empty((len(rows), m), dtype=self.dtype)
        else:
            out = self.source.block(a, b, sorted(set(rows)))[self._k]
            order = sorted(set(rows))
            if rows != order:
                pos = {r: i for i, r in enumerate(order)}
                out = out[[pos[r] for r in rows]]
            # a copy: the source keeps its block for the next view, and callers may write into theirs
            # (a large block is not kept: it is the caller's already)
            if isinstance(local, slice):
                out = out[:, local] if self.source.fresh else np.array(out[:, local])
            else:
                out = out[:, local]
        if drop_col:
            out = out[:, 0]
        if drop_row:
            out = out[0]
        return out

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        out = self[:, :]
        return out if dtype is None else out.astype(dtype, copy=False)

    def blocks(self, chunk: int = PIECE_SAMPLES):
        """Yield ``(start, block (n_rows, m))`` over the columns, ``chunk`` at a time."""
        for a in range(0, self.shape[1], int(chunk)):
            yield a, self[:, a : a + int(chunk)]


def is_sliceable(x) -> bool:
    """True for arrays read by slices without conversion: numpy arrays (memmap included) and LazyArray."""
    return isinstance(x, (np.ndarray, LazyArray))

"""Prototypes that are 8-bit pixels scaled to [0, 1]: their nearest ones found exactly on the bytes.

Images reach the trees as ``b / 255.0`` with b in 0..255 (the navigation
agent's windows, for one); a prototype kept from such samples, or averaged
only with samples equal to it, stays ``b / 255.0`` exactly. For a query
x = a / 255 and prototypes p = b / 255 of dimension d, the squared distance
that :meth:`~cortexdev.tree.tree.HDRTree.search` ranks by,
``|p|^2 - 2 x.p + |x|^2`` in float64 (any summation order, as BLAS and
einsum give it), is within

    eps(d) = 4 d^2 u / (1 - d u) + 8 d u      (u = 2^-53, unit roundoff; every value in [0, 1])

of the exact D / 255^2, where D = |a - b|^2 is an integer: each of the three
float64 dot products is off by at most d u / (1 - d u) times the sum of its
d terms, at most d (Higham, *Accuracy and Stability of Numerical
Algorithms*, §3.1), the subtraction and the addition round by at most 4 d u
together, and rounding a / 255 to float64 moves |x - p|^2 by at most
4 d u. Two integer distances that differ differ by at least 1, so where
``2 eps(d) < 1 / 255^2`` (d up to :data:`MAX_FEATURES`) the float64 ranking
orders them as the integers do.
The ``k`` nearest prototypes that search returns are then the ``k`` of
smallest D whenever the k-th and (k+1)-th smallest D differ; an exact tie
there is left to the float64 search, whose choice between the two depends on
rounding. Reading one byte per feature instead of eight is what makes this
faster: a single-sample search is bound by reading its leaves' prototypes.

:class:`PixelStore` keeps the bytes of a tree's prototypes by id, with the
sums of their blocks of :data:`BLOCK` features, and finds the k nearest
without computing every distance (:func:`_nearest`): a block sum bounds the
distance from below, D >= sum_j (S_j(a) - S_j(b))^2 / BLOCK, and a distance
whose partial sum already exceeds the k-th smallest found so far is left
unfinished. Both only drop prototypes farther than that k-th, so the set
and the detection of a tie are those of the complete computation; in
integers, so exact. The bound prunes most of a whole-tree search (a short
sample's) and little of one leaf's, whose prototypes lie at similar
distances from the query (docs/benchmarks.md, "Navigation agent").
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["BLOCK", "MAX_FEATURES", "PixelStore", "as_bytes", "block_sums", "squared_distances"]

MAX_FEATURES = 2**16
"""Largest d of the byte search: 2 eps(d) = 3.8e-6 < 1 / 255^2 = 1.5e-5."""


def as_bytes(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b, exact) of rows x (..., d): the nearest bytes ``b`` (uint8) and whether ``x == b / 255.0`` in every feature."""
    x = np.asarray(x, dtype=np.float64)
    rows = np.ascontiguousarray(x).reshape(-1, x.shape[-1])
    b, exact = _as_bytes(rows, np.empty(rows.shape, dtype=np.uint8), np.empty(len(rows), dtype=np.bool_))
    return b.reshape(x.shape), exact.reshape(x.shape[:-1])


@njit(cache=True, nogil=True)
def _as_bytes(x, b, exact):
    for r in range(x.shape[0]):
        exact[r] = True
        for i in range(x.shape[1]):
            v = min(max(np.rint(x[r, i] * 255.0), 0.0), 255.0)
            b[r, i] = np.uint8(v)
            if v / 255.0 != x[r, i]:
                exact[r] = False
    return b, exact


_CHUNK = 1024
"""Features of one int32 partial sum: 1024 * 255^2 < 2^31, so every partial sum is exact."""

BLOCK = 32
"""Features per block sum of the lower bound (the last block may be shorter); 32 * 255 < 2^15 fits int16."""


@njit(cache=True, nogil=True)
def squared_distances(prototypes, query, out):
    """``out[r] = |prototypes[r] - query|^2`` exactly, prototypes (n, d) and query (d,) uint8."""
    for r in range(prototypes.shape[0]):
        out[r] = _distance(prototypes[r], query, -1.0)
    return out


@njit(cache=True, nogil=True)
def _chunk(row, query):
    """sum_i (row[i] - query[i])^2 of two byte rows of at most :data:`_CHUNK` features, in int32.

    Numba types ``t * t`` of int32 as int64; the sum is cut back to int32
    only at the end, which is exact (it is below 2^31) and lets LLVM keep
    the whole reduction in 32-bit vector lanes (twice the lanes of int64:
    docs/benchmarks.md, "Navigation agent").
    """
    total = 0
    for i in range(row.shape[0]):
        t = np.int32(row[i]) - np.int32(query[i])
        total += t * t
    return np.int32(total)


@njit(cache=True, nogil=True, inline="always")
def _distance(row, query, limit):
    """|row - query|^2 exactly (bytes), or -1 as soon as a partial sum exceeds ``limit`` (>= 0; -1: no limit).

    Exact int32 partial sums of :data:`_CHUNK` features add up in int64;
    they only grow, so a total past ``limit`` stays past it.
    """
    n = query.shape[0]
    total = np.int64(0)
    for start in range(0, n, _CHUNK):
        stop = min(start + _CHUNK, n)
        total += _chunk(row[start:stop], query[start:stop])
        if 0.0 <= limit < total:
            return np.int64(-1)
    return total


@njit(cache=True, nogil=True)
def _block_sums(b, sums):
    for r in range(b.shape[0]):
        for j in range(sums.shape[1]):
            total = 0
            for i in range(j * BLOCK, min((j + 1) * BLOCK, b.shape[1])):
                total += b[r, i]
            sums[r, j] = total
    return sums


def block_sums(b: np.ndarray) -> np.ndarray:
    """Sums of consecutive blocks of :data:`BLOCK` features of byte rows b (n, d): (n, ceil(d / BLOCK)) int16."""
    b = np.ascontiguousarray(b, dtype=np.uint8)
    return _block_sums(b, np.empty((len(b), -(-b.shape[1] // BLOCK)), dtype=np.int16))


@njit(cache=True, nogil=True, fastmath=True, inline="always")
def _bounds(sums, candidates, query_sums, out):
    """``out[r] = sum_j (sums[candidates[r], j] - query_sums[j])^2``, exact: integer terms, totals below 2^53."""
    for r in range(len(candidates)):
        row = sums[candidates[r]]
        total = 0.0
        for j in range(query_sums.shape[0]):
            t = np.float64(row[j]) - query_sums[j]
            total += t * t
        out[r] = total
    return out


@njit(cache=True, nogil=True, fastmath=True)
def _nearest(store, candidates, x, k, out):
    """The k nearest of ``candidates`` (ids into the store) to the row x (d,) float64; see :meth:`PixelStore.nearest`.

    Returns 0 with the ids in ``out``, sorted; 1 for an exact tie for the
    k-th place; 2 where x or a candidate is not bytes. Every candidate gets
    the lower bound ``D >= sum_j (S_j(a) - S_j(b))^2 / BLOCK``
    (Cauchy-Schwarz on each block, of at most BLOCK features). The
    candidates of the k smallest bounds go first, so that the k-th smallest
    distance so far, T, is near its final value; a later candidate is
    skipped when its bound exceeds BLOCK * T and abandoned when its partial
    sum exceeds T: both have D > T, so neither is among the k nearest nor
    tied with the k-th. A tie is a fully computed candidate outside the k
    with D equal to the final T. (fastmath serves the bounds' sums of integers;
    x is read by :func:`_as_bytes`, compiled without it, so that its test
    ``b / 255.0 == x`` divides exactly.)
    """
    prototypes, sums, exact = store
    b, exact_query = _as_bytes(x.reshape((1, x.shape[0])), np.empty((1, x.shape[0]), np.uint8), np.empty(1, np.bool_))
    m = len(candidates)
    if not exact_query[0]:
        return 2
    for r in range(m):
        if not exact[candidates[r]]:
            return 2
    if m <= k:
        out[:m] = np.sort(candidates)
        return 0
    query = b[0]
    bounds = _bounds(sums, candidates, _block_sums(b, np.empty((1, sums.shape[1]), np.int16))[0].astype(np.float64),
                     np.empty(m))
    first = np.partition(bounds, k - 1)[k - 1]
    best = np.empty(k, np.int64)
    filled, worst, last = 0, 0, -1
    excluded = np.iinfo(np.int64).max
    for phase in range(2):
        for r in range(m):
            if (bounds[r] <= first) != (phase == 0) or filled == k and bounds[r] > BLOCK * last:
                continue
            c = candidates[r]
            distance = _distance(prototypes[c], query, np.float64(last))
            if distance < 0:
                continue
            if filled < k:
                best[filled], out[filled] = distance, c
                filled += 1
                if filled == k:
                    worst = np.argmax(best)
                    last = best[worst]
            elif distance < last:
                excluded = min(excluded, last)
                best[worst], out[worst] = distance, c
                worst = np.argmax(best)
                last = best[worst]
            else:
                excluded = min(excluded, distance)
    if excluded == last:
        return 1
    out.sort()
    return 0


class PixelStore:
    """8-bit copies of a tree's prototypes, by prototype id, with their :data:`BLOCK` sums (derived state).

    Row ``i`` holds prototype i as bytes b (uint8, d), whether it is exactly
    ``b / 255.0`` (``exact``), and the block sums of b (int16) that bound
    its distances from below. :meth:`set` keeps a row up to date when the
    prototype is created or averaged; ids are never reused, so a prototype
    that moves to another leaf keeps its row.
    """

    def __init__(self, n_features: int):
        self.n_prototypes = 0
        self.bytes = np.zeros((16, n_features), dtype=np.uint8)
        self.sums = np.zeros((16, -(-n_features // BLOCK)), dtype=np.int16)
        self.exact = np.zeros(16, dtype=np.bool_)
        self.ids = np.arange(16)

    @classmethod
    def from_rows(cls, ids: np.ndarray, X: np.ndarray, n_features: int) -> "PixelStore":
        """The store of prototypes ``X`` (n, d) float64 with ids a permutation of 0 .. n - 1."""
        store = cls(n_features)
        store._grow(len(ids))
        b, exact = as_bytes(X)
        store.bytes[ids], store.exact[ids], store.sums[ids] = b, exact, block_sums(b)
        store.n_prototypes = len(ids)
        return store

    def _grow(self, needed: int) -> None:
        if needed > len(self.exact):
            size = max(needed, 2 * len(self.exact))
            for name in ("bytes", "sums", "exact"):
                old = getattr(self, name)
                grown = np.zeros((size, *old.shape[1:]), dtype=old.dtype)
                grown[: len(old)] = old
                setattr(self, name, grown)
            self.ids = np.arange(size)

    def set(self, prototype_id: int, x: np.ndarray) -> None:
        """Prototype ``prototype_id`` (an existing id or the next one) is now x (d,) float64."""
        self._grow(prototype_id + 1)
        b, exact = as_bytes(x[None])
        self.bytes[prototype_id], self.exact[prototype_id] = b[0], exact[0]
        self.sums[prototype_id] = block_sums(b)[0]
        self.n_prototypes = max(self.n_prototypes, prototype_id + 1)

    def nearest(self, candidates: np.ndarray | None, x: np.ndarray, k: int) -> np.ndarray | None:
        """The k candidate ids nearest the row x (d,) float64 in integer distance, sorted; None where bytes cannot decide.

        ``candidates`` are prototype ids (None: every prototype). None is
        returned where x or a candidate is not bytes, or where the k-th and
        the (k + 1)-th smallest distances are equal (:meth:`HDRTree.search
        <cortexdev.tree.tree.HDRTree.search>` then decides by rounding).
        With at most k candidates, all of them.
        """
        if candidates is None:
            candidates = self.ids[: self.n_prototypes]
        out = np.empty(min(k, len(candidates)), dtype=np.int64)
        x = np.ascontiguousarray(x, dtype=np.float64)
        status = _nearest((self.bytes, self.sums, self.exact), candidates, x, k, out)
        return None if status else out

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
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["MAX_FEATURES", "as_bytes", "squared_distances"]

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


_CHUNK = 256
"""Terms summed in float32 before a float64 total: 256 * 255^2 < 2^24, so every partial sum is an exact integer."""


@njit(cache=True, nogil=True, fastmath=True)
def squared_distances(prototypes, query, out):
    """``out[r] = |prototypes[r] - query|^2`` exactly, prototypes (n, d) uint8, query (d,) float32 holding bytes.

    The terms are integers of at most 255^2, summed in float32 lanes by
    chunks of :data:`_CHUNK`: whatever order the vectorised sum takes
    (fastmath lets it reassociate), each partial sum is a sum of integers
    below 2^24, so exact; the chunk totals add exactly in float64.
    """
    n = query.shape[0]
    full = n // _CHUNK * _CHUNK
    for r in range(prototypes.shape[0]):
        row = prototypes[r]
        total = 0.0
        for start in range(0, full, _CHUNK):
            partial = np.float32(0.0)
            for i in range(_CHUNK):
                t = np.float32(row[start + i]) - query[start + i]
                partial += t * t
            total += partial
        partial = np.float32(0.0)
        for i in range(full, n):
            t = np.float32(row[i]) - query[i]
            partial += t * t
        out[r] = np.int64(total + partial)
    return out

"""The in-place arithmetic, compiled: the one copy every network calls (§4.6, Alg. 1, §5.6-5.7).

One sample at a time: each sample's competition depends on the weights the
previous one left, so the loop over samples cannot be batched, and in NumPy
its per-sample overhead dominates. Neuron grids are C-ordered: neuron
(r, c, d) is index ``(r * cols + c) * depth + d``.

An area is one :class:`Area`: the arrays of a layer (weights, ages, norms)
and the constants of its rule. The steps:

=====================  ==========================================  ===============
step                   kernel                                      equation
=====================  ==========================================  ===============
pre-response           :func:`cosine`, :func:`pre_response`,        Eq. 4.10, 5.2-5.3
                       :func:`sparse_cosine`, :func:`one_hot_cosine`,
                       :func:`mix`, :func:`nonlinearity`
laminar competition    :func:`mix_separate`                        Eq. 5.4-5.5
top-k and neighbours   :func:`first_max`, :func:`compete_row`,      Eq. 4.6, 5.4,
                       :func:`fire_winner`                         Alg. 1 l. 10-12
recruitment            :func:`recruit_idle`, :func:`recruit_unfired`  (additions)
Hebbian update         :func:`hebbian_update`                      Eq. 4.11, 5.7
norm upkeep            :func:`row_norms`, :func:`refresh_norms`
the whole loop         :func:`online_update`                       Alg. 1
=====================  ==========================================  ===============

One alpha convention: ``alpha`` weights the top-down cosine,
``(1 - alpha) b + alpha t`` (Eq. 4.10). Chapter 5 writes Eq. 5.5 with its
alpha on the bottom-up side; the Where-What Network converts its parameters
once, when it builds its areas.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from cortexdev.plasticity import phi_scalar

__all__ = [
    "Area", "TIE_DECIMALS", "row_norms", "refresh_norms", "cosine", "pre_response", "sparse_cosine",
    "one_hot_cosine", "mix_value", "mix", "pre_response_rows", "mix_separate", "nonlinearity", "first_max", "spread_row", "compete_row",
    "fire_winner", "firing_rows", "recruit_idle", "recruit_unfired", "hebbian_update", "learn_rows",
    "online_update", "scan_rows",
]

TIE_DECIMALS = 12
"""Pre-responses equal to this many decimals are ties, broken toward the lower index."""


class Area(NamedTuple):
    """One layer's arrays and rule constants, as the kernels take them (the arrays are views, mutated in place).

    ``top_down`` is (n, 0) for a layer without top-down weights; the norms
    are kept equal to the rows' Euclidean norms by :func:`hebbian_update`.
    """

    bottom_up: np.ndarray
    """(n, d) float64 bottom-up weights."""
    top_down: np.ndarray
    """(n, m) float64 top-down weights, m >= 0."""
    ages: np.ndarray
    """(n,) int64 ages (updates + 1)."""
    bottom_norms: np.ndarray
    """(n,) float64 norms of the bottom-up rows."""
    top_norms: np.ndarray
    """(n,) float64 norms of the top-down rows."""
    grid: np.ndarray
    """(3,) int64 (rows, cols, depth)."""
    alpha: float
    """Weight of the top-down cosine (Eq. 4.10)."""
    schedule: np.ndarray
    """(4,) float64 amnesic schedule (t1, t2, c, r)."""
    g_slope: float
    """Slope of the sigmoid g of Eq. 4.10; 0 is the identity."""
    g_centre: float
    """Pre-response at which g is 1/2."""


# ------------------------------------------------------------ pre-response
@njit(cache=True)
def row_norms(W, out):
    """out[i] = |W[i]|."""
    for i in range(W.shape[0]):
        out[i] = np.sqrt(np.dot(W[i], W[i]))


@njit(cache=True)
def refresh_norms(W, firing, out):
    """out[i] = |W[i]| for the firing rows (the others did not change)."""
    for i in range(W.shape[0]):
        if firing[i]:
            out[i] = np.sqrt(np.dot(W[i], W[i]))


@njit(cache=True, inline="always")
def cosine(dot, w_norm, x_norm):
    """dot / (|w| |x|), and 0 when either vector is zero (never NaN)."""
    if w_norm == 0.0 or x_norm == 0.0:
        return 0.0
    return dot / (w_norm * x_norm)


@njit(cache=True, inline="always")
def mix_value(bottom, top, alpha):
    """Eq. 4.10 inside g: (1 - alpha) bottom-up cosine + alpha top-down cosine."""
    return (1.0 - alpha) * bottom + alpha * top


@njit(cache=True)
def mix(bottom, top, alpha, out):
    """out = (1 - alpha) bottom + alpha top, neuron by neuron (Eq. 4.10)."""
    for i in range(out.shape[0]):
        out[i] = mix_value(bottom[i], top[i], alpha)


@njit(cache=True)
def nonlinearity(values, slope, centre):
    """g of Eq. 4.10 in place: ``1 / (1 + exp(-slope (v - centre)))``; slope 0 leaves the values as they are.

    The dissertation calls g_i neuron-specific and gives no rule that makes
    neurons differ, so every neuron of an area shares slope and centre.
    """
    if slope == 0.0:
        return
    for i in range(values.shape[0]):
        values[i] = 1.0 / (1.0 + np.exp(-slope * (values[i] - centre)))


@njit(cache=True)
def pre_response(bottom_dots, bottom_norms, x_norms, rows, top_dots, top_norms, z_norm, alpha, out):
    """Eq. 4.10 of one sample from its dot products: out[i] = (1 - alpha) cos_b + alpha cos_t, before g.

    Neuron i's bottom-up input has norm ``x_norms[rows[i]]`` (one shared
    input, or a receptive field per neuron); ``top_dots`` may be empty (no
    top-down input), which leaves the top-down term 0.
    """
    has_top = top_dots.shape[0] > 0
    for i in range(out.shape[0]):
        b = cosine(bottom_dots[i], bottom_norms[i], x_norms[rows[i]])
        t = cosine(top_dots[i], top_norms[i], z_norm) if has_top else 0.0
        out[i] = mix_value(b, t, alpha)


@njit(cache=True)
def sparse_cosine(W, w_norm, y, out):
    """out[i] = cos(W[i], y), reading only the non-zero entries of y (responses are sparse)."""
    nz = np.flatnonzero(y)
    y_norm = np.sqrt(np.dot(y, y))
    for i in range(W.shape[0]):
        if w_norm[i] == 0.0 or y_norm == 0.0:
            out[i] = 0.0
        else:
            s = 0.0
            for j in nz:
                s += W[i, j] * y[j]
            out[i] = s / (w_norm[i] * y_norm)  # cosine(s, w_norm[i], y_norm), without its second test


@njit(cache=True)
def one_hot_cosine(T, t_norm, index, out):
    """out[i] = cos(T[i], e_index): the top-down pre-response to one imposed motor neuron (Eq. 5.3)."""
    for i in range(T.shape[0]):
        out[i] = cosine(T[i, index], t_norm[i], 1.0)


@njit(cache=True)
def mix_separate(bottom, top, alpha, candidates, out):
    """Eq. 5.4-5.5 read literally: top-1 of L4 and of L2/3 apart, then mixed (the two winners alone non-zero)."""
    out[:] = 0.0
    i4 = first_max(bottom, candidates)
    i23 = first_max(top, candidates)
    out[i4] += (1.0 - alpha) * bottom[i4]
    out[i23] += alpha * top[i23]


# ------------------------------------------------------------- competition
@njit(cache=True)
def first_max(values, candidates):
    """Index of the largest value among candidates; values equal to 12 decimals go to the lowest index.

    The same as an argmax of ``round(values, 12)``, but rounding only the few
    values within 1e-12 of the maximum. Returns -1 when there is no candidate.
    """
    best = -1
    top = -np.inf
    for i in range(values.shape[0]):
        if candidates[i] and (best < 0 or values[i] > top):
            best, top = i, values[i]
    if best <= 0:
        return best
    key = np.round(top, TIE_DECIMALS)
    low = top - 10.0 ** (-TIE_DECIMALS)
    for i in range(best):
        if candidates[i] and values[i] >= low and np.round(values[i], TIE_DECIMALS) == key:
            return i
    return best


@njit(cache=True)
def spread_row(winner, offsets, grid, firing):
    """Mark ``winner`` and its in-grid neighbours (``offsets``, (M, 3)) in ``firing`` (bool, in place)."""
    rows, cols, depth = grid[0], grid[1], grid[2]
    r, c, d = winner // (cols * depth), (winner // depth) % cols, winner % depth
    for m in range(offsets.shape[0]):
        rr, cc, dd = r + offsets[m, 0], c + offsets[m, 1], d + offsets[m, 2]
        if 0 <= rr < rows and 0 <= cc < cols and 0 <= dd < depth:
            firing[(rr * cols + cc) * depth + dd] = True


@njit(cache=True)
def compete_row(pre, k, offsets, grid, candidates, firing):
    """Lateral inhibition: top-k of ``pre`` among ``candidates`` plus their grid neighbours -> ``firing`` (in place)."""
    open_ = candidates.copy()
    for _ in range(k):
        best = first_max(pre, open_)
        open_[best] = False
        spread_row(best, offsets, grid, firing)


@njit(cache=True)
def firing_rows(pre, k, offsets, grid, candidates, firing):
    """:func:`compete_row` for every row of ``pre`` (batched responses, no learning)."""
    for t in range(pre.shape[0]):
        compete_row(pre[t], k, offsets, grid, candidates[t], firing[t])


@njit(cache=True)
def fire_winner(winner, response, offsets, grid, firing, y):
    """The winner fires with its response, and so do its grid neighbours whose response is positive."""
    firing[:] = False
    y[:] = 0.0
    spread_row(winner, offsets, grid, firing)
    for i in range(response.shape[0]):
        if firing[i] and (i == winner or response[i] > 0.0):
            y[i] = response[i]
        else:
            firing[i] = False


@njit(cache=True)
def recruit_idle(winner, match, below, candidates, last_fired, now, idle_after):
    """A winner whose bottom-up ``match`` is below ``below`` gives way to an idle candidate.

    Idle: silent for more than ``idle_after`` presentations (``now -
    last_fired``); the idle candidate of best match wins. Returns the winner
    and whether it was recruited (the caller resets a recruit: age 1).
    """
    if match[winner] >= below:
        return winner, False
    idle = -1
    for i in range(match.shape[0]):
        if candidates[i] and now - last_fired[i] > idle_after and (idle < 0 or match[i] > match[idle]):
            idle = i
    if idle < 0:
        return winner, False
    return idle, True


@njit(cache=True)
def recruit_unfired(winner, top_down, response, ages, below):
    """A winner whose top-down match to the imposed motor is below ``below`` gives way to the unfired
    neuron (age 1) of best response; with none left, or ``below = 0``, the winner stays."""
    if top_down[winner] >= below:
        return winner
    fresh = -1
    for j in range(ages.shape[0]):
        if ages[j] == 1 and (fresh < 0 or response[j] > response[fresh]):
            fresh = j
    return winner if fresh < 0 else fresh


# ---------------------------------------------------------------- learning
@njit(cache=True)
def hebbian_update(area, x, rows, z, has_z, y, firing):
    """Eq. 4.11 / 5.7 for the firing neurons of one sample, then their ages and norms.

    ``w_b[i] <- (1 - Phi(n_i)) w_b[i] + Phi(n_i) y_i x[rows[i]]`` and, with
    ``has_z``, the same for ``w_t[i]`` with ``z``; then ``n_i <- n_i + 1``.
    ``x`` is (m, d): one shared row, a receptive field per neuron, or
    windows shared by several neurons.
    """
    W, T, ages, schedule = area.bottom_up, area.top_down, area.ages, area.schedule
    t1, t2, c, r = schedule[0], schedule[1], schedule[2], schedule[3]
    for i in range(W.shape[0]):
        if not firing[i]:
            continue
        phi = phi_scalar(float(ages[i]), t1, t2, c, r)
        gain = phi * y[i]
        W[i] = (1.0 - phi) * W[i] + gain * x[rows[i]]
        area.bottom_norms[i] = np.sqrt(np.dot(W[i], W[i]))
        if has_z:
            T[i] = (1.0 - phi) * T[i] + gain * z
            area.top_norms[i] = np.sqrt(np.dot(T[i], T[i]))
        ages[i] += 1


@njit(cache=True)
def learn_rows(area, X, rows, Z, has_z, Y, firing):
    """:func:`hebbian_update` for each sample of a batch in order (given responses, no competition)."""
    for t in range(X.shape[0]):
        hebbian_update(area, X[t], rows, Z[t], has_z, Y[t], firing[t])


@njit(cache=True)
def online_update(area, X, rows, Z, has_z, k, offsets, candidates, Y):
    """The developmental loop of Alg. 1, per sample: pre-response (Eq. 4.10), competition, Eq. 4.11.

    X is (S, m, d) with ``rows[i]`` the row neuron i reads; the responses go
    to Y (S, n), which must be zero on entry.
    """
    n = area.bottom_up.shape[0]
    W, T = area.bottom_up, area.top_down
    shared = X.shape[1] == 1
    pre = np.empty(n)
    firing = np.zeros(n, dtype=np.bool_)
    x_norms = np.empty(X.shape[1])
    dots = np.empty(n)
    top_dots = np.empty(n if has_z else 0)
    for t in range(X.shape[0]):
        x = X[t]
        row_norms(x, x_norms)
        z_norm = np.sqrt(np.dot(Z[t], Z[t])) if has_z else 0.0
        if shared:
            dots[:] = W @ x[0]  # one matrix-vector product (BLAS) for a shared input
        else:
            for i in range(n):
                dots[i] = np.dot(W[i], x[rows[i]]) if area.bottom_norms[i] > 0.0 else 0.0
        if has_z:
            top_dots[:] = T @ Z[t]
        pre_response(dots, area.bottom_norms, x_norms, rows, top_dots, area.top_norms, z_norm, area.alpha, pre)
        nonlinearity(pre, area.g_slope, area.g_centre)
        firing[:] = False
        compete_row(pre, k, offsets, area.grid, candidates[t], firing)
        for i in range(n):
            if firing[i]:
                Y[t, i] = pre[i]
        hebbian_update(area, x, rows, Z[t], has_z, Y[t], firing)


@njit(cache=True)
def scan_rows(X):
    """(all finite, which rows are all zero) in one pass, without input-sized temporaries."""
    zero = np.ones(X.shape[0], dtype=np.bool_)
    for t in range(X.shape[0]):
        for v in X[t]:
            if not np.isfinite(v):
                return False, zero
            if v != 0.0:
                zero[t] = False
    return True, zero


@njit(cache=True)
def pre_response_rows(bottom_dots, bottom_norms, x_norms, rows, top_dots, top_norms, z_norms, area_rule, out):
    """:func:`pre_response` and :func:`nonlinearity` for every sample of a batch of dot products.

    ``area_rule`` is (alpha, g_slope, g_centre); ``top_dots`` is (S, n) or
    (S, 0) without a top-down input.
    """
    alpha, slope, centre = area_rule[0], area_rule[1], area_rule[2]
    for t in range(out.shape[0]):
        pre_response(bottom_dots[t], bottom_norms, x_norms[t], rows, top_dots[t], top_norms, z_norms[t], alpha, out[t])
        nonlinearity(out[t], slope, centre)

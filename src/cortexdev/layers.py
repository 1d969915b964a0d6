"""The in-place neuron layer: the one learning mechanism every network here is wired from.

A layer is a grid of neurons (rows x cols x depth). Each neuron owns a
bottom-up weight vector, an optional top-down weight vector and an age, and
nothing else: there is no extracellular learner (§4.6). One time step is

1. pre-response, the cosine of weights and input, bottom-up and top-down mixed
   by ``alpha`` (Eq. 4.10; Eq. 5.2-5.3 are the two halves);
2. competition: the top-k pre-responses survive (lateral inhibition, Eq. 4.6,
   Eq. 5.4), together with their grid neighbours (lateral excitation, Alg. 1
   lines 10-12); firing neurons copy their pre-response, the rest are silent;
3. learning: each firing neuron moves its weights toward its response-weighted
   input with its own age-scheduled rate, ``w <- (1 - Phi(n)) w + Phi(n) y x``,
   then ``n <- n + 1`` (Eq. 4.11, Eq. 5.7). Silent neurons keep weights and age.

Inputs are either shared by all neurons, shape (n_samples, n_inputs), or local
to each neuron (a receptive field), shape (n_samples, n_neurons, n_inputs),
as in the Where-What Network's V2 where each neuron sees its own window.

Everything is vectorised over neurons; the only loop is over samples, because
each sample's competition depends on the weights the previous one left.
"""

from __future__ import annotations

import numbers

import numpy as np
from numba import njit
from sklearn.base import BaseEstimator

from cortexdev._checks import is_int
from cortexdev.io import register
from cortexdev.plasticity import AmnesicSchedule, phi_scalar

__all__ = ["InPlaceLayer", "neighbourhood_offsets"]

_INITS = ("normal", "uniform", "zeros")
_TIE_DECIMALS = 12


def neighbourhood_offsets(neighbourhood) -> np.ndarray:
    """Grid offsets (M, 3) of a box neighbourhood such as (3, 3) or (3, 3, 1).

    A 2-tuple leaves depth at 1 (the neighbours share the winner's depth).
    Every size must be a positive odd integer so the box is centred on the
    winner; ``None`` or ``(1, 1, 1)`` is the winner alone.
    """
    if neighbourhood is None:
        return np.zeros((1, 3), dtype=np.int64)
    sizes = tuple(neighbourhood)
    if len(sizes) == 2:
        sizes = sizes + (1,)
    if len(sizes) != 3 or any(
        not is_int(s) or s < 1 or s % 2 == 0 for s in sizes
    ):
        raise ValueError(
            f"neighbourhood must be None or 2 or 3 positive odd integers such as (3, 3) or (3, 3, 1), got {neighbourhood!r}"
        )
    axes = [np.arange(-(s // 2), s // 2 + 1) for s in sizes]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _cosine_rows(W: np.ndarray) -> np.ndarray:
    """Rows of W scaled to unit length; all-zero rows stay zero (cosine 0, never NaN)."""
    norms = np.linalg.norm(W, axis=-1, keepdims=True)
    return np.divide(W, norms, out=np.zeros_like(W), where=norms > 0)


@register
class InPlaceLayer(BaseEstimator):
    """A grid of in-place neurons with age-scheduled Hebbian learning (§4.6, §5.6-5.7).

    Parameters
    ----------
    grid : tuple of int (rows, cols, depth)
        Neuron grid; a 2-tuple means depth 1. Neuron ``i`` sits at
        ``np.unravel_index(i, grid)``.
    n_inputs : int
        Length of each neuron's bottom-up input.
    n_top : int, default 0
        Length of the top-down input; 0 means the layer has no top-down weights.
    alpha : float in [0, 1], default 0.0
        Weight of the top-down cosine in the pre-response (Eq. 4.10).
    k : int, default 1
        Number of winners of the lateral inhibition (top-k, Eq. 4.6).
    neighbourhood : tuple of odd int or None, default None
        Grid box around each winner that fires with it, e.g. (3, 3) or (3, 3, 1)
        (Alg. 1 line 11, §5.7.1); None is the winner alone.
    schedule : AmnesicSchedule or None
        Plasticity schedule of Phi(age); None means ``AmnesicSchedule()``
        (t1=20, t2=200, c=2, r=2000).
    init : {"normal", "uniform", "zeros"}, default "normal"
        Initial weights: standard normal, uniform in [0, 1), or zero. A zero
        neuron has cosine 0 with every input. The first update of a neuron
        (age 1, Phi = 1) replaces its initial weights.
    random_state : int, numpy Generator or None
        Seed of the layer's own generator (initial weights).

    Attributes
    ----------
    bottom_up_ : ndarray (n_neurons, n_inputs)
    top_down_ : ndarray (n_neurons, n_top) or None
    ages_ : ndarray of int64 (n_neurons,)
        Number of updates each neuron has received, plus one (ages start at 1).

    Examples
    --------
    >>> layer = InPlaceLayer(grid=(4, 4, 1), n_inputs=3, k=1, random_state=0)
    >>> x = np.array([[1.0, 0.0, 0.0]])
    >>> response = layer.update(x)
    >>> int((response != 0).sum()), int(layer.ages_.sum())
    (1, 17)
    """

    def __init__(
        self,
        grid=(1, 1, 1),
        n_inputs=1,
        n_top=0,
        alpha=0.0,
        k=1,
        neighbourhood=None,
        schedule=None,
        init="normal",
        random_state=None,
    ):
        self.grid = grid
        self.n_inputs = n_inputs
        self.n_top = n_top
        self.alpha = alpha
        self.k = k
        self.neighbourhood = neighbourhood
        self.schedule = schedule
        self.init = init
        self.random_state = random_state

    # ------------------------------------------------------------------ setup
    @property
    def grid_shape(self) -> tuple[int, int, int]:
        """The grid as (rows, cols, depth)."""
        grid = tuple(self.grid)
        if len(grid) == 2:
            grid = grid + (1,)
        return grid

    @property
    def n_neurons(self) -> int:
        return int(np.prod(self.grid_shape))

    def _check_params(self) -> None:
        grid = tuple(self.grid) if isinstance(self.grid, (tuple, list)) else None
        if grid is None or len(grid) not in (2, 3) or any(
            not is_int(g) or g < 1 for g in grid
        ):
            raise ValueError(f"grid must be 2 or 3 positive integers (rows, cols[, depth]), got {self.grid!r}")
        for name, low in (("n_inputs", 1), ("n_top", 0), ("k", 1)):
            value = getattr(self, name)
            if not is_int(value) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if self.k > self.n_neurons:
            raise ValueError(f"k={self.k} exceeds the number of neurons ({self.n_neurons})")
        if not isinstance(self.alpha, numbers.Real) or not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be a number in [0, 1], got {self.alpha!r}")
        if self.alpha > 0 and self.n_top == 0:
            raise ValueError(f"alpha={self.alpha} weights a top-down input, but n_top=0 (no top-down weights)")
        if self.init not in _INITS:
            raise ValueError(f"init must be one of {_INITS}, got {self.init!r}")
        if self.schedule is not None and not isinstance(self.schedule, AmnesicSchedule):
            raise TypeError(f"schedule must be an AmnesicSchedule or None, got {type(self.schedule).__name__}")
        neighbourhood_offsets(self.neighbourhood)

    def initialize(self) -> "InPlaceLayer":
        """(Re)create the weights and ages from ``random_state``; called on first use."""
        self._check_params()
        rng = np.random.default_rng(self.random_state)
        n = self.n_neurons

        def draw(d):
            if self.init == "normal":
                return rng.standard_normal((n, d))
            if self.init == "uniform":
                return rng.random((n, d))
            return np.zeros((n, d))

        self.bottom_up_ = draw(self.n_inputs)
        self.top_down_ = draw(self.n_top) if self.n_top else None
        self.ages_ = np.ones(n, dtype=np.int64)
        return self

    def _ensure_initialized(self) -> None:
        if not hasattr(self, "ages_"):
            self.initialize()

    # ------------------------------------------------------------ validation
    def _check_bottom_up(self, X) -> np.ndarray:
        X = np.asarray(X)
        if X.dtype == object or not (np.issubdtype(X.dtype, np.number) or X.dtype == bool):
            raise TypeError(f"bottom-up input must be numeric, got dtype {X.dtype}")
        X = X.astype(np.float64, copy=False)
        shared = (self.n_inputs,)
        local = (self.n_neurons, self.n_inputs)
        if X.ndim == 1:
            X = X[None, :]
        if X.shape[1:] not in (shared, local):
            raise ValueError(
                f"bottom-up input must have shape (n_samples, {self.n_inputs}) or "
                f"(n_samples, {self.n_neurons}, {self.n_inputs}), got {X.shape}"
            )
        if len(X) == 0:
            raise ValueError("bottom-up input is an empty batch (0 samples)")
        finite, zero = _scan_rows(X.reshape(len(X), -1))
        if not finite:
            raise ValueError("bottom-up input contains NaN or infinity")
        if np.any(zero):
            raise ValueError(
                f"bottom-up input sample(s) {np.flatnonzero(zero)[:5].tolist()} are all zero: "
                "the cosine pre-response is undefined for a zero vector"
            )
        return X

    def _check_top_down(self, Z, n_samples: int):
        if Z is None:
            return None
        if not self.n_top:
            raise ValueError("a top-down input was given, but the layer has no top-down weights (n_top=0)")
        Z = np.asarray(Z)
        if Z.dtype == object or not (np.issubdtype(Z.dtype, np.number) or Z.dtype == bool):
            raise TypeError(f"top-down input must be numeric, got dtype {Z.dtype}")
        Z = Z.astype(np.float64, copy=False)
        if Z.ndim == 1:
            Z = Z[None, :]
        if Z.shape != (n_samples, self.n_top):
            raise ValueError(f"top-down input must have shape ({n_samples}, {self.n_top}), got {Z.shape}")
        if not np.all(np.isfinite(Z)):
            raise ValueError("top-down input contains NaN or infinity")
        return Z

    def _check_response(self, response, n_samples: int) -> np.ndarray:
        response = np.asarray(response, dtype=np.float64)
        if response.shape != (n_samples, self.n_neurons):
            raise ValueError(f"response must have shape ({n_samples}, {self.n_neurons}), got {response.shape}")
        if not np.all(np.isfinite(response)):
            raise ValueError("response contains NaN or infinity")
        return response

    # -------------------------------------------------------------- response
    def bottom_up_response(self, X) -> np.ndarray:
        """Cosine of each neuron's bottom-up weights with its input (Eq. 5.2), (n_samples, n_neurons).

        Raises ValueError for an all-zero sample. With local inputs, a neuron
        whose own window is all zero gets cosine 0.
        """
        self._ensure_initialized()
        X = self._check_bottom_up(X)
        return self._bottom_up_cosine(X, _cosine_rows(self.bottom_up_))

    @staticmethod
    def _bottom_up_cosine(X: np.ndarray, W_unit: np.ndarray) -> np.ndarray:
        if X.ndim == 2:
            return _cosine_rows(X) @ W_unit.T
        # Local inputs: divide the dots by the window norms rather than
        # normalising a copy of the whole (samples, neurons, inputs) array.
        norms = np.sqrt(np.einsum("snd,snd->sn", X, X))
        dots = np.einsum("snd,nd->sn", X, W_unit)
        return np.divide(dots, norms, out=np.zeros_like(dots), where=norms > 0)

    def top_down_response(self, Z) -> np.ndarray:
        """Cosine of each neuron's top-down weights with the top-down input (Eq. 5.3).

        A silent (all-zero) top-down input contributes 0, the testing-phase
        case of Fig. 4.9(c) where no motor is imposed.
        """
        self._ensure_initialized()
        Z = np.asarray(Z)
        Z = self._check_top_down(Z, len(Z) if Z.ndim > 1 else 1)
        return _cosine_rows(Z) @ _cosine_rows(self.top_down_).T

    def pre_response(self, X, Z=None) -> np.ndarray:
        """(1 - alpha) bottom-up cosine + alpha top-down cosine (Eq. 4.10), (n_samples, n_neurons).

        ``Z=None`` is a silent top-down input: the top-down term is 0.
        """
        self._ensure_initialized()
        X = self._check_bottom_up(X)
        Z = self._check_top_down(Z, len(X))
        return self._pre_response(X, Z, _cosine_rows(self.bottom_up_), None if Z is None else _cosine_rows(self.top_down_))

    def _pre_response(self, X, Z, W_unit, T_unit) -> np.ndarray:
        pre = self._bottom_up_cosine(X, W_unit)
        if Z is None:
            return (1.0 - self.alpha) * pre
        return (1.0 - self.alpha) * pre + self.alpha * (_cosine_rows(Z) @ T_unit.T)

    def compete(self, pre, k=None, neighbourhood="layer", candidates=None) -> np.ndarray:
        """Lateral inhibition: top-k winners and their grid neighbours fire (Eq. 4.6, Alg. 1 l. 10-12).

        Parameters
        ----------
        pre : ndarray (n_samples, n_neurons)
            Pre-responses.
        k : int, optional
            Number of winners; defaults to the layer's ``k``. Exactly ``k``
            neurons win; pre-responses equal to 12 decimals are ties,
            broken toward the lower index.
        neighbourhood : tuple, None or "layer"
            Box of grid neighbours that fire with each winner; "layer" uses the
            layer's own ``neighbourhood``.
        candidates : bool ndarray (n_samples, n_neurons), optional
            Only these neurons may win (e.g. those inside a pulvinar window);
            each row needs at least ``k`` candidates.

        Returns
        -------
        response : ndarray (n_samples, n_neurons)
            Firing neurons copy their pre-response; all others are 0.
        """
        pre = np.atleast_2d(np.asarray(pre, dtype=np.float64))
        return np.where(self.firing(pre, k, neighbourhood, candidates), pre, 0.0)

    def firing(self, pre, k=None, neighbourhood="layer", candidates=None) -> np.ndarray:
        """The boolean firing mask of :meth:`compete` (winners and their neighbours)."""
        pre = np.atleast_2d(np.asarray(pre, dtype=np.float64))
        if pre.ndim != 2 or pre.shape[1] != self.n_neurons:
            raise ValueError(f"pre-response must have shape (n_samples, {self.n_neurons}), got {pre.shape}")
        if np.any(np.isnan(pre)):
            raise ValueError("pre-response contains NaN")
        k, offsets, candidates = self._competition_args(len(pre), k, neighbourhood, candidates)
        firing = np.zeros(pre.shape, dtype=bool)
        _firing_kernel(pre, k, offsets, np.asarray(self.grid_shape, dtype=np.int64), candidates, firing)
        return firing

    def _competition_args(self, n_samples, k, neighbourhood, candidates):
        """Validated (k, grid offsets, candidates) for the competition kernels."""
        n = self.n_neurons
        k = self.k if k is None else k
        if not is_int(k) or not 1 <= k <= n:
            raise ValueError(f"k must be an integer in [1, {n}], got {k!r}")
        offsets = neighbourhood_offsets(self.neighbourhood if neighbourhood == "layer" else neighbourhood)
        if candidates is None:
            candidates = np.ones((n_samples, n), dtype=bool)
        else:
            candidates = np.atleast_2d(np.asarray(candidates, dtype=bool))
            if candidates.shape != (n_samples, n):
                raise ValueError(f"candidates must have shape ({n_samples}, {n}), got {candidates.shape}")
            if np.any(candidates.sum(axis=1) < k):
                raise ValueError(f"every sample needs at least k={k} candidate neurons")
        return int(k), offsets, candidates

    def _schedule_array(self) -> np.ndarray:
        s = self.schedule or AmnesicSchedule()
        return np.array([s.t1, s.t2, s.c, s.r], dtype=np.float64)

    def _kernel_inputs(self, X, Z):
        """Inputs as the kernels take them.

        X becomes (S, m, d) with ``rows[i]`` the row neuron i reads (m = 1
        for a shared input); Z and the top-down weights are 2-D, maybe empty.
        """
        if X.ndim == 2:
            X3, rows = X[:, None, :], np.zeros(self.n_neurons, dtype=np.int64)
        else:
            X3, rows = X, np.arange(self.n_neurons, dtype=np.int64)
        Z2 = np.zeros((len(X), 0)) if Z is None else Z
        T = self.top_down_ if self.top_down_ is not None else np.zeros((self.n_neurons, 0))
        return np.ascontiguousarray(X3), rows, np.ascontiguousarray(Z2), T

    # -------------------------------------------------------------- learning
    def learn(self, X, Z=None, response=None, firing=None) -> "InPlaceLayer":
        """Hebbian update of the firing neurons, sample by sample (Eq. 4.11, Eq. 5.7).

        For each sample in order and each firing neuron j (age n_j):
        ``w_b[j] <- (1 - Phi(n_j)) w_b[j] + Phi(n_j) y_j x``; likewise
        ``w_t[j]`` with ``z`` when a top-down input is given (with ``Z=None``
        the top-down weights are left as they are); then ``n_j <- n_j + 1``.
        Silent neurons keep their weights and ages.

        Parameters
        ----------
        X : (n_samples, n_inputs) or (n_samples, n_neurons, n_inputs)
        Z : (n_samples, n_top) or None
        response : (n_samples, n_neurons)
            The responses y, e.g. from :meth:`compete`.
        firing : bool (n_samples, n_neurons), optional
            Which neurons update; defaults to ``response != 0``. Pass it when a
            firing neuron may have a zero response.
        """
        self._ensure_initialized()
        X = self._check_bottom_up(X)
        Z = self._check_top_down(Z, len(X))
        if response is None:
            raise ValueError("learn needs the responses y of Eq. 4.11 (e.g. from compete)")
        response = self._check_response(response, len(X))
        firing = response != 0 if firing is None else np.atleast_2d(np.asarray(firing, dtype=bool))
        if firing.shape != response.shape:
            raise ValueError(f"firing must have shape {response.shape}, got {firing.shape}")
        X3, rows, Z2, T = self._kernel_inputs(X, Z)
        _learn_kernel(X3, rows, Z2, Z is not None, self.bottom_up_, T, self.ages_, response, firing, self._schedule_array())
        return self

    def update(self, X, Z=None, *, k=None, neighbourhood="layer", candidates=None) -> np.ndarray:
        """Online learning: for each sample, respond with the current weights, then learn.

        Equivalent to ``pre_response -> compete -> learn`` one sample at a time
        (the developmental loop of Alg. 1), and returns the responses.
        Arguments are those of :meth:`pre_response` and :meth:`compete`.
        """
        self._ensure_initialized()
        X = self._check_bottom_up(X)
        Z = self._check_top_down(Z, len(X))
        k, offsets, candidates = self._competition_args(len(X), k, neighbourhood, candidates)
        X3, rows, Z2, T = self._kernel_inputs(X, Z)
        responses = np.zeros((len(X), self.n_neurons))
        _online_kernel(
            X3, rows, Z2, Z is not None, self.bottom_up_, T, self.ages_, float(self.alpha), k, offsets,
            np.asarray(self.grid_shape, dtype=np.int64), candidates, self._schedule_array(), responses,
        )
        return responses

    def respond(self, X, Z=None, *, k=None, neighbourhood="layer", candidates=None) -> np.ndarray:
        """Responses without learning: ``compete(pre_response(X, Z))``, batched."""
        return self.compete(self.pre_response(X, Z), k=k, neighbourhood=neighbourhood, candidates=candidates)


# ------------------------------------------------------------------ kernels
# One sample at a time, compiled: each sample's competition depends on the
# weights the previous sample left, so the loop over samples cannot be
# batched, and in NumPy its per-sample overhead dominates. Neuron grids are
# C-ordered: neuron (r, c, d) is index (r * cols + c) * depth + d.


@njit(cache=True)
def _scan_rows(X):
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
    key = np.round(top, _TIE_DECIMALS)
    low = top - 10.0 ** (-_TIE_DECIMALS)
    for i in range(best):
        if candidates[i] and values[i] >= low and np.round(values[i], _TIE_DECIMALS) == key:
            return i
    return best


@njit(cache=True)
def spread_row(winner, offsets, grid, firing):
    """Mark ``winner`` and its in-grid neighbours (``offsets``) in ``firing`` (bool, in place)."""
    rows, cols, depth = grid[0], grid[1], grid[2]
    r, c, d = winner // (cols * depth), (winner // depth) % cols, winner % depth
    for m in range(offsets.shape[0]):
        rr, cc, dd = r + offsets[m, 0], c + offsets[m, 1], d + offsets[m, 2]
        if 0 <= rr < rows and 0 <= cc < cols and 0 <= dd < depth:
            firing[(rr * cols + cc) * depth + dd] = True


@njit(cache=True)
def _compete_row(pre, k, offsets, grid, candidates, firing):
    """Top-k of ``pre`` among ``candidates`` plus their grid neighbours -> ``firing`` (bool, in place)."""
    open_ = candidates.copy()
    for _ in range(k):
        best = first_max(pre, open_)
        open_[best] = False
        spread_row(best, offsets, grid, firing)


@njit(cache=True)
def _firing_kernel(pre, k, offsets, grid, candidates, firing):
    for t in range(pre.shape[0]):
        _compete_row(pre[t], k, offsets, grid, candidates[t], firing[t])


@njit(cache=True)
def _learn_row(x, rows, z, has_z, W, T, ages, y, firing, schedule):
    """Eq. 4.11 / 5.7 for the firing neurons of one sample.

    Neuron i's bottom-up input is ``x[rows[i]]`` (x is (m, d)): one shared row,
    or one receptive field per neuron, or windows shared by several neurons.
    """
    t1, t2, c, r = schedule[0], schedule[1], schedule[2], schedule[3]
    for i in range(W.shape[0]):
        if not firing[i]:
            continue
        phi = phi_scalar(float(ages[i]), t1, t2, c, r)
        gain = phi * y[i]
        W[i] = (1.0 - phi) * W[i] + gain * x[rows[i]]
        if has_z:
            T[i] = (1.0 - phi) * T[i] + gain * z
        ages[i] += 1


@njit(cache=True)
def _learn_kernel(X, rows, Z, has_z, W, T, ages, Y, firing, schedule):
    for t in range(X.shape[0]):
        _learn_row(X[t], rows, Z[t], has_z, W, T, ages, Y[t], firing[t], schedule)


@njit(cache=True)
def _row_norms(W, out):
    for i in range(W.shape[0]):
        out[i] = np.sqrt(np.dot(W[i], W[i]))


@njit(cache=True)
def _online_kernel(X, rows, Z, has_z, W, T, ages, alpha, k, offsets, grid, candidates, schedule, Y):
    """The developmental loop: per sample, Eq. 4.10 pre-response -> competition -> Eq. 4.11."""
    n = W.shape[0]
    shared = X.shape[1] == 1
    pre = np.empty(n)
    firing = np.zeros(n, dtype=np.bool_)
    w_norm = np.empty(n)
    t_norm = np.empty(n)
    x_norm = np.empty(X.shape[1])
    dots = np.empty(n)
    top_dots = np.empty(n)
    _row_norms(W, w_norm)
    _row_norms(T, t_norm)
    for t in range(X.shape[0]):
        x = X[t]
        _row_norms(x, x_norm)
        z_norm = np.sqrt(np.dot(Z[t], Z[t])) if has_z else 0.0
        if shared:
            dots[:] = W @ x[0]  # one matrix-vector product (BLAS) for a shared input
        if has_z:
            top_dots[:] = T @ Z[t]
        for i in range(n):
            nx = x_norm[rows[i]]
            if w_norm[i] == 0.0 or nx == 0.0:
                pre[i] = 0.0
            elif shared:
                pre[i] = (1.0 - alpha) * dots[i] / (w_norm[i] * nx)
            else:
                pre[i] = (1.0 - alpha) * np.dot(W[i], x[rows[i]]) / (w_norm[i] * nx)
            if has_z and t_norm[i] > 0.0 and z_norm > 0.0:
                pre[i] += alpha * top_dots[i] / (t_norm[i] * z_norm)
        firing[:] = False
        _compete_row(pre, k, offsets, grid, candidates[t], firing)
        for i in range(n):
            if firing[i]:
                Y[t, i] = pre[i]
        _learn_row(x, rows, Z[t], has_z, W, T, ages, Y[t], firing, schedule)
        for i in range(n):
            if firing[i]:
                w_norm[i] = np.sqrt(np.dot(W[i], W[i]))
                if has_z:
                    t_norm[i] = np.sqrt(np.dot(T[i], T[i]))

"""The in-place neuron layer: the state and batched API on the compiled kernels of :mod:`cortexdev.layers.kernels`.

A layer is a grid of neurons (rows x cols x depth). Each neuron owns a
bottom-up weight vector, an optional top-down weight vector and an age, and
nothing else: there is no extracellular learner (§4.6). One time step is

1. pre-response, the cosine of weights and input, bottom-up and top-down mixed
   by ``alpha``, through the sigmoid g (Eq. 4.10; Eq. 5.2-5.3 are the halves);
2. competition: the top-k pre-responses survive (lateral inhibition, Eq. 4.6,
   Eq. 5.4), together with their grid neighbours (lateral excitation, Alg. 1
   lines 10-12); firing neurons copy their pre-response, the rest are silent;
3. learning: each firing neuron moves its weights toward its response-weighted
   input with its own age-scheduled rate, ``w <- (1 - Phi(n)) w + Phi(n) y x``,
   then ``n <- n + 1`` (Eq. 4.11, Eq. 5.7). Silent neurons keep weights and age.

Inputs are either shared by all neurons, shape (n_samples, n_inputs), or local
to each neuron (a receptive field), shape (n_samples, n_neurons, n_inputs),
as in the Where-What Network's V2 where each neuron sees its own window.
Inputs, top-down inputs and responses must be finite with every |value| <=
1e75 (``cortexdev._checks.MAX_MAGNITUDE``); a rejected call changes nothing
and, on a new layer, creates no weights.
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator

from cortexdev._checks import (
    MAX_COUNT, check_array, check_finite_scale, check_numeric, check_schedule, check_unit_interval, has_state,
    is_int,
)
from cortexdev.io import register
from cortexdev.layers import kernels
from cortexdev.plasticity import AmnesicSchedule

__all__ = ["InPlaceLayer", "neighbourhood_offsets", "gaussian_template"]

_INITS = ("normal", "uniform", "zeros", "gaussian")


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
    init : {"normal", "uniform", "zeros", "gaussian"}, default "normal"
        Initial weights: standard normal, uniform in [0, 1), zero, or
        "gaussian", §5.7.1's pattern-free template: every neuron's bottom-up
        weights are one 2-D Gaussian over its square receptive field (side
        ``sqrt(n_inputs)``, sigma = side / 4, peak 1) plus uniform noise of
        1 % of the peak, so that ties break at random; its top-down weights
        are uniform in [0, 1). A zero neuron has cosine 0 with every input.
        The first update of a neuron (age 1, Phi = 1) replaces its initial
        weights.
    g_slope : float >= 0, default 0.0
        Slope of the sigmoid g of Eq. 4.10, ``g(u) = 1 / (1 + exp(-g_slope
        (u - g_centre)))``, applied to the mixed pre-response; 0 is the
        identity (the default). Every neuron shares g: the dissertation calls
        g_i neuron-specific but gives no rule that makes them differ.
    g_centre : float, default 0.5
        The pre-response at which g is 1/2.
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

    __module__ = "cortexdev.layers"  # its public home, and the class name saved files carry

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
        g_slope=0.0,
        g_centre=0.5,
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
        self.g_slope = g_slope
        self.g_centre = g_centre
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
        check_unit_interval("alpha", self.alpha)
        if self.alpha > 0 and self.n_top == 0:
            raise ValueError(f"alpha={self.alpha} weights a top-down input, but n_top=0 (no top-down weights)")
        if self.init not in _INITS:
            raise ValueError(f"init must be one of {_INITS}, got {self.init!r}")
        if self.init == "gaussian" and round(np.sqrt(self.n_inputs)) ** 2 != self.n_inputs:
            raise ValueError(f"init='gaussian' needs a square receptive field, but n_inputs={self.n_inputs} is not a square")
        if isinstance(self.g_slope, bool) or not isinstance(self.g_slope, (int, float)) or not 0.0 <= self.g_slope < np.inf:
            raise ValueError(f"g_slope must be a finite number >= 0, got {self.g_slope!r}")
        if isinstance(self.g_centre, bool) or not isinstance(self.g_centre, (int, float)) or not np.isfinite(self.g_centre):
            raise ValueError(f"g_centre must be a finite number, got {self.g_centre!r}")
        check_schedule(self.schedule)
        neighbourhood_offsets(self.neighbourhood)

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the weights and ages fit them (:func:`cortexdev.io.load`).

        Checks: the parameters (:meth:`_check_params`), each neighbourhood
        size at most twice its grid axis plus one (a wider box reaches no
        further, and a forged one would only ask for memory), at most
        MAX_COUNT neurons (a larger grid would wrap around in int64); once initialised,
        ``bottom_up_`` float64 (n_neurons, n_inputs), ``top_down_`` float64
        (n_neurons, n_top) or None when n_top is 0, both finite, and ``ages_``
        int64 (n_neurons,) in [1, MAX_COUNT].
        """
        grid = tuple(self.grid) if isinstance(self.grid, (tuple, list)) else ()
        hood = tuple(self.neighbourhood) if isinstance(self.neighbourhood, (tuple, list)) else ()
        for size, side in zip(hood, grid[:3] + (1,)):
            if is_int(size) and is_int(side) and size > 2 * side + 1:
                raise ValueError(f"neighbourhood {self.neighbourhood!r} is more than twice as wide as the grid {self.grid!r}")
        self._check_params()
        n = 1
        for side in self.grid_shape:
            n *= int(side)  # in Python ints: n_neurons (numpy) would wrap around past int64
        if n > MAX_COUNT:
            raise ValueError(f"grid {self.grid!r} holds {n} neurons, more than {MAX_COUNT}")
        if not has_state(self, ("bottom_up_", "top_down_", "ages_"), "the layer"):
            return
        n = self.n_neurons
        check_array("bottom_up_", self.bottom_up_, np.float64, (n, self.n_inputs))
        if self.n_top:
            check_array("top_down_", self.top_down_, np.float64, (n, self.n_top))
        elif self.top_down_ is not None:
            raise ValueError(f"top_down_ must be None (n_top=0), got {type(self.top_down_).__name__}")
        check_array("ages_", self.ages_, np.int64, (n,), low=1, high=MAX_COUNT)

    def initialize(self) -> "InPlaceLayer":
        """(Re)create the weights and ages from ``random_state``; called on first use."""
        self._check_params()
        rng = np.random.default_rng(self.random_state)
        n = self.n_neurons

        def draw(d, init):
            if init == "normal":
                return rng.standard_normal((n, d))
            if init == "uniform":
                return rng.random((n, d))
            if init == "gaussian":
                return gaussian_template(d) + 0.01 * rng.random((n, d))
            return np.zeros((n, d))

        self.bottom_up_ = draw(self.n_inputs, self.init)
        self.top_down_ = draw(self.n_top, "uniform" if self.init == "gaussian" else self.init) if self.n_top else None
        self.ages_ = np.ones(n, dtype=np.int64)
        return self

    def _ensure_initialized(self) -> None:
        """Initialise on first use; after that, the arrays must still fit the parameters.

        ``set_params`` can change ``grid``, ``n_inputs`` or ``n_top`` after the
        weights exist; the compiled kernels index by both, so such a layer is
        refused here (ValueError) instead of being read out of bounds.
        """
        if not hasattr(self, "ages_"):
            self.initialize()
            return
        n, top = self.n_neurons, self.n_top
        shapes = (np.shape(self.bottom_up_), np.shape(self.ages_), None if self.top_down_ is None else np.shape(self.top_down_))
        wanted = ((n, self.n_inputs), (n,), None if top == 0 else (n, top))
        if shapes != wanted:
            raise ValueError(
                f"the layer's arrays (bottom_up_, ages_, top_down_) are {shapes}, but grid={self.grid_shape}, "
                f"n_inputs={self.n_inputs} and n_top={top} ask for {wanted}: a size parameter changed after the "
                "weights were made; call initialize() (or the network's fit) to start again"
            )

    # ------------------------------------------------------------ validation
    def _check_bottom_up(self, X) -> np.ndarray:
        X = check_numeric("bottom-up input", X).astype(np.float64, copy=False)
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
        finite, zero = kernels.scan_rows(X.reshape(len(X), -1))
        if not finite:
            raise ValueError("bottom-up input contains NaN or infinity")
        check_finite_scale("bottom-up input", X)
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
        Z = check_numeric("top-down input", Z).astype(np.float64, copy=False)
        if Z.ndim == 1:
            Z = Z[None, :]
        if Z.shape != (n_samples, self.n_top):
            raise ValueError(f"top-down input must have shape ({n_samples}, {self.n_top}), got {Z.shape}")
        return check_finite_scale("top-down input", Z)

    def _check_response(self, response, n_samples: int) -> np.ndarray:
        response = np.asarray(response, dtype=np.float64)
        if response.shape != (n_samples, self.n_neurons):
            raise ValueError(f"response must have shape ({n_samples}, {self.n_neurons}), got {response.shape}")
        return check_finite_scale("response", response)

    def _inputs(self, X, Z):
        """The parameters, then X and Z, checked; every public call checks all it is given before
        :meth:`_ensure_initialized` makes the weights, so a rejected call creates nothing."""
        self._check_params()
        X = self._check_bottom_up(X)
        return X, self._check_top_down(Z, len(X))

    # -------------------------------------------------------------- response
    def area(self) -> kernels.Area:
        """The layer as the kernels take it: views of its arrays, fresh norms, its rule's constants."""
        self._ensure_initialized()
        T = self.top_down_ if self.top_down_ is not None else np.zeros((self.n_neurons, 0))
        bottom_norms, top_norms = np.empty(self.n_neurons), np.empty(self.n_neurons)
        kernels.row_norms(self.bottom_up_, bottom_norms)
        kernels.row_norms(T, top_norms)
        s = self.schedule or AmnesicSchedule()
        return kernels.Area(
            self.bottom_up_, T, self.ages_, bottom_norms, top_norms, np.asarray(self.grid_shape, dtype=np.int64),
            float(self.alpha), np.array([s.t1, s.t2, s.c, s.r], dtype=np.float64), float(self.g_slope), float(self.g_centre),
        )

    def _responses(self, X, Z, rule) -> np.ndarray:
        """Eq. 4.10 for checked inputs, batched: the dot products by BLAS, the rest by the kernels.

        ``rule`` is (alpha, g_slope, g_centre); ``Z=None`` is a silent top-down
        input, ``X=None`` a silent bottom-up one (for the top-down cosine alone).
        """
        area = self.area()
        if X is None:
            dots, x_norms = np.zeros((len(Z), self.n_neurons)), np.zeros((len(Z), 1))
            rows = np.zeros(self.n_neurons, dtype=np.int64)
        elif X.ndim == 2:
            dots = X @ self.bottom_up_.T
            x_norms = np.linalg.norm(X, axis=1)[:, None]
            rows = np.zeros(self.n_neurons, dtype=np.int64)
        else:
            dots = np.einsum("snd,nd->sn", X, self.bottom_up_)
            x_norms = np.sqrt(np.einsum("snd,snd->sn", X, X))
            rows = np.arange(self.n_neurons, dtype=np.int64)
        if Z is None:
            top_dots, z_norms = np.zeros((len(dots), 0)), np.zeros(len(dots))
        else:
            top_dots, z_norms = Z @ area.top_down.T, np.linalg.norm(Z, axis=1)
        out = np.empty((len(dots), self.n_neurons))
        kernels.pre_response_rows(
            dots, area.bottom_norms, x_norms, rows, top_dots, area.top_norms, z_norms, np.asarray(rule, dtype=np.float64), out,
        )
        return out

    def bottom_up_response(self, X) -> np.ndarray:
        """Cosine of each neuron's bottom-up weights with its input (Eq. 5.2), (n_samples, n_neurons).

        Raises ValueError for an all-zero sample. With local inputs, a neuron
        whose own window is all zero gets cosine 0.
        """
        X, _ = self._inputs(X, None)
        self._ensure_initialized()
        return self._responses(X, None, (0.0, 0.0, 0.0))

    def top_down_response(self, Z) -> np.ndarray:
        """Cosine of each neuron's top-down weights with the top-down input (Eq. 5.3).

        A silent (all-zero) top-down input contributes 0, the testing-phase
        case of Fig. 4.9(c) where no motor is imposed.
        """
        self._check_params()
        Z = np.asarray(Z)
        Z = self._check_top_down(Z, len(Z) if Z.ndim > 1 else 1)
        self._ensure_initialized()
        return self._responses(None, Z, (1.0, 0.0, 0.0))

    def pre_response(self, X, Z=None) -> np.ndarray:
        """g((1 - alpha) bottom-up cosine + alpha top-down cosine) (Eq. 4.10), (n_samples, n_neurons).

        ``Z=None`` is a silent top-down input: the top-down term is 0.
        """
        X, Z = self._inputs(X, Z)
        self._ensure_initialized()
        return self._responses(X, Z, (self.alpha, self.g_slope, self.g_centre))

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
        kernels.firing_rows(pre, k, offsets, np.asarray(self.grid_shape, dtype=np.int64), candidates, firing)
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
        return np.ascontiguousarray(X3), rows, np.ascontiguousarray(Z2)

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
        X, Z = self._inputs(X, Z)
        if response is None:
            raise ValueError("learn needs the responses y of Eq. 4.11 (e.g. from compete)")
        response = self._check_response(response, len(X))
        firing = response != 0 if firing is None else np.atleast_2d(np.asarray(firing, dtype=bool))
        if firing.shape != response.shape:
            raise ValueError(f"firing must have shape {response.shape}, got {firing.shape}")
        self._ensure_initialized()
        X3, rows, Z2 = self._kernel_inputs(X, Z)
        kernels.learn_rows(self.area(), X3, rows, Z2, Z is not None, response, firing)
        return self

    def update(self, X, Z=None, *, k=None, neighbourhood="layer", candidates=None) -> np.ndarray:
        """Online learning: for each sample, respond with the current weights, then learn.

        Equivalent to ``pre_response -> compete -> learn`` one sample at a time
        (the developmental loop of Alg. 1), and returns the responses.
        Arguments are those of :meth:`pre_response` and :meth:`compete`.
        """
        X, Z = self._inputs(X, Z)
        k, offsets, candidates = self._competition_args(len(X), k, neighbourhood, candidates)
        self._ensure_initialized()
        X3, rows, Z2 = self._kernel_inputs(X, Z)
        responses = np.zeros((len(X), self.n_neurons))
        kernels.online_update(self.area(), X3, rows, Z2, Z is not None, k, offsets, candidates, responses)
        return responses

    def respond(self, X, Z=None, *, k=None, neighbourhood="layer", candidates=None) -> np.ndarray:
        """Responses without learning: ``compete(pre_response(X, Z))``, batched."""
        X, Z = self._inputs(X, Z)
        self._competition_args(len(X), k, neighbourhood, candidates)
        self._ensure_initialized()
        pre = self._responses(X, Z, (self.alpha, self.g_slope, self.g_centre))
        return self.compete(pre, k=k, neighbourhood=neighbourhood, candidates=candidates)


def gaussian_template(n_inputs: int) -> np.ndarray:
    """A 2-D Gaussian over a square receptive field of ``n_inputs`` pixels (sigma = side / 4, peak 1), flattened."""
    side = int(round(np.sqrt(n_inputs)))
    axis = np.arange(side) - (side - 1) / 2.0
    sigma = side / 4.0
    bump = np.exp(-(axis[:, None] ** 2 + axis[None, :] ** 2) / (2.0 * sigma**2))
    return bump.ravel()

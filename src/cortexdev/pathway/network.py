"""The three-layer in-place sensorimotor pathway (§4.3, §4.6, Alg. 1).

=======  =====================================================  ==============
layer    what it is                                             here
=======  =====================================================  ==============
1        sparse code of the 56×56 window (Eq. 4.5-4.6)          SparseCoder
2        15×15 in-place neurons, bottom-up from layer 1 and     InPlaceLayer,
         top-down from the motor (alpha = 0.3), top-1 winner     k = 1, (3, 3)
         plus its 3×3 grid neighbours fire and learn
3        motor: one neuron per class, bottom-up from layer 2    InPlaceLayer
=======  =====================================================  ==============

Training one sample (Alg. 1): the teacher imposes the motor vector m (one-hot
class), layer 2 computes its pre-response (Eq. 4.10)

    y^ = (1 - alpha) cos(w_b, x) + alpha cos(w_t, m),

the winner and its 3×3 neighbours fire with their pre-responses, and they and
the imposed motor neuron move their weights toward their response-weighted
input with their own amnesic rate (Eq. 4.11). Testing: no motor is imposed,
so the top-down term is silent (Fig. 4.9(c)); layer 2 responds from the
bottom-up input alone and the motor neuron whose bottom-up weights are most
similar (cosine) to layer 2's response names the class.

Initialisation (§4.7.1): the first 225 samples become the 225 layer-2 neurons
(bottom-up weights the sample, top-down weights its motor vector, age one
update). Until all neurons are set, only the set ones compete.

Open-ended development: a class never seen before adds a motor neuron and a
top-down input line to every layer-2 neuron (zero weights, so it starts
neutral), at any ``partial_fit``.

Alg. 1 ties each layer-2 top-down weight to the matching layer-3 bottom-up
weight (``w_t[i, j] = w_b^(3)[j, i]``), and so does the default
``tied_weights=True``: once layer 2 is set up (below), at every sample its
top-down pre-response reads the motor's bottom-up weights, transposed, and
the motor learns sample by sample, in one compiled kernel. With
``tied_weights=False`` each layer keeps its own weights, both amnesic
averages of the same co-occurrence of layer-2 firing and motor, as
:class:`InPlaceLayer` learns them.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, column_or_1d, validate_data

from cortexdev._checks import (
    MAX_COUNT, check_finite_scale, check_int, check_label_kind, check_learner, check_schedule, check_unit_interval, is_int,
    unchanged_on_error,
)
from cortexdev.io import register
from cortexdev.layers import InPlaceLayer, growth, kernels, neighbourhood_offsets
from cortexdev.pathway.pooled import PooledCoder
from cortexdev.pathway.sparse import SparseCoder

__all__ = ["SensorimotorPathway", "LITERAL"]

LITERAL = {
    "grid": (15, 15), "neighbourhood": (3, 3), "sparse_coding": True, "pooled": False, "recruit": "first", "readout_k": 1,
    "centre": False,
}
"""The dissertation's pathway (§4.6-4.7, Alg. 1): ``SensorimotorPathway(**LITERAL)``; the chapter-4 job runs it."""

CENTRE_FEATURES = 64
"""``centre="auto"`` centres samples with at least this many features (an 8×8 window)."""

POOLED_SIDE = 10
"""``pooled="auto"`` codes square images of at least this side: the smallest whose 5×5 filters' response map
(6×6) fills the 6×6 pooling grid. On 8×8 digits pooling and pixels tie (99.07 %, docs/design-notes.md)."""

_LEARNED = ("classes_", "layer2_", "layer3_", "n_initialised_", "n_samples_seen_", "n_features_in_", "feature_names_in_")


@register
class SensorimotorPathway(ClassifierMixin, BaseEstimator):
    """In-place sensorimotor pathway classifier: sparse coding, 15×15 layer 2, motor layer 3.

    Parameters
    ----------
    grid : (rows, cols), default (40, 50)
        Layer-2 neuron grid: at most rows × cols neurons (the dissertation: 15 × 15).
    alpha : float in [0, 1], default 0.3
        Weight of the top-down (motor) cosine in layer 2's pre-response (Eq. 4.10).
    k : int, default 1
        Layer-2 winners per sample (Alg. 1 line 10).
    neighbourhood : tuple of odd int or None, default None
        Grid box around each winner that fires and learns with it (Alg. 1
        line 11; the dissertation: (3, 3)). With a grid that is not
        topographically ordered the neighbours are unrelated prototypes, and
        their updates blur them: at 2 000 neurons, (3, 3) costs 4.6 points on
        10 000 Fashion-MNIST samples (docs/design-notes.md).
    sparse_coding : bool, default False
        Layer 1 on: code each window with ``coder`` (the dissertation's
        pathway). Off: layer 2 sees ``pooled``'s code, or the features
        (pixels) themselves, and any number of features is accepted.
    pooled : bool or "auto", default "auto"
        Layer 1 at the input's own scale (:class:`cortexdev.pathway.pooled.PooledCoder`):
        32 filters of 5×5 developed from natural photographs as §4.5.1's
        bank is, their rectified responses summed over a 6×6 grid of cells
        (1 152 features). True needs square images (flattened) and
        ``sparse_coding=False``; "auto" pools square images of side at least
        ``POOLED_SIDE`` (10) and leaves other samples as they are; False is
        the dissertation's layer 2 on the features. On validation splits of
        training data it adds 1.8 points on the MNIST subset, 3.0 on
        Fashion-MNIST and 4.8-6.2 on scene windows (docs/design-notes.md).
    top_down : bool, default True
        Layer 2 gets top-down input from the motor; off means alpha = 0 and no
        top-down weights.
    tied_weights : bool, default True
        Alg. 1's weight sharing: layer 2's top-down weights are the transpose
        of layer 3's bottom-up weights, kept so after every sample. Off: each
        layer learns its own (Eq. 4.11 for both).
    coder : SparseCoder or None
        Layer 1; None means ``SparseCoder()`` with the default filter bank.
    schedule : AmnesicSchedule or None
        Plasticity of both layers; None means t1=20, t2=200, c=2, r=2000 (Alg. 1 line 16).
    recruit : {"fair", "first"}, default "fair"
        How layer-2 neurons come into use. "first" is §4.7.1: the first
        rows × cols samples become the neurons. "fair" is
        :mod:`cortexdev.layers.growth`'s recruitment: a sample gets a new
        neuron where the bottom-up winner is of another class, or where its
        class holds less than its share of the neurons; a full layer merges
        its youngest neuron of the largest class into that class's nearest
        one to make room. Needs ``top_down`` and ``tied_weights``.
    readout_k : int, default 5
        Layer-2 neurons that fire at test time. 1 is the dissertation's test
        (the winner and its grid neighbours, motor cosine read-out); more is
        the population read-out of :mod:`cortexdev.layers.growth`: the best
        ``readout_k`` matches fire with ``exp(sharpness (c - c_max))`` and
        vote with their class (all of them, in a layer with fewer neurons).
    sharpness : float >= 0, default 70.0
        Slope of the population read-out's weights, per unit of pre-response
        (at test time the pre-response is (1 - alpha) times the cosine).
    centre : bool or "auto", default "auto"
        On features that are not coded (neither sparse nor pooled), subtract each sample's mean feature before
        layer 2 (the DC removal that the sparse coder does per receptive
        field), so that layer 2 compares the window's pattern, not its
        brightness; the dissertation's layer 2 sees the window as it is.
        "auto" centres samples of at least ``CENTRE_FEATURES`` (64, an 8×8
        window) features: a sample's mean is a window's brightness, but
        over a few unrelated features it is no such thing (two features
        centred are one).

    Attributes
    ----------
    classes_ : ndarray (n_classes,)
        Sorted class labels; motor neuron ``i`` stands for ``classes_[i]``.
    layer2_ : InPlaceLayer
        grid × 1 neurons, n_inputs = code length, n_top = n_classes.
    layer3_ : InPlaceLayer
        1 × n_classes × 1 motor neurons, n_inputs = layer-2 size.
    n_initialised_ : int
        Layer-2 neurons set from a sample so far (at most rows × cols).
    n_samples_seen_ : int
    n_features_in_ : int

    Notes
    -----
    With ``sparse_coding=False`` the pathway passes scikit-learn's
    ``check_estimator``. An all-zero input (a blank window, or a uniform one
    after centring or sparse coding) has no direction: it teaches nothing
    (it is counted in ``n_samples_seen_``) and at test time layer 2 stays
    silent and every class gets probability 1 / n_classes. With sparse
    coding on, windows are square; a default coder is built for their side.

    X must be finite with every |value| <= 1e75 (``cortexdev._checks.MAX_MAGNITUDE``),
    and a later ``partial_fit`` must bring labels of the kind (strings or
    numbers) of ``classes_``; a rejected call changes nothing.

    Examples
    --------
    >>> from sklearn.datasets import make_blobs
    >>> X, y = make_blobs(300, centers=[[5, 0], [0, 5]], random_state=0)
    >>> model = SensorimotorPathway(grid=(5, 5), sparse_coding=False).fit(X, y)
    >>> round(model.score(X, y), 2)
    1.0
    """

    def __init__(
        self,
        grid=(40, 50),
        alpha=0.3,
        k=1,
        neighbourhood=None,
        sparse_coding=False,
        pooled="auto",
        top_down=True,
        tied_weights=True,
        coder=None,
        schedule=None,
        recruit="fair",
        readout_k=5,
        sharpness=70.0,
        centre="auto",
    ):
        self.grid = grid
        self.alpha = alpha
        self.k = k
        self.neighbourhood = neighbourhood
        self.sparse_coding = sparse_coding
        self.pooled = pooled
        self.top_down = top_down
        self.tied_weights = tied_weights
        self.coder = coder
        self.schedule = schedule
        self.recruit = recruit
        self.readout_k = readout_k
        self.sharpness = sharpness
        self.centre = centre

    # ------------------------------------------------------------ checks
    def _check_params(self) -> None:
        grid = tuple(self.grid) if isinstance(self.grid, (tuple, list)) else None
        if grid is None or len(grid) != 2 or any(
            not is_int(g) or g < 1 for g in grid
        ):
            raise ValueError(f"grid must be two positive integers (rows, cols), got {self.grid!r}")
        if not is_int(self.k) or not 1 <= self.k <= grid[0] * grid[1]:
            raise ValueError(f"k must be an integer in [1, {grid[0] * grid[1]}], got {self.k!r}")
        check_unit_interval("alpha", self.alpha)
        for name in ("centre", "pooled"):
            value = getattr(self, name)
            if not (isinstance(value, str) and value == "auto") and not isinstance(value, (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool or 'auto', got {value!r}")
        if self._pooled_forced() and self.sparse_coding:
            raise ValueError("pooled=True and sparse_coding=True are two layer 1s: choose one")
        for name in ("sparse_coding", "top_down", "tied_weights"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {type(getattr(self, name)).__name__}")
        if self.coder is not None and not isinstance(self.coder, SparseCoder):
            raise TypeError(f"coder must be a SparseCoder or None, got {type(self.coder).__name__}")
        check_schedule(self.schedule)
        neighbourhood_offsets(self.neighbourhood)
        if self.recruit not in ("fair", "first"):
            raise ValueError(f"recruit must be 'fair' or 'first', got {self.recruit!r}")
        if self.recruit == "fair" and not (self.top_down and self.tied_weights):
            raise ValueError("recruit='fair' reads each neuron's class from its tied top-down weights: "
                             f"it needs top_down=True and tied_weights=True, got {self.top_down} and {self.tied_weights}")
        if not is_int(self.readout_k) or not 1 <= self.readout_k <= MAX_COUNT:
            raise ValueError(f"readout_k must be an integer in [1, {MAX_COUNT}], got {self.readout_k!r}")
        if isinstance(self.sharpness, bool) or not isinstance(self.sharpness, (int, float)) or not 0 <= self.sharpness <= 1e6:
            raise ValueError(f"sharpness must be a number in [0, 1e6], got {self.sharpness!r}")
        layer2 = vars(self).get("layer2_")
        if layer2 is not None and "ages_" in vars(layer2):  # built: its sizes are fixed until fit() builds anew
            built = tuple(layer2.grid[:2])
            if grid != built:
                raise ValueError(f"grid={grid}, but layer 2 was built as {built}: fit() builds the pathway anew")
            if bool(self.top_down) != (layer2.n_top > 0):
                raise ValueError(f"top_down={self.top_down}, but layer 2 was built "
                                 f"{'with' if layer2.n_top else 'without'} top-down input: fit() builds the pathway anew")

    @property
    def layer1(self) -> SparseCoder | PooledCoder | None:
        """Layer 1: the sparse coder, the pooled coder, or None (layer 2 reads the features).

        Without a ``coder``, the default filter bank codes windows of the
        side the pathway was fitted on (56 before it is fitted); ``pooled``
        codes square images of that side (28 before it is fitted).
        """
        n_features = vars(self).get("n_features_in_", 56 * 56 if self.sparse_coding else 28 * 28)
        side = int(round(np.sqrt(n_features)))
        square = side * side == n_features
        if self.sparse_coding:
            if self.coder is not None:
                return self.coder
            if not square:
                raise ValueError(f"sparse coding reads square windows, flattened: got {n_features} features, not a square")
            return SparseCoder(window_size=side)
        if self._pooled_forced():
            if not square:
                raise ValueError(f"pooled=True reads square images, flattened: got {n_features} features, not a square")
            if side < PooledCoder().bank.patch_size:
                raise ValueError(f"pooled=True needs images of side at least 5, got {side}")
            return PooledCoder(window_size=side)
        if isinstance(self.pooled, str) and square and side >= POOLED_SIDE:
            return PooledCoder(window_size=side)
        return None

    def _pooled_forced(self) -> bool:
        """``pooled`` is True (a bool or numpy bool), not "auto"."""
        return not isinstance(self.pooled, str) and bool(self.pooled)

    def _code(self, X) -> np.ndarray:
        """Layer 1's output for validated features X: sparse or pooled codes, or X itself (centred with ``centre``)."""
        coder = self.layer1
        if coder is not None:
            return coder.transform(X)
        centre = self.centre if self.centre != "auto" else X.shape[1] >= CENTRE_FEATURES
        return X - X.mean(axis=1, keepdims=True) if centre else X

    # ----------------------------------------------------------- learning
    def fit(self, X, y):
        """Reset, then learn the samples in order (one :meth:`partial_fit`)."""
        with unchanged_on_error(self):
            for name in _LEARNED:
                if hasattr(self, name):
                    delattr(self, name)
            return self.partial_fit(X, y)

    def partial_fit(self, X, y, classes=None):
        """Learn the samples of ``(X, y)`` one at a time, in order (Alg. 1).

        Labels never seen before, in ``y`` or ``classes``, get new motor neurons.
        """
        with unchanged_on_error(self):
            self._check_params()
            fresh = not hasattr(self, "classes_")
            X, y = validate_data(self, X, y, reset=fresh, dtype=np.float64)
            check_finite_scale("X", X)
            y = column_or_1d(y, warn=True)
            check_classification_targets(y)
            if not fresh:
                check_label_kind("y", y, self.classes_)
            if classes is not None:
                check_label_kind("classes", classes, y, "y")
            labels = np.unique(y) if classes is None else np.union1d(np.unique(y), np.asarray(classes))
            S = self._code(X)
            if fresh:
                self._build(S.shape[1], labels)
            else:
                self._add_classes(labels)
        self._learn(S, y)
        return self

    def _build(self, n_inputs: int, labels: np.ndarray) -> None:
        rows, cols = self.grid
        self.classes_ = labels
        self.layer2_ = InPlaceLayer(
            grid=(rows, cols, 1),
            n_inputs=n_inputs,
            n_top=len(labels) if self.top_down else 0,
            alpha=float(self.alpha) if self.top_down else 0.0,
            k=int(self.k),
            neighbourhood=self.neighbourhood,
            schedule=self.schedule,
            init="zeros",
        ).initialize()
        self.layer3_ = InPlaceLayer(
            grid=(1, len(labels), 1), n_inputs=rows * cols, k=1, schedule=self.schedule, init="zeros"
        ).initialize()
        self.n_initialised_ = 0
        self.n_samples_seen_ = 0

    def _add_classes(self, labels: np.ndarray) -> None:
        """One new motor neuron, and one new top-down line into layer 2, per new label."""
        new = np.setdiff1d(labels, self.classes_)
        if len(new) == 0:
            return
        classes = np.union1d(self.classes_, new)
        where = np.searchsorted(classes, new)
        L2, L3 = self.layer2_, self.layer3_
        L3.bottom_up_ = np.insert(L3.bottom_up_, where - np.arange(len(new)), 0.0, axis=0)
        L3.ages_ = np.insert(L3.ages_, where - np.arange(len(new)), 1)
        L3.set_params(grid=(1, len(classes), 1))
        if self.top_down:
            L2.top_down_ = np.insert(L2.top_down_, where - np.arange(len(new)), 0.0, axis=1)
            L2.set_params(n_top=len(classes))
        self.classes_ = classes

    def _learn(self, S: np.ndarray, y: np.ndarray) -> None:
        n_samples = len(S)
        signal = np.any(S != 0, axis=1)  # an all-zero code has no direction: nothing to learn
        if not np.all(signal):
            S, y = S[signal], y[signal]
        if self.recruit == "fair":
            L2, L3 = self.layer2_, self.layer3_
            self.n_initialised_ = int(growth.tied_growth(
                L2.area(), L3.area(), np.ascontiguousarray(S), np.searchsorted(self.classes_, y).astype(np.int64),
                int(self.n_initialised_), int(self.k), neighbourhood_offsets(self.neighbourhood),
            ))
            L2.top_down_ = np.ascontiguousarray(L3.bottom_up_.T)
            self.n_samples_seen_ += n_samples
            return
        motor = (y[:, None] == self.classes_[None, :]).astype(np.float64)
        Z = motor if self.top_down else None
        L2 = self.layer2_
        n_neurons = L2.n_neurons
        n_init = min(n_neurons - self.n_initialised_, len(S))
        responses = np.zeros((len(S), n_neurons))
        if n_init:  # §4.7.1: the first samples become the neurons
            first = self.n_initialised_
            new = slice(first, first + n_init)
            L2.bottom_up_[new] = S[:n_init]
            if Z is not None:
                L2.top_down_[new] = Z[:n_init]
            L2.ages_[new] = 2
            # Layer 2 does not learn while it is being set, so the responses can be
            # batched: sample t competes among the neurons set up to and including its own.
            candidates = np.arange(n_neurons)[None, :] <= first + np.arange(n_init)[:, None]
            # Neurons set later in the batch did not exist yet: they stay silent. The
            # first samples have fewer than k neurons to compete among: all of them win.
            few = min(max(self.k - 1 - first, 0), n_init)
            parts = [(slice(t, t + 1), first + t + 1) for t in range(few)] + [(slice(few, n_init), None)]
            for rows, k in parts:
                if rows.start < rows.stop:
                    responses[rows] = candidates[rows] * L2.respond(
                        S[rows], None if Z is None else Z[rows], k=k, candidates=candidates[rows]
                    )
            self.n_initialised_ += n_init
        L3 = self.layer3_
        if self.tied_weights and Z is not None:
            # Alg. 1: w_t of layer 2 is w_b of layer 3, transposed, at every sample.
            if n_init:
                L3.learn(responses[:n_init], response=motor[:n_init], firing=motor[:n_init].astype(bool))
            if n_init < len(S):
                _tied_update(
                    L2.area(), L3.area(), np.ascontiguousarray(S[n_init:]), np.ascontiguousarray(Z[n_init:]),
                    int(self.k), neighbourhood_offsets(self.neighbourhood), responses[n_init:],
                )
            if self.n_initialised_ >= n_neurons:  # while layer 2 is being set, its top-down rows are the samples' motors
                L2.top_down_ = np.ascontiguousarray(L3.bottom_up_.T)
        else:
            if n_init < len(S):
                responses[n_init:] = L2.update(S[n_init:], None if Z is None else Z[n_init:])
            # Layer 3 learns from layer 2's training responses; the motor is imposed (y3 = m).
            L3.learn(responses, response=motor, firing=motor.astype(bool))
        self.n_samples_seen_ += n_samples

    def _candidates(self, n_samples: int):
        """Layer-2 neurons allowed to win: the initialised ones (None once all are)."""
        n = self.layer2_.n_neurons
        if self.n_initialised_ >= n:
            return None
        mask = np.zeros((n_samples, n), dtype=bool)
        mask[:, : self.n_initialised_] = True
        return mask

    # ----------------------------------------------------------- recall
    def layer2_response(self, X) -> np.ndarray:
        """Layer 2's testing responses (n, rows × cols): no motor imposed, top-down silent."""
        check_is_fitted(self, "classes_")
        self._check_params()
        X = validate_data(self, X, reset=False, dtype=np.float64)
        check_finite_scale("X", X)
        S = self._code(X)
        signal = np.any(S != 0, axis=1)  # an all-zero code leaves layer 2 silent
        L2 = self.layer2_
        Y2 = np.zeros((len(S), L2.n_neurons))
        if not np.any(signal) or self.n_initialised_ == 0:
            return Y2
        S = S[signal]
        if self.readout_k == 1:
            Y2[signal] = L2.respond(S, candidates=self._candidates(len(S)))
        else:
            C = L2.pre_response(S)  # Z = None: the top-down term is silent at test time
            Y = np.zeros_like(C)
            growth.population_response(C, np.ones(len(S)), int(self.n_initialised_), int(self.readout_k),
                                       float(self.sharpness), Y)
            Y2[signal] = Y
        return Y2

    def motor_response(self, X) -> np.ndarray:
        """The motor's response to layer 2's, (n, n_classes): its cosine with each motor neuron's weights
        (``readout_k=1``), or the population vote of :func:`cortexdev.layers.growth.class_votes`."""
        Y2 = self.layer2_response(X)
        active = np.any(Y2 != 0, axis=1)
        motor = np.zeros((len(Y2), len(self.classes_)))
        if np.any(active):
            if self.readout_k == 1:
                motor[active] = self.layer3_.pre_response(Y2[active])
            else:
                motor[active] = growth.class_votes(Y2[active], self.layer3_.bottom_up_)
        return motor

    def predict_proba(self, X) -> np.ndarray:
        """Motor responses, rectified and normalised to sum to one (uniform where all are <= 0)."""
        motor = np.maximum(self.motor_response(X), 0.0)
        total = motor.sum(axis=1, keepdims=True)
        uniform = np.full_like(motor, 1.0 / motor.shape[1])
        return np.divide(motor, total, out=uniform, where=total > 0)

    def predict(self, X) -> np.ndarray:
        """The class of the most responsive motor neuron."""
        proba = self.predict_proba(X)
        return self.classes_[np.argmax(proba, axis=1)]

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the layers fit them and the classes (:func:`cortexdev.io.load`).

        Checks the parameters, the neighbourhood against the grid (as
        :meth:`InPlaceLayer._check_state` does) and, once fitted: ``classes_``
        a sorted 1-d array of distinct labels; ``layer2_`` an initialised
        InPlaceLayer of grid x 1 neurons reading the code (the features, or
        the coder's code of a ``window_size``² window) with one top-down line
        per class (none without ``top_down``); ``layer3_`` one neuron per
        class reading layer 2; ``n_initialised_`` in [0, layer-2 size],
        ``n_samples_seen_`` at least that; ``n_features_in_`` and
        ``feature_names_in_`` the width the pathway reads.
        """
        if isinstance(self.grid, (tuple, list)):
            InPlaceLayer(grid=tuple(self.grid) + (1,), neighbourhood=self.neighbourhood)._check_state()
        self._check_params()
        learned = [name for name in _LEARNED if name in vars(self)]
        if not learned:
            return
        missing = sorted(set(_LEARNED) - set(learned) - {"feature_names_in_"})
        if missing:
            raise ValueError(f"the pathway holds {', '.join(learned)} but lacks {', '.join(missing)}")
        classes = self.classes_
        if type(classes) is not np.ndarray or classes.ndim != 1 or not len(classes) or classes.dtype.kind not in "biufUSO":
            raise ValueError(f"classes_ must be a non-empty 1-d array of labels, got {classes!r}")
        if classes.dtype.kind == "f" and not np.isfinite(classes).all():
            raise ValueError("classes_ must be finite, got NaN or infinity")
        if len(np.unique(classes)) != len(classes) or not np.all(np.unique(classes) == classes):
            raise ValueError(f"classes_ must be sorted and distinct, got {classes[:10].tolist()}")
        n_features = check_int("n_features_in_", self.n_features_in_, low=1)
        rows, cols = self.grid
        n_code, n_classes = n_features, len(classes)
        coder = self.layer1
        if coder is not None:
            if n_features != coder.window_size**2:
                raise ValueError(f"n_features_in_ must be window_size**2 = {coder.window_size**2}, got {n_features}")
            # The default bank is developed on first use: its code length is checked when the pathway codes.
            n_code = coder.n_features_out if coder is self.coder else None
        for name, layer, grid, n_inputs, n_top in (
            ("layer2_", self.layer2_, (rows, cols, 1), n_code, n_classes if self.top_down else 0),
            ("layer3_", self.layer3_, (1, n_classes, 1), rows * cols, 0),
        ):
            check_learner(name, layer, InPlaceLayer)
            if "ages_" not in vars(layer):
                raise ValueError(f"{name} must be initialised, but it holds no weights")
            built = (layer.grid_shape, layer.n_inputs, layer.n_top)
            if built != (grid, n_inputs if n_inputs is not None else layer.n_inputs, n_top):
                raise ValueError(f"{name} must have (grid, n_inputs, n_top) = {(grid, n_inputs, n_top)}, got {built}")
        check_int("n_initialised_", self.n_initialised_, 0, rows * cols)
        check_int("n_samples_seen_", self.n_samples_seen_, self.n_initialised_)
        names = vars(self).get("feature_names_in_")
        if names is not None and (type(names) is not np.ndarray or names.shape != (n_features,)
                                  or not all(isinstance(name, str) for name in names)):
            raise ValueError(f"feature_names_in_ must be {n_features} strings, got {names!r}")

    @property
    def storage_elements(self) -> int:
        """Prototype vectors kept: the layer-2 neurons (Table 4.3's "storage elements")."""
        check_is_fitted(self, "classes_")
        return int(self.n_initialised_)


@njit(cache=True)
def _tied_update(layer2, motor, S, Z, k, offsets, Y):
    """Alg. 1 with tied weights, one sample at a time: layer 2's top-down weights are the motor's bottom-up, transposed.

    Per sample: layer 2's pre-response (Eq. 4.10) with the top-down cosine
    ``cos(W3[:, i], z)``, top-k plus neighbours, Eq. 4.11 for layer 2's
    bottom-up weights, then the imposed motor neurons learn layer 2's
    response (Eq. 4.11 again), which moves the tied weights. Y must be zero on entry.
    """
    n, n_motor = layer2.bottom_up.shape[0], motor.bottom_up.shape[0]
    W3 = motor.bottom_up
    rows = np.zeros(n, dtype=np.int64)
    motor_rows = np.zeros(n_motor, dtype=np.int64)
    candidates = np.ones(n, dtype=np.bool_)
    firing = np.zeros(n, dtype=np.bool_)
    motor_firing = np.zeros(n_motor, dtype=np.bool_)
    pre, dots, top, tied_norms = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    x_norm = np.empty(1)
    empty = np.zeros(0)
    for t in range(S.shape[0]):
        x, z = S[t], Z[t]
        x_norm[0] = np.sqrt(np.dot(x, x))
        z_norm = np.sqrt(np.dot(z, z))
        dots[:] = layer2.bottom_up @ x
        top[:] = z @ W3
        for i in range(n):
            col = 0.0
            for j in range(n_motor):
                col += W3[j, i] * W3[j, i]
            tied_norms[i] = np.sqrt(col)
        kernels.pre_response(dots, layer2.bottom_norms, x_norm, rows, top, tied_norms, z_norm, layer2.alpha, pre)
        kernels.nonlinearity(pre, layer2.g_slope, layer2.g_centre)
        firing[:] = False
        kernels.compete_row(pre, k, offsets, layer2.grid, candidates, firing)
        for i in range(n):
            if firing[i]:
                Y[t, i] = pre[i]
        kernels.hebbian_update(layer2, x.reshape(1, -1), rows, empty, False, Y[t], firing)
        for j in range(n_motor):
            motor_firing[j] = z[j] != 0.0
        kernels.hebbian_update(motor, Y[t].reshape(1, -1), motor_rows, empty, False, z, motor_firing)

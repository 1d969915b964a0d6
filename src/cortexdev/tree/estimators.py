"""IHDR and LBIHDR as scikit-learn estimators: classifiers and (multi-output) regressors (§2.4).

All four share one implementation, :class:`cortexdev.tree.tree.HDRTree`; the
LBIHDR ones balance their leaves (§2.4.2). A classifier stores one-hot codes
of its labels as outputs, so a prototype that averaged several samples holds
their class distribution; ``predict_proba`` sums the distributions of the
``n_neighbors`` nearest prototypes. A regressor predicts the mean y^ of the
``n_neighbors`` nearest prototypes.
"""

from __future__ import annotations


import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from cortexdev._checks import (
    check_finite_scale, check_label_kind, check_learner, has_learned, is_int, unchanged_on_error,
)
from cortexdev.io import register
from cortexdev.tree.statistics import check_tree_params
from cortexdev.tree.tree import HDRTree, check_short_leaf

__all__ = ["IHDRClassifier", "IHDRRegressor", "LBIHDRClassifier", "LBIHDRRegressor"]

_PARAMETERS = """
    Parameters
    ----------
    n_clusters : int, default 6
        q, the most x-clusters (so children) per node; the MDF subspace of a
        node has at most q - 1 dimensions.
    capacity : int, default 200
        Prototypes at which a leaf matures and spawns q children (LBIHDR
        balances at ``capacity // 2``, half maturity).
    merge_threshold : float, default 0.0
        A sample closer than this (Euclidean) to the nearest prototype of its
        leaf updates that prototype by incremental averaging; otherwise it is
        kept as a new prototype. 0 keeps every sample.
    n_neighbors : int, default 1
        Prototypes that ``predict`` uses, and ``kneighbors``' default.
    n_active : int, default 8
        Paths kept per level by the k-best retrieval. 1 is the single greedy
        path, the fastest (the dissertation's experiments here run it:
        ``cortexdev trees``, the navigation agent, Table 4.3's IHDR). The
        default 8 brings LBIHDR within 1 point of exact 1-NN on every
        validation split of the real-data suite (greedy: 1-5 points below;
        docs/design-notes.md), at about three times the retrieval time.
    short_leaf : {"tree", "ancestor"}, default "tree"
        Where a query goes whose leaves hold fewer than the prototypes it
        asks for (a young leaf, or ``n_neighbors`` larger than a leaf):
        "tree" searches every leaf; "ancestor" the leaves under the nearest
        ancestor of its best leaf that hold enough, a few hundred
        prototypes instead of all of them (the navigation agent's window
        trees: docs/design-notes.md#short_leaf).
    euclidean_samples : float, default 5.0
        n_s of the size-dependent distance (:mod:`cortexdev.tree.statistics`).
    schedule : AmnesicSchedule or None
        Amnesic schedule of the node statistics and prototype averaging.
    random_state : int, Generator or None
        Seeds the k-means runs of balancing.

    Attributes
    ----------
    tree_ : HDRTree
    n_prototypes_ : int
        Prototypes kept; ``kneighbors`` returns ids in 0 .. n_prototypes_ - 1,
        stable for the life of the model.
    depth_ : int
        Edges from the root to the deepest leaf.
    n_features_in_ : int

    Notes
    -----
    X (and a regressor's y) must be finite with every |value| <= 1e75
    (``cortexdev._checks.MAX_MAGNITUDE``); a call that breaks a rule raises
    before it changes anything.
"""


class _HDRBase(BaseEstimator):
    _balanced = False
    _classification = False
    _params_before_saved = {"short_leaf": "tree"}
    """What a tree saved before these parameters existed was built with (read by :func:`cortexdev.io.load`)."""

    def __init__(self, n_clusters=6, capacity=200, merge_threshold=0.0, n_neighbors=1, n_active=8,
                 short_leaf="tree", euclidean_samples=5.0, schedule=None, random_state=None):
        self.n_clusters = n_clusters
        self.capacity = capacity
        self.merge_threshold = merge_threshold
        self.n_neighbors = n_neighbors
        self.n_active = n_active
        self.short_leaf = short_leaf
        self.euclidean_samples = euclidean_samples
        self.schedule = schedule
        self.random_state = random_state

    def _check_params(self) -> None:
        check_tree_params(self.n_clusters, self.capacity, self.merge_threshold, self.euclidean_samples, self.schedule)
        for name in ("n_neighbors", "n_active"):
            _check_count(name, getattr(self, name))
        check_short_leaf(self.short_leaf)

    def _learn(self, X, y, targets) -> "_HDRBase":
        """Validate everything, then learn; on any error the estimator is left as it was."""
        with unchanged_on_error(self):
            self._check_params()
            first = not hasattr(self, "tree_")
            X, y = validate_data(self, X, y, reset=first, dtype=np.float64, **self._y_checks())
            check_finite_scale("X", X)
            Y = targets(y, first)
        if first:
            seed = int(np.random.default_rng(self.random_state).integers(2**63 - 1))
            self.tree_ = HDRTree(
                X.shape[1], Y.shape[1], self.n_clusters, self.capacity, self.merge_threshold, self.euclidean_samples,
                self.schedule, self._balanced, self._classification, seed,
            )
        for x, target in zip(X, Y):
            self.tree_.learn(x, target)
        self.n_prototypes_ = self.tree_.n_prototypes_
        self.depth_ = self.tree_.depth
        return self

    def fit(self, X, y):
        """Forget everything learned, then :meth:`partial_fit` on (X, y); a rejected call forgets nothing."""
        with unchanged_on_error(self):
            for name in [key for key in self.__dict__ if key.endswith("_") and not key.startswith("__")]:
                del self.__dict__[name]
            return self.partial_fit(X, y)

    def _checked(self, X) -> np.ndarray:
        """X validated against the fitted model: :func:`validate_data`, with a fast path.

        A float64 C-contiguous 2-D ndarray of the fitted width and finite
        values is what ``validate_data`` would return unchanged; checking that
        directly saves most of a single-sample query's overhead.
        """
        if (type(X) is np.ndarray and X.dtype == np.float64 and X.ndim == 2 and len(X)
                and X.shape[1] == self.n_features_in_ and X.flags.c_contiguous
                and not hasattr(self, "feature_names_in_") and np.isfinite(X).all()):
            return check_finite_scale("X", X)
        return check_finite_scale("X", validate_data(self, X, reset=False, dtype=np.float64))

    def _check_fitted(self) -> None:
        """:func:`check_is_fitted`, which costs a single-sample query more than its search, asked only when unfitted."""
        if "tree_" not in vars(self):
            check_is_fitted(self)

    def _search(self, X, n_neighbors):
        self._check_fitted()
        X = self._checked(X)
        return self.tree_.search(X, min(n_neighbors, self.n_prototypes_), self.n_active, self.short_leaf)

    def kneighbors(self, X, n_neighbors=None, return_distance=True):
        """The nearest prototypes of each row of X found by the tree's k-best search.

        Parameters
        ----------
        X : array-like (n_samples, n_features)
        n_neighbors : int or None
            None uses ``self.n_neighbors``; at most ``n_prototypes_``.
        return_distance : bool

        Returns
        -------
        distances : ndarray (n_samples, n_neighbors)
            Euclidean distances, increasing along each row (only if ``return_distance``).
        ids : ndarray of int64 (n_samples, n_neighbors)
            Stable prototype ids: a prototype keeps its id when samples are
            averaged into it and when it is redistributed to a child.
        """
        distances, ids, _ = self._search(X, self._neighbor_count(n_neighbors))
        return (distances, ids) if return_distance else ids

    def neighbor_ids(self, X, n_neighbors=None) -> np.ndarray:
        """The ids of :meth:`kneighbors` as sets: each row sorted by id, not by distance, (n_samples, n_neighbors) int64.

        The same prototypes as ``kneighbors(X, n_neighbors, return_distance=False)``;
        where X and the prototypes are 8-bit images scaled to [0, 1]
        (values ``b / 255``), found from their bytes at an eighth of the
        memory traffic (:meth:`HDRTree.neighbor_ids <cortexdev.tree.tree.HDRTree.neighbor_ids>`).
        """
        n_neighbors = self._neighbor_count(n_neighbors)
        return self.tree_.neighbor_ids(self._checked(X), n_neighbors, self.n_active, self.short_leaf)

    def _neighbor_count(self, n_neighbors) -> int:
        """``n_neighbors`` (None: the parameter) of a query of the fitted model, checked."""
        self._check_fitted()
        n_neighbors = self.n_neighbors if n_neighbors is None else n_neighbors
        _check_count("n_neighbors", n_neighbors)
        if n_neighbors > self.n_prototypes_:
            raise ValueError(f"n_neighbors={n_neighbors} exceeds the {self.n_prototypes_} prototypes kept")
        return n_neighbors

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the fitted state fits the tree (:func:`cortexdev.io.load`).

        Checks the parameters and, once fitted: ``tree_`` an HDRTree of this
        estimator's kind (balanced for LBIHDR, classification for a
        classifier) with at least one prototype; ``n_features_in_``,
        ``n_prototypes_`` and ``depth_`` the tree's; a classifier's
        ``classes_`` a sorted 1-d array of one distinct label per output, a
        regressor's ``n_outputs_`` the tree's outputs and ``outputs_2d_`` a
        bool (False only with one output); ``feature_names_in_`` (if any)
        n_features_in_ strings.
        """
        self._check_params()
        if not has_learned(self, "tree_", "the estimator"):
            return
        state = vars(self)
        tree = self.tree_
        check_learner("tree_", tree, HDRTree)
        if (tree.balanced, tree.classification) != (self._balanced, self._classification):
            raise ValueError(f"tree_ has (balanced, classification) = {(tree.balanced, tree.classification)}, "
                             f"expected {(self._balanced, self._classification)} for {type(self).__name__}")
        expected = {"n_features_in_": tree.n_features, "n_prototypes_": tree.n_prototypes_, "depth_": tree.depth}
        got = {name: state.get(name) for name in expected}
        if got != expected or tree.n_prototypes_ < 1:
            raise ValueError(f"(n_features_in_, n_prototypes_, depth_) must be the tree's {tuple(expected.values())} "
                             f"(at least one prototype), got {tuple(got.values())}")
        if self._classification:
            classes = state.get("classes_")
            if (type(classes) is not np.ndarray or classes.shape != (tree.n_outputs,)
                    or classes.dtype.kind not in "biufUSO" or classes.dtype.kind == "f" and not np.isfinite(classes).all()
                    or not np.array_equal(np.unique(classes), classes)):
                raise ValueError(f"classes_ must be {tree.n_outputs} sorted, distinct labels (one per output), got {classes!r}")
        else:
            two_d = state.get("outputs_2d_")
            if state.get("n_outputs_") != tree.n_outputs or not isinstance(two_d, (bool, np.bool_)) or (
                    not two_d and tree.n_outputs != 1):
                raise ValueError(f"(n_outputs_, outputs_2d_) must be ({tree.n_outputs}, a bool, False only with one output), "
                                 f"got {(state.get('n_outputs_'), two_d)}")
        names = state.get("feature_names_in_")
        if names is not None and (type(names) is not np.ndarray or names.shape != (tree.n_features,)
                                  or not all(isinstance(name, str) for name in names)):
            raise ValueError(f"feature_names_in_ must be {tree.n_features} strings, got {names!r}")

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = False
        return tags


def _check_count(name, value) -> None:
    if not is_int(value):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")


class _HDRClassifier(ClassifierMixin, _HDRBase):
    _classification = True

    def _y_checks(self) -> dict:
        return {}

    def partial_fit(self, X, y, classes=None):
        """Learn the samples of (X, y) one at a time, in order.

        ``classes`` fixes the labels on the first call (default: those of
        this first y); a later label outside them is an error.
        """

        def targets(labels, first):
            check_classification_targets(labels)
            if first:
                self.classes_ = np.unique(labels if classes is None else np.asarray(classes))
            check_label_kind("y", labels, self.classes_)
            if not first and classes is not None and not np.array_equal(np.unique(classes), self.classes_):
                raise ValueError(f"classes={list(np.unique(classes))} differs from the classes_ {list(self.classes_)} of the first call")
            unknown = np.setdiff1d(labels, self.classes_)
            if len(unknown):
                raise ValueError(f"y contains labels {list(unknown)} that are not in classes_ {list(self.classes_)}; "
                                 "pass every label in classes= on the first partial_fit")
            codes = np.zeros((len(labels), len(self.classes_)))
            codes[np.arange(len(labels)), np.searchsorted(self.classes_, labels)] = 1.0
            return codes

        return self._learn(X, y, targets)

    def predict_proba(self, X):
        """Class distribution summed over the ``n_neighbors`` nearest prototypes, (n_samples, n_classes)."""
        _, _, outputs = self._search(X, self.n_neighbors)
        total = outputs.sum(axis=1)
        return total / total.sum(axis=1, keepdims=True)

    def predict(self, X):
        """The class of largest :meth:`predict_proba`."""
        probabilities = self.predict_proba(X)
        return self.classes_[np.argmax(probabilities, axis=1)]


class _HDRRegressor(RegressorMixin, _HDRBase):
    def _y_checks(self) -> dict:
        return {"multi_output": True, "y_numeric": True}

    def partial_fit(self, X, y):
        """Learn the samples of (X, y) one at a time, in order; y is (n,) or (n, n_outputs)."""

        def targets(values, first):
            try:
                Y = values.astype(np.float64).reshape(len(values), -1)
            except ValueError:
                raise ValueError(f"y must be numbers, got dtype {values.dtype} with values that do not parse as numbers") from None
            check_finite_scale("y", Y)
            if first:
                self.n_outputs_, self.outputs_2d_ = Y.shape[1], values.ndim == 2
            elif Y.shape[1] != self.n_outputs_:
                raise ValueError(f"y has {Y.shape[1]} outputs, but the model was built for {self.n_outputs_}")
            return Y

        return self._learn(X, y, targets)

    def predict(self, X):
        """Mean y^ of the ``n_neighbors`` nearest prototypes: (n_samples,) or (n_samples, n_outputs)."""
        _, _, outputs = self._search(X, self.n_neighbors)
        mean = outputs.mean(axis=1)
        return mean if self.outputs_2d_ else mean[:, 0]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


@register
class IHDRClassifier(_HDRClassifier):
    __doc__ = "Incremental hierarchical discriminant regression tree as a classifier (§2.4.1; Weng & Hwang 2007).\n" + _PARAMETERS


@register
class IHDRRegressor(_HDRRegressor):
    __doc__ = "Incremental hierarchical discriminant regression tree, multi-output regression (§2.4.1).\n" + _PARAMETERS


@register
class LBIHDRClassifier(_HDRClassifier):
    __doc__ = "Locally balanced IHDR classifier: balanced leaves, time-smoothed statistics (§2.4.2-2.4.3).\n" + _PARAMETERS
    _balanced = True


@register
class LBIHDRRegressor(_HDRRegressor):
    __doc__ = "Locally balanced IHDR regressor, multi-output (§2.4.2-2.4.3).\n" + _PARAMETERS
    _balanced = True

"""Hebbian neuron rules of chapter 3: Hebb, Oja and CCIPCA (§3.3).

======  ==================================================  =========
rule    update of the weight vector w for a sample x         equation
======  ==================================================  =========
Hebb    w <- w + a y x,  y = w . x                           Eq. 3.3-3.5
Oja     w <- w + a y (x - y w)                               Eq. 3.8
CCIPCA  v <- (1 - Phi(n)) v + Phi(n) (u . v/|v|) u           Eq. 3.13-3.17
======  ==================================================  =========

Hebb's rule grows without bound; Oja's rule normalises it and converges to
the first principal component; CCIPCA (candid covariance-free incremental
PCA) uses the amnesic average of §3.3.3 as its step size and so needs no
learning-rate tuning, and it finds the higher-order components from the
residuals (Eq. 3.19-3.20). Its v converges to lambda e (eigenvalue times
eigenvector), so both come from one vector.
"""

from __future__ import annotations

import numbers

import numpy as np
from numba import njit
from sklearn.base import BaseEstimator, ClassNamePrefixFeaturesOutMixin, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from cortexdev._checks import (
    check_array, check_finite_scale, check_int, check_schedule, has_state, is_int, unchanged_on_error,
)
from cortexdev.io import register
from cortexdev.plasticity import learning_rate

__all__ = ["hebb_update", "oja_update", "CCIPCA"]


def _rule_inputs(w, x, rate):
    w = np.asarray(w, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or w.shape[-1] != x.shape[0]:
        raise ValueError(f"x must be a vector of length w.shape[-1]={w.shape[-1]}, got shape {x.shape}")
    if not isinstance(rate, numbers.Real) or rate < 0:
        raise ValueError(f"rate must be a non-negative number, got {rate!r}")
    return w, x


def hebb_update(w, x, rate):
    """Hebb's rule, Eq. 3.3 with y = w . x (Eq. 3.4): ``w + rate * y * x``.

    ``w`` is one weight vector (d,) or a stack of them (m, d) sharing the input x (d,).

    >>> hebb_update(np.array([1.0, 0.0]), np.array([2.0, 1.0]), 0.5)
    array([3., 1.])
    """
    w, x = _rule_inputs(w, x, rate)
    y = w @ x
    return w + rate * np.multiply.outer(y, x)


def oja_update(w, x, rate):
    """Oja's rule, Eq. 3.8: ``w + rate * y * (x - y * w)`` with y = w . x.

    For a small rate it is the first-order expansion of the normalised Hebb
    rule (Eq. 3.6-3.7); the fixed points are the unit eigenvectors of the input
    covariance, and it converges to the first principal component (Eq. 3.12).

    >>> oja_update(np.array([1.0, 0.0]), np.array([2.0, 1.0]), 0.5)
    array([1., 1.])
    """
    w, x = _rule_inputs(w, x, rate)
    y = w @ x
    return w + rate * (np.multiply.outer(y, x) - (y * y)[..., None] * w)


@njit(cache=True)
def _ccipca_kernel(X, V, mean, n_seen, phi, phi_base):
    """Sequential CCIPCA over the rows of X (in place on V and mean), with no temporaries.

    ``phi[a - phi_base]`` is Phi(a). Component i at the n-th sample has age n - i.
    """
    n_components, d = V.shape
    u = np.empty(d)
    for t in range(X.shape[0]):
        n = n_seen + t + 1
        for j in range(d):
            mean[j] += (X[t, j] - mean[j]) / n
            u[j] = X[t, j] - mean[j]
        for i in range(n_components):
            age = n - i
            if age < 1:
                break
            v = V[i]
            norm = np.sqrt(np.dot(v, v))
            if age == 1 or norm == 0.0:
                # A component starts as the first residual it sees (v_i(i) = u_i(i)).
                v[:] = u
                break
            rate = phi[age - phi_base]
            gain = rate * np.dot(u, v) / norm  # Phi * y, y of Eq. 3.14 / 3.19
            sq = 0.0
            for j in range(d):
                v[j] = (1.0 - rate) * v[j] + gain * u[j]  # Eq. 3.16
                sq += v[j] * v[j]
            if sq > 0.0:
                proj = np.dot(u, v) / sq
                for j in range(d):
                    u[j] -= proj * v[j]  # Eq. 3.20 residual
    return V, mean


@register
class CCIPCA(ClassNamePrefixFeaturesOutMixin, TransformerMixin, BaseEstimator):
    """Candid covariance-free incremental PCA (§3.3.3, Eq. 3.13-3.20), with amnesic averaging.

    Each sample x updates the running mean, then component i (in order) is
    updated from the residual u_i left by components 0..i-1:
    ``v_i <- (1 - Phi(n_i)) v_i + Phi(n_i) (u_i . v_i / |v_i|) u_i`` (Eq. 3.16),
    ``u_{i+1} = u_i - (u_i . v_i/|v_i|) v_i/|v_i|`` (Eq. 3.20), with the amnesic
    rate Phi of :mod:`cortexdev.plasticity` at the component's age n_i = n - i
    (n = samples seen). No covariance matrix is formed: one update costs
    O(n_components * n_features). The mean is the plain running mean.
    X must be finite with every |value| <= 1e75 (``cortexdev._checks.MAX_MAGNITUDE``),
    so that |v|^2 ~ x^4 stays finite; a rejected call changes nothing.

    Parameters
    ----------
    n_components : int or None
        Number of components; None keeps ``n_features``.
    schedule : AmnesicSchedule or None
        Amnesic schedule of the step size; None means ``AmnesicSchedule()``.
        ``AmnesicSchedule.plain()`` gives the non-amnesic Eq. 3.13.

    Attributes
    ----------
    components_ : ndarray (n_components, n_features)
        Unit eigenvector estimates, in the order they are learned (by
        decreasing eigenvalue once converged).
    explained_variance_ : ndarray (n_components,)
        Eigenvalue estimates, |v_i|.
    mean_ : ndarray (n_features,)
    n_samples_seen_ : int
    n_features_in_ : int

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> X = rng.standard_normal((2000, 3)) * [3.0, 1.0, 0.3]
    >>> pca = CCIPCA(n_components=2).fit(X)
    >>> np.round(np.abs(pca.components_[0]), 1)
    array([1., 0., 0.])
    """

    def __init__(self, n_components=None, schedule=None):
        self.n_components = n_components
        self.schedule = schedule

    def _check_params(self, n_features: int) -> int:
        check_schedule(self.schedule)
        if self.n_components is None:
            return n_features
        k = self.n_components
        if not is_int(k) or k < 1:
            raise ValueError(f"n_components must be a positive integer or None, got {k!r}")
        if k > n_features:
            raise ValueError(f"n_components={k} must be <= n_features={n_features}")
        return int(k)

    def partial_fit(self, X, y=None):
        """Update the estimates with the samples of X, one at a time, in order."""
        first = not hasattr(self, "components_")
        with unchanged_on_error(self):
            X = check_finite_scale("X", validate_data(self, X, reset=first, dtype=np.float64))
            k = self._check_params(X.shape[1])
            if not first and k != self.n_components_:
                raise ValueError(f"n_components={self.n_components!r}, but the model was built with {self.n_components_}")
        if first:
            V = np.zeros((k, X.shape[1]))
            mean = np.zeros(X.shape[1])
            n_seen = 0
        else:
            V = self.components_ * self.explained_variance_[:, None]
            mean = self.mean_.copy()
            n_seen = self.n_samples_seen_
        phi_base = max(1, n_seen + 1 - k)
        phi = learning_rate(np.arange(phi_base, n_seen + len(X) + 1), self.schedule)
        V, mean = _ccipca_kernel(X, V, mean, n_seen, np.atleast_1d(phi), phi_base)
        norms = np.linalg.norm(V, axis=1)
        self.components_ = np.divide(V, norms[:, None], out=np.zeros_like(V), where=norms[:, None] > 0)
        self.explained_variance_ = norms
        self.mean_ = mean
        self.n_samples_seen_ = n_seen + len(X)
        self.n_components_ = k
        return self

    def fit(self, X, y=None):
        """Forget everything learned, then :meth:`partial_fit` on X; a rejected call forgets nothing."""
        with unchanged_on_error(self):
            for name in ("components_", "explained_variance_", "mean_", "n_samples_seen_", "n_components_", "n_features_in_"):
                self.__dict__.pop(name, None)
            return self.partial_fit(X, y)

    def transform(self, X):
        """Project X onto the components: ``(X - mean_) @ components_.T``."""
        check_is_fitted(self)
        X = check_finite_scale("X", validate_data(self, X, reset=False, dtype=np.float64))
        return (X - self.mean_) @ self.components_.T

    def inverse_transform(self, X):
        """Back to input space: ``X @ components_ + mean_``."""
        check_is_fitted(self)
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.components_.shape[0]:
            raise ValueError(
                f"expected an array of shape (n_samples, {self.components_.shape[0]}), got {X.shape}"
            )
        return X @ self.components_ + self.mean_

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the estimates fit them (:func:`cortexdev.io.load`).

        Checks ``schedule`` and ``n_components`` and, once fitted:
        ``n_features_in_`` >= 1, ``n_components_`` the components kept (
        ``n_components``, or ``n_features_in_`` for None), ``components_``
        (n_components_, n_features_in_), ``explained_variance_``
        (n_components_,) >= 0 and ``mean_`` (n_features_in_,), all finite
        float64, ``n_samples_seen_`` an int >= 1, and ``feature_names_in_``
        (if any) n_features_in_ strings.
        """
        state = vars(self)
        names = ("components_", "explained_variance_", "mean_", "n_samples_seen_", "n_components_", "n_features_in_")
        if not has_state(self, names, "the estimator"):
            check_schedule(self.schedule)
            if self.n_components is not None:
                check_int("n_components", self.n_components, low=1)
            return
        d = check_int("n_features_in_", self.n_features_in_, low=1)
        k = self._check_params(d)
        if self.n_components_ != k:
            raise ValueError(f"n_components_ must be {k} (n_components={self.n_components!r}), got {self.n_components_!r}")
        check_array("components_", self.components_, np.float64, (k, d))
        check_array("explained_variance_", self.explained_variance_, np.float64, (k,), low=0.0)
        check_array("mean_", self.mean_, np.float64, (d,))
        check_int("n_samples_seen_", self.n_samples_seen_, low=1)
        feature_names = state.get("feature_names_in_")
        if feature_names is not None and (type(feature_names) is not np.ndarray or feature_names.shape != (d,)
                                          or not all(isinstance(name, str) for name in feature_names)):
            raise ValueError(f"feature_names_in_ must be {d} strings, got {feature_names!r}")

    @property
    def _n_features_out(self):
        return self.components_.shape[0]

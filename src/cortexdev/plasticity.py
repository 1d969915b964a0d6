"""Amnesic averaging: the age-scheduled plasticity every learner here shares.

The dissertation schedules each unit's learning rate by its own age n (the
number of updates it has received). The amnesic function mu(n) (Eq. 3.18)
gives early samples less weight than a plain mean would, and keeps the
learning rate from vanishing so a mature unit can still follow a changing
input (open-ended development):

======================  ==========================================  ==========
symbol                  meaning                                     equation
======================  ==========================================  ==========
mu(n)                   amnesic parameter, three sections           Eq. 3.18
Phi(n) = (1+mu(n))/n    learning rate (weight of the new sample)    Eq. 4.11
1 - Phi(n)              retention (weight of the old estimate)      Eq. 3.16-17
Omega_n(t)              weight of sample t in the estimate at age n Eq. 4.15
======================  ==========================================  ==========

With ages counted from 1, ``w <- (1 - Phi(n)) w + Phi(n) u`` and then
``n <- n + 1`` makes the first update replace the initial value (Phi(1) = 1),
so the estimate is a convex combination of the samples only (Eq. 4.16).
The same schedule drives the IHDR node statistics (Eq. 2.2-2.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, vectorize

from cortexdev._checks import check_array, check_finite_scale, check_int, check_numeric, check_schedule, is_int
from cortexdev.io import register

__all__ = [
    "AmnesicSchedule",
    "AmnesicMeanCovariance",
    "amnesic_mu",
    "learning_rate",
    "amnesic_weights",
    "sample_weights",
]


@register
@dataclass(frozen=True)
class AmnesicSchedule:
    """The three-section amnesic function of Eq. 3.18.

    Parameters
    ----------
    t1 : float
        End of the first section: up to age ``t1`` mu = 0 (plain mean; the
        neuron is "immature").
    t2 : float
        End of the second section: mu rises linearly from 0 to ``c``.
    c : float
        Amnesic level reached at ``t2``.
    r : float
        After ``t2`` mu grows by 1 every ``r`` updates, so Phi(n) tends to 1/r.
        ``float("inf")`` with ``c = 0`` gives the plain running mean.

    Defaults are those of §4.6 Alg. 1 and §5.7 (t1=20, t2=200, c=2, r=2000).

    Examples
    --------
    >>> s = AmnesicSchedule()
    >>> float(s.mu(10)), float(s.mu(110)), float(s.mu(2200))
    (0.0, 1.0, 3.0)
    >>> float(s.learning_rate(1))
    1.0
    """

    t1: float = 20
    t2: float = 200
    c: float = 2.0
    r: float = 2000.0

    def __post_init__(self) -> None:
        for name in ("t1", "t2", "c", "r"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"AmnesicSchedule.{name} must be a real number, got {type(value).__name__}")
            if not np.isfinite(value) and name != "r":
                raise ValueError(f"AmnesicSchedule.{name} must be finite, got {value}")
        if not 0 <= self.t1 < self.t2:
            raise ValueError(f"AmnesicSchedule needs 0 <= t1 < t2, got t1={self.t1}, t2={self.t2}")
        if self.c < 0:
            raise ValueError(f"AmnesicSchedule.c must be >= 0, got {self.c}")
        if not self.r > 0:
            raise ValueError(f"AmnesicSchedule.r must be > 0, got {self.r}")
        # Omega >= 0 (Eq. 4.15) needs mu(n) <= n - 1 at every age, so mu(1) = 0:
        # n - 1 - mu(n) is linear on the integer ages of each section, so its
        # least value there is at a section's first or last age; those ages
        # and the final slope 1/r <= 1 cover all n, whatever t2 (no array of t2 ages).
        t1, t2 = int(np.floor(self.t1)), int(np.floor(self.t2))
        ages = np.array(sorted({1, 2, t1, t1 + 1, t1 + 2, t2, t2 + 1, t2 + 2, int(np.ceil(self.t2)) + 1} - {0}), dtype=np.float64)
        if np.any(amnesic_mu(ages, self) > ages - 1) or (np.isfinite(self.r) and self.r < 1):
            raise ValueError(
                "AmnesicSchedule would give a negative retention 1 - Phi(n) (it needs mu(n) <= n - 1, "
                f"so mu(1) = 0 and r >= 1), got t1={self.t1}, t2={self.t2}, c={self.c}, r={self.r}"
            )

    @classmethod
    def plain(cls) -> "AmnesicSchedule":
        """The schedule with mu = 0 everywhere: Phi(n) = 1/n, the sample mean."""
        return cls(t1=0, t2=1, c=0.0, r=float("inf"))

    def mu(self, n):
        """Amnesic parameter mu(n) of Eq. 3.18 (vectorised over ``n``)."""
        return amnesic_mu(n, self)

    def learning_rate(self, n):
        """Phi(n) = (1 + mu(n)) / n of Eq. 4.11 (vectorised over ``n``)."""
        return learning_rate(n, self)

    def weights(self, n):
        """(retention, rate) = (1 - Phi(n), Phi(n)) of Eq. 3.16-3.17."""
        return amnesic_weights(n, self)



def _ages(n) -> np.ndarray:
    ages = np.asarray(n, dtype=np.float64)
    if np.any(~np.isfinite(ages)) or np.any(ages < 1):
        raise ValueError(f"ages must be finite and >= 1, got min {np.min(ages)}")
    return ages


def amnesic_mu(n, schedule: AmnesicSchedule | None = None):
    """Amnesic parameter mu(n) of Eq. 3.18.

    ``0`` for n <= t1; ``c (n - t1) / (t2 - t1)`` for t1 < n <= t2;
    ``c + (n - t2) / r`` for n > t2.

    Parameters
    ----------
    n : int or array_like of int, >= 1
        Ages (number of updates received).
    schedule : AmnesicSchedule or None
        None means ``AmnesicSchedule()``.

    Returns
    -------
    float or ndarray of float64, same shape as ``n``.
    """
    ages = _ages(n)
    s = schedule or DEFAULT_SCHEDULE
    mu = _mu_ufunc(ages, s.t1, s.t2, s.c, s.r)
    return mu if np.ndim(mu) else float(mu)


@njit(cache=True)
def mu_scalar(n: float, t1: float, t2: float, c: float, r: float) -> float:
    """Eq. 3.18 for one age; the single implementation, also called from compiled kernels."""
    if n <= t1:
        return 0.0
    if n <= t2:
        return c * (n - t1) / (t2 - t1)
    return c + (n - t2) / r


@njit(cache=True)
def phi_scalar(n: float, t1: float, t2: float, c: float, r: float) -> float:
    """Phi(n) = (1 + mu(n)) / n for one age (Eq. 4.11), for compiled kernels."""
    return (1.0 + mu_scalar(n, t1, t2, c, r)) / n


@vectorize(["float64(float64, float64, float64, float64, float64)"], cache=True)
def _mu_ufunc(n, t1, t2, c, r):
    return mu_scalar(n, t1, t2, c, r)


def learning_rate(n, schedule: AmnesicSchedule | None = None):
    """Phi(n) = (1 + mu(n)) / n, the age-scheduled learning rate (Eq. 4.11).

    Phi(1) = 1, so a unit's first update replaces its initial value; for large
    n, Phi(n) tends to 1/r (Eq. 3.18's third section).
    """
    ages = _ages(n)
    return (1.0 + amnesic_mu(ages, schedule)) / ages


def amnesic_weights(n, schedule: AmnesicSchedule | None = None):
    """(1 - Phi(n), Phi(n)): old-estimate and new-sample weights (Eq. 3.16-3.17).

    Eq. 3.17 writes them with time t = n + 1: alpha_1 = (t - 2 - mu)/(t - 1),
    alpha_2 = (1 + mu)/(t - 1).
    """
    phi = learning_rate(n, schedule)
    return 1.0 - phi, phi


def sample_weights(n: int, schedule: AmnesicSchedule | None = None) -> np.ndarray:
    """Omega: the weight of each of the first ``n`` samples in the age-n estimate (Eq. 4.15).

    The estimate after ``n`` updates ``w <- (1 - Phi(a)) w + Phi(a) u_a``
    (a = 1..n) equals ``sum_a Omega[a-1] u_a`` with
    ``Omega[a-1] = Phi(a) prod_{b=a+1..n} (1 - Phi(b))``.
    These are non-negative and sum to 1 (Eq. 4.16); the error coefficient of
    the estimate is ``sum(Omega**2)`` (Eq. 4.18), 1/n when mu = 0 (Eq. 4.19).
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    n = int(n)
    retention, phi = amnesic_weights(np.arange(1, n + 1), schedule)
    # Product of the retentions of all later updates, as a reversed cumulative product.
    later = np.append(np.cumprod(retention[::-1][:-1])[::-1], 1.0)
    return phi * later


@register
class AmnesicMeanCovariance:
    """Incremental amnesic mean and covariance of a vector stream (Eq. 2.2-2.3).

    ``mean <- (1 - Phi(n)) mean + Phi(n) x``;
    ``cov <- (1 - Phi(n)) cov + Phi(n) (x - mean)(x - mean)^T`` with the
    updated mean, as Eq. 2.3 writes it. ``n`` counts the samples seen so far,
    including the current one. The IHDR tree keeps one of these per
    x-cluster, in its low-dimensional MDF subspace.

    Parameters
    ----------
    n_features : int
    schedule : AmnesicSchedule, optional
        Defaults to ``AmnesicSchedule()``.
    covariance : bool, default True
        Also track the covariance matrix (n_features x n_features).

    Examples
    --------
    >>> acc = AmnesicMeanCovariance(2, schedule=AmnesicSchedule.plain())
    >>> acc.update(np.array([[0.0, 0.0], [2.0, 4.0]])).mean_
    array([1., 2.])
    """

    def __init__(self, n_features: int, schedule: AmnesicSchedule | None = None, covariance: bool = True):
        if not is_int(n_features) or n_features < 1:
            raise ValueError(f"n_features must be a positive integer, got {n_features!r}")
        self.n_features = int(n_features)
        self.schedule = schedule
        self.covariance = covariance
        self.n_samples_seen_ = 0
        self.mean_ = np.zeros(self.n_features)
        self.covariance_ = np.zeros((self.n_features, self.n_features)) if covariance else None

    def get_params(self, deep: bool = False) -> dict:
        return {"n_features": self.n_features, "schedule": self.schedule, "covariance": self.covariance}

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the estimates fit them (:func:`cortexdev.io.load`).

        Checks: ``n_features`` a positive int, ``covariance`` a bool,
        ``schedule``; ``n_samples_seen_`` an int >= 0, ``mean_`` (n_features,)
        and ``covariance_`` (n_features, n_features), or None without
        ``covariance``, finite float64.
        """
        d = check_int("n_features", self.n_features, low=1)
        if not isinstance(self.covariance, (bool, np.bool_)):
            raise TypeError(f"covariance must be a bool, got {type(self.covariance).__name__}")
        check_schedule(self.schedule)
        check_int("n_samples_seen_", getattr(self, "n_samples_seen_", None))
        check_array("mean_", getattr(self, "mean_", None), np.float64, (d,))
        if self.covariance:
            check_array("covariance_", getattr(self, "covariance_", None), np.float64, (d, d))
        elif getattr(self, "covariance_", None) is not None:
            raise ValueError(f"covariance_ must be None (covariance=False), got {type(self.covariance_).__name__}")

    def update(self, X) -> "AmnesicMeanCovariance":
        """Fold in the rows of ``X`` (shape (n_samples, n_features) or (n_features,)) in order.

        X must be a non-empty batch of finite numbers with every |value| <= 1e75
        (``cortexdev._checks.MAX_MAGNITUDE``); a rejected call changes nothing.
        """
        check_schedule(self.schedule)
        X = check_numeric("X", X).astype(np.float64, copy=False)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(f"expected samples with {self.n_features} features, got an array of shape {X.shape}")
        if not len(X):
            raise ValueError("X is an empty batch (0 samples)")
        check_finite_scale("X", X)
        ages = self.n_samples_seen_ + np.arange(1, len(X) + 1)
        retention, phi = amnesic_weights(ages, self.schedule)
        for x, keep, rate in zip(X, retention, phi):
            self.mean_ = keep * self.mean_ + rate * x
            if self.covariance_ is not None:
                d = x - self.mean_
                self.covariance_ = keep * self.covariance_ + rate * np.outer(d, d)
        self.n_samples_seen_ += len(X)
        return self


DEFAULT_SCHEDULE = AmnesicSchedule()

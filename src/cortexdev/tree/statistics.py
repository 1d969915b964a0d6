"""Node statistics of an IHDR tree: paired x/y-clusters in an MDF subspace (§2.4.1).

A node holds k <= q x-clusters, each paired with one y-cluster. A sample
(x, y) pulls the y-cluster nearest y (Euclidean in output space) and updates
the paired x-cluster's amnesic mean (Eq. 2.2) and covariance (Eq. 2.3), with
the learning rate Phi(n) of :mod:`cortexdev.plasticity` at the cluster's
sample count n. The most discriminating feature (MDF) subspace is the affine
span of the k x-centroids: ``m = rank <= k - 1`` orthonormal directions
``B`` (m x d) through their mean ``c`` (the centre). Covariances are kept in
that subspace only, as (k, m, m) arrays; the input dimension d appears only in
the centroids and in ``B``. When a centroid moves, ``B`` changes and every
covariance is carried into the new subspace, ``Gamma <- R Gamma R^T`` with
``R = B_new B_old^T``, before the sample's own term is added.

Size-dependent negative log-likelihood (SDNLL)
----------------------------------------------
The routing distance of x to cluster i moves from Euclidean to Mahalanobis to
Gaussian as the clusters fill (Weng & Hwang 2007, IHDR). With z = B (x - c),
zbar_i = B (c_i - c), n_i the cluster's sample count, n = sum n_i,
p = m (m + 1) / 2 (parameters of an m x m covariance) and n_s the parameter
``euclidean_samples``:

======================  =====================================================
pooled covariance       S_w = sum_i (n_i / n) Gamma_i
Euclidean scale         rho^2 = tr(S_w) / m + 1e-6 s^2 + 1e-12, with
                        s^2 = mean_i |zbar_i|^2 / m (a floor that keeps W
                        positive definite before any spread is seen)
evidence weights        b_e = n_s;  b_m = min(max(n - k, 0) / p, n_s);
                        b_g,i = max(n_i - 1, 0) / p
matrix                  W_i = (b_e rho^2 I + b_m S_w + b_g,i Gamma_i)
                        / (b_e + b_m + b_g,i)
distance                d_i(x) = 1/2 (z - zbar_i)^T W_i^-1 (z - zbar_i)
                        + 1/2 ln det W_i
======================  =====================================================

With few samples W_i is rho^2 I for every cluster and d_i ranks clusters by
Euclidean distance; as the node fills, the pooled (Mahalanobis) term grows to
the weight of the Euclidean one (b_m is capped at n_s); a cluster with many
samples is dominated by its own covariance (Gaussian likelihood, b_g grows
without bound). Within the subspace only: the component of x orthogonal to
the MDF subspace is the same for every cluster, so it cannot change the
Euclidean ranking.
"""

from __future__ import annotations

import numbers

import numpy as np
from numba import njit

from cortexdev._checks import check_array, check_int, check_schedule, has_state, is_int
from cortexdev.io import register
from cortexdev.plasticity import DEFAULT_SCHEDULE, AmnesicSchedule, phi_scalar

__all__ = ["NodeStatistics", "mdf_basis", "assign_y_clusters", "sdnll_one"]

_Y_TOLERANCE = 1e-9  # outputs closer than this (relative) are the same y-cluster


def mdf_basis(x_means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre, B): the mean of the centroids and an orthonormal basis (m, d) of their span.

    ``B = Lambda^-1/2 V^T D`` from the eigendecomposition of the Gram matrix of
    ``D = c_1..c_{k-1} - c_0``; it costs O(k^2 d), and directions with
    vanishing eigenvalues (coincident centroids) are dropped, so m <= k - 1.
    """
    k, d = x_means.shape
    if k < 2:
        return (x_means[0].copy() if k else np.zeros(d)), np.zeros((0, d))
    centre = x_means.mean(axis=0)
    D = x_means[1:] - x_means[0]
    values, vectors = np.linalg.eigh(D @ D.T)
    keep = values > 1e-10 * max(values[-1], 0.0) if values[-1] > 0 else np.zeros(len(values), bool)
    return centre, (vectors[:, keep] / np.sqrt(values[keep])).T @ D


@njit(cache=True)
def sdnll_one(z, m, mean, precision, log_det):
    """1/2 (z - mean)^T W^-1 (z - mean) + 1/2 ln det W over the first m coordinates (module docstring)."""
    quadratic = 0.0
    for a in range(m):
        da = z[a] - mean[a]
        row = 0.0
        for b in range(m):
            row += precision[a, b] * (z[b] - mean[b])
        quadratic += da * row
    return 0.5 * quadratic + 0.5 * log_det


@njit(cache=True)
def _sdnll_rows(Z, means, precisions, log_dets):
    n, m = Z.shape
    out = np.empty((n, len(log_dets)))
    for i in range(n):
        for c in range(len(log_dets)):
            out[i, c] = sdnll_one(Z[i], m, means[c], precisions[c], log_dets[c])
    return out


@njit(cache=True)
def _y_choice(means, k, y, q, tolerance, ties):
    """The y-cluster a sample joins: -1 for a new one (k < q and y far from all), else the nearest.

    ``ties[:n_ties]`` receives every cluster within ``tolerance`` of the
    nearest distance, for a caller that breaks ties by the x-distance.
    """
    best = np.inf
    distances = np.empty(k)
    for j in range(k):
        distances[j] = np.sqrt(np.sum((means[j] - y) ** 2))
        best = min(best, distances[j])
    if k < q and (k == 0 or best > tolerance):
        return -1, 0
    n_ties = 0
    for j in range(k):
        if distances[j] <= best + tolerance:
            ties[n_ties] = j
            n_ties += 1
    return ties[0], n_ties


@njit(cache=True)
def _assign_y_clusters(Y, q, tolerance, t1, t2, c, r):
    n, dy = Y.shape
    means = np.zeros((q, dy))
    counts = np.zeros(q)
    labels = np.empty(n, np.int64)
    ties = np.empty(q, np.int64)
    k = 0
    for t in range(n):
        j, _ = _y_choice(means, k, Y[t], q, tolerance, ties)
        if j < 0:
            j = k
            k += 1
        counts[j] += 1.0
        means[j] += phi_scalar(counts[j], t1, t2, c, r) * (Y[t] - means[j])
        labels[t] = j
    return labels


def _tolerance(Y: np.ndarray) -> float:
    return _Y_TOLERANCE * (1.0 + (float(np.max(np.abs(Y))) if Y.size else 0.0))


def assign_y_clusters(Y: np.ndarray, q: int, schedule: AmnesicSchedule | None = None) -> np.ndarray:
    """Replay the y-cluster rule of :meth:`NodeStatistics.update` over the rows of Y, in order.

    Returns the cluster of each row (0..k-1, each used). Ties between equally
    near y-clusters go to the first (the replay sees no x).
    """
    s = schedule or DEFAULT_SCHEDULE
    Y = np.ascontiguousarray(Y, dtype=np.float64)
    return _assign_y_clusters(Y, int(q), _tolerance(Y), float(s.t1), float(s.t2), float(s.c), float(s.r))


@register
class NodeStatistics:
    """The x-clusters, y-clusters and MDF-subspace covariances of one node (Eq. 2.2-2.3).

    Parameters
    ----------
    n_clusters : int
        q, the most x-clusters (and y-clusters) the node holds.
    euclidean_samples : float
        n_s of the SDNLL (module docstring): the evidence, in samples per
        covariance parameter, that the Euclidean prior is worth.
    schedule : AmnesicSchedule or None
        Amnesic schedule of the means and covariances; None is the default.

    Attributes
    ----------
    x_means_ : ndarray (k, d)
        x-cluster centroids c_i.
    y_means_ : ndarray (k, d_y)
        Paired y-cluster centroids.
    counts_ : ndarray (k,)
        Samples per cluster (its age n_i).
    centre_ : ndarray (d,)
    basis_ : ndarray (m, d)
        Orthonormal MDF basis, m <= k - 1.
    covariances_ : ndarray (k, m, m)
        Amnesic covariances in MDF coordinates.
    """

    def __init__(self, n_clusters: int = 6, euclidean_samples: float = 5.0, schedule: AmnesicSchedule | None = None):
        self.n_clusters = n_clusters
        self.euclidean_samples = euclidean_samples
        self.schedule = schedule

    def get_params(self, deep: bool = False) -> dict:
        return {"n_clusters": self.n_clusters, "euclidean_samples": self.euclidean_samples, "schedule": self.schedule}

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the clusters fit them and each other (:func:`cortexdev.io.load`).

        Checks: ``n_clusters`` (q) a positive int, ``euclidean_samples``
        finite and > 0, ``schedule``; once set, k <= q clusters with
        ``x_means_`` (k, d), ``y_means_`` (k, d_y), ``counts_`` (k,) >= 1,
        ``centre_`` (d,), ``basis_`` (m, d) with m <= max(k - 1, 0) and
        ``covariances_`` (k, m, m); ``stale_`` a bool and, when it is False,
        ``projected_means_`` (k, m), ``precisions_`` (k, m, m) and
        ``log_dets_`` (k,). All finite float64; the tree checks d and d_y.
        """
        q = check_int("n_clusters", self.n_clusters, low=1)
        n_s = self.euclidean_samples
        if isinstance(n_s, bool) or not isinstance(n_s, numbers.Real) or not 0 < n_s < np.inf:
            raise ValueError(f"euclidean_samples must be a finite number > 0, got {n_s!r}")
        check_schedule(self.schedule)
        names = ("x_means_", "y_means_", "counts_", "centre_", "basis_", "covariances_", "stale_")
        if not has_state(self, names, "the statistics"):
            return
        state = vars(self)
        k, d = check_array("x_means_", self.x_means_, np.float64, (None, None)).shape
        if k > q:
            raise ValueError(f"x_means_ holds {k} clusters, more than n_clusters={q}")
        check_array("y_means_", self.y_means_, np.float64, (k, None))
        check_array("counts_", self.counts_, np.float64, (k,), low=1.0)
        check_array("centre_", self.centre_, np.float64, (d,))
        m = len(check_array("basis_", self.basis_, np.float64, (None, d)))
        if m > max(k - 1, 0):
            raise ValueError(f"basis_ has {m} directions, more than the {max(k - 1, 0)} that {k} centroids span")
        check_array("covariances_", self.covariances_, np.float64, (k, m, m))
        if not isinstance(self.stale_, (bool, np.bool_)):
            raise ValueError(f"stale_ must be a bool, got {self.stale_!r}")
        if not self.stale_:
            check_array("projected_means_", state.get("projected_means_"), np.float64, (k, m))
            check_array("precisions_", state.get("precisions_"), np.float64, (k, m, m))
            check_array("log_dets_", state.get("log_dets_"), np.float64, (k,))

    def _like(self) -> "NodeStatistics":
        return NodeStatistics(**self.get_params())

    # ---- construction ---------------------------------------------------------------------------

    def empty(self, n_features: int, n_outputs: int) -> "NodeStatistics":
        """Set no clusters yet; the first :meth:`update` creates one. Returns self."""
        self._set(np.zeros((0, n_features)), np.zeros((0, n_outputs)), np.zeros(0), np.zeros((0, 0, 0)))
        return self

    def seeded(self, X: np.ndarray, Y: np.ndarray, groups: np.ndarray) -> "NodeStatistics":
        """New statistics of the same parameters with one cluster per group of rows (labels 0..k-1).

        Means are the group means, counts the group sizes, covariances the
        group scatter in the MDF subspace of the new centroids (each row counts
        as one sample): the batch counterpart of k runs of :meth:`update`,
        used when prototypes are redistributed or a node is balanced.
        """
        k = int(groups.max()) + 1
        member = np.zeros((k, len(X)))
        member[groups, np.arange(len(X))] = 1.0
        counts = member.sum(axis=1)
        x_means = (member @ X) / counts[:, None]
        y_means = (member @ Y) / counts[:, None]
        centre, basis = mdf_basis(x_means)
        residual = X @ basis.T - (x_means @ basis.T)[groups]
        covariances = np.zeros((k, len(basis), len(basis)))
        for cluster in range(k):
            r = residual[groups == cluster]
            covariances[cluster] = r.T @ r / counts[cluster]
        new = self._like()
        new._set(x_means, y_means, counts, covariances, centre, basis)
        return new

    def subset(self, keep: np.ndarray) -> "NodeStatistics":
        """New statistics with only the clusters ``keep``; covariances projected into the smaller subspace."""
        new = self._like()
        x_means = self.x_means_[keep]
        centre, basis = mdf_basis(x_means)
        R = basis @ self.basis_.T
        new._set(x_means, self.y_means_[keep], self.counts_[keep], R @ self.covariances_[keep] @ R.T, centre, basis)
        return new

    def _set(self, x_means, y_means, counts, covariances, centre=None, basis=None) -> None:
        if centre is None:
            centre, basis = mdf_basis(x_means)
        self.x_means_, self.y_means_, self.counts_ = x_means, y_means, counts
        self.centre_, self.basis_, self.covariances_ = centre, basis, covariances
        self.stale_ = True

    @property
    def n_clusters_(self) -> int:
        return len(self.counts_)

    # ---- Eq. 2.2-2.3 ------------------------------------------------------------------------------

    def update(self, x: np.ndarray, y: np.ndarray) -> int:
        """Fold one sample in: pull the y-cluster nearest y, update its x-cluster (Eq. 2.2-2.3).

        A new cluster starts at (x, y) when fewer than q exist and y differs
        from every y-centroid. Equally near y-clusters (several x-clusters of
        one class, after balancing) are told apart by the SDNLL of x
        (§2.4.3 Update-node 1b). Returns the updated cluster's index.
        """
        k = self.n_clusters_
        s = self.schedule or DEFAULT_SCHEDULE
        ties = np.empty(max(k, 1), np.int64)
        j, n_ties = _y_choice(self.y_means_, k, y, int(self.n_clusters), _tolerance(self.y_means_), ties)
        old_basis = self.basis_
        if j < 0:
            j = k
            self.x_means_ = np.vstack([self.x_means_, x])
            self.y_means_ = np.vstack([self.y_means_, y])
            self.counts_ = np.append(self.counts_, 1.0)
            m = len(old_basis)
            grown = np.zeros((k + 1, m, m))
            grown[:k] = self.covariances_
            self.covariances_ = grown
        else:
            if n_ties > 1:
                j = int(ties[np.argmin(self.distances(x[None, :])[0, ties[:n_ties]])])
            self.counts_[j] += 1.0
            rate = phi_scalar(self.counts_[j], float(s.t1), float(s.t2), float(s.c), float(s.r))
            self.y_means_[j] += rate * (y - self.y_means_[j])
            self.x_means_[j] += rate * (x - self.x_means_[j])
        self.centre_, self.basis_ = mdf_basis(self.x_means_)
        R = self.basis_ @ old_basis.T
        self.covariances_ = R @ self.covariances_ @ R.T
        if self.counts_[j] > 1:
            u = self.basis_ @ (x - self.x_means_[j])
            self.covariances_[j] = (1.0 - rate) * self.covariances_[j] + rate * np.outer(u, u)
        self.stale_ = True
        return j

    # ---- SDNLL ------------------------------------------------------------------------------------

    def refresh(self) -> None:
        """Recompute the SDNLL matrices W_i^-1, ln det W_i and the projected centroids if stale."""
        if not self.stale_:
            return
        k, m = len(self.counts_), len(self.basis_)
        self.projected_means_ = (self.x_means_ - self.centre_) @ self.basis_.T
        if m == 0:
            self.precisions_, self.log_dets_ = np.zeros((k, 0, 0)), np.zeros(k)
            self.stale_ = False
            return
        n = self.counts_.sum()
        p = m * (m + 1) / 2
        pooled = np.tensordot(self.counts_ / n, self.covariances_, axes=1)
        spread = np.mean(np.sum(self.projected_means_**2, axis=1)) / m
        rho2 = np.trace(pooled) / m + 1e-6 * spread + 1e-12
        n_s = float(self.euclidean_samples)
        b_m = min(max(n - k, 0.0) / p, n_s)
        b_g = np.maximum(self.counts_ - 1.0, 0.0) / p
        total = n_s + b_m + b_g
        W = (n_s * rho2 * np.eye(m) + b_m * pooled)[None] + b_g[:, None, None] * self.covariances_
        W /= total[:, None, None]
        self.precisions_ = np.linalg.inv(W)
        self.log_dets_ = np.linalg.slogdet(W)[1]
        self.stale_ = False

    def distances(self, X: np.ndarray) -> np.ndarray:
        """SDNLL of each row of X (n, d) to each cluster: (n, k). See the module docstring."""
        self.refresh()
        Z = X @ self.basis_.T - self.centre_ @ self.basis_.T
        return _sdnll_rows(np.ascontiguousarray(Z), self.projected_means_, self.precisions_, self.log_dets_)


def check_tree_params(n_clusters, capacity, merge_threshold, euclidean_samples, schedule) -> None:
    """Raise TypeError/ValueError for a bad tree hyperparameter, naming it and what came."""
    for name, value, low in (("n_clusters", n_clusters, 1), ("capacity", capacity, 2)):
        if not is_int(value):
            raise TypeError(f"{name} must be an int, got {type(value).__name__}")
        if value < low:
            raise ValueError(f"{name} must be >= {low}, got {value}")
    for name, value in (("merge_threshold", merge_threshold), ("euclidean_samples", euclidean_samples)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {value}")
    if euclidean_samples <= 0:
        raise ValueError(f"euclidean_samples must be > 0, got {euclidean_samples}")
    check_schedule(schedule)

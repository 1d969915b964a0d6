"""Local balance of an LBIHDR leaf (§2.4.2, Eq. 2.5-2.7; §2.4.3 Balance-node).

IHDR gives a node as many x-clusters as it has y-clusters, so with two
classes its MDF subspace is one line through the two class means (Eq. 2.4),
which may not separate them (Fig. 2.4). Balancing allots the q x-clusters to
the classes in proportion to their prototype counts, at least one each, and
forms each class's clusters with k-means, so the subspace has up to q - 1
dimensions (Fig. 2.5). With at least as many classes as clusters (q <= c),
and for regression, the clusters are k-means clusters of the outputs
(y-space clustering, Balance-node step 1).

The k-means runs are spread over successive updates, one per update (time
smoothing, §2.4.2); :class:`cortexdev.tree.node.Node` keeps the job's state.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning

__all__ = ["balanced_allotment", "plan", "kmeans_groups", "Y_SPACE"]

Y_SPACE = -1
"""Task label of a y-space clustering (instead of a class)."""


def balanced_allotment(class_counts, n_clusters: int) -> np.ndarray:
    """x-clusters per class, Eq. 2.5-2.7: ``max(1, floor(q N_i / N_t))`` for present classes, else 0.

    Eq. 2.7's "at least one" can push the total past q (q=3, counts 98, 1, 1
    gives 2 + 1 + 1); the largest allotments then give one back each until
    the total is q, never below 1.

    >>> balanced_allotment([50, 30, 20], 6).tolist()
    [3, 1, 1]
    >>> balanced_allotment([98, 1, 1], 3).tolist()
    [1, 1, 1]
    """
    counts = np.asarray(class_counts, dtype=np.float64)
    share = n_clusters * counts / counts.sum()  # Eq. 2.5
    allotted = np.where(share > 0, np.maximum(1, np.floor(share)), 0).astype(np.int64)  # Eq. 2.6-2.7
    while allotted.sum() > n_clusters and allotted.max() > 1:
        allotted[np.argmax(allotted)] -= 1
    return allotted


def plan(Y: np.ndarray, classification: bool, n_clusters: int) -> tuple[np.ndarray, np.ndarray]:
    """(first groups, tasks) of a balance job over prototypes with outputs Y.

    ``groups`` has one entry per prototype: its final cluster for classes
    allotted one cluster, -1 where a k-means task will decide. ``tasks`` is an
    (n_tasks, 2) int array of (class or Y_SPACE, clusters to form), classes in
    increasing order of prototype count (Balance-node step 2).
    """
    groups = np.full(len(Y), -1, dtype=np.int64)
    if classification:
        labels = np.argmax(Y, axis=1)
        present, counts = np.unique(labels, return_counts=True)
        if n_clusters > len(present):
            allotted = balanced_allotment(counts, n_clusters)
            tasks = []
            for label, k in sorted(zip(present, allotted), key=lambda pair: np.sum(labels == pair[0])):
                if k == 1:
                    groups[labels == label] = groups.max() + 1
                else:
                    tasks.append((int(label), int(k)))
            return groups, np.array(tasks, dtype=np.int64).reshape(-1, 2)
    return groups, np.array([[Y_SPACE, n_clusters]], dtype=np.int64)


def kmeans_groups(points: np.ndarray, n_clusters: int, seed: int, max_points: int) -> np.ndarray:
    """scikit-learn k-means labels of ``points``, renumbered 0..k-1 over the clusters that are used.

    At most ``max_points`` rows (a seeded random subset) are clustered; the
    others join their nearest centre. That bounds one balance step's cost
    when a leaf starts out holding many prototypes of one class. k-means
    runs in float32, which halves its time; the statistics are then built
    from the groups in float64.
    """
    n_clusters = min(int(n_clusters), len(points))
    if n_clusters <= 1:
        return np.zeros(len(points), dtype=np.int64)
    peak = np.max(np.abs(points))
    if peak > 1e15:
        # k-means squares the points in float32 (largest 3.4e38); its labels do not change with the scale.
        points = points / peak
    points = points.astype(np.float32)
    sample = points
    if len(points) > max_points:
        sample = points[np.sort(np.random.default_rng(seed).choice(len(points), max_points, replace=False))]
    with warnings.catch_warnings():
        # Fewer distinct points than clusters: k-means says so, and fewer groups is the right answer.
        warnings.simplefilter("ignore", ConvergenceWarning)
        kmeans = KMeans(n_clusters=min(n_clusters, len(sample)), n_init=1, random_state=seed).fit(sample)
    labels = kmeans.labels_ if sample is points else kmeans.predict(points)
    return np.unique(labels, return_inverse=True)[1].astype(np.int64)

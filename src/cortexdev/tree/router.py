"""A flat, compiled copy of the frozen routing statistics of a tree's internal nodes.

Retrieval walks one node per level; in Python each level costs tens of small
numpy calls, more than the arithmetic (m <= q - 1 projections and q SDNLLs).
:class:`Router` keeps every internal node's MDF basis, projected centroids,
SDNLL precisions and log-determinants in stacked arrays (padded to q - 1
dimensions), so that one compiled loop routes a whole batch through the
k-best search. Internal nodes are frozen, so the copy only grows, at spawns.
It is derived state: never saved, rebuilt from the nodes when missing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cortexdev.tree.statistics import NodeStatistics, sdnll_one

__all__ = ["Router"]


@njit(cache=True)
def _route(X, n_active, is_leaf, basis_start, basis_rows, cluster_start, cluster_count,
           basis, centre_projection, means, precisions, log_dets, children, out):
    """k-best search of every row of X; ``out[i, :]`` receives its leaves (-1 where fewer)."""
    width = means.shape[1]
    max_clusters = width + 1
    z = np.zeros(width)
    beam_node = np.empty(n_active, np.int64)
    beam_score = np.empty(n_active)
    node = np.empty(n_active * max_clusters, np.int64)
    score = np.empty(n_active * max_clusters)
    for s in range(X.shape[0]):
        beam_node[0], beam_score[0], size = 0, 0.0, 1
        while True:
            n_candidates = 0
            expanded = False
            for b in range(size):
                j = beam_node[b]
                if is_leaf[j]:
                    node[n_candidates], score[n_candidates] = j, beam_score[b]
                    n_candidates += 1
                    continue
                expanded = True
                m = basis_rows[j]
                first = basis_start[j]
                if m:
                    z[:m] = np.dot(basis[first : first + m], X[s]) - centre_projection[first : first + m]
                first_candidate = n_candidates
                nearest = np.inf
                for c in range(cluster_start[j], cluster_start[j] + cluster_count[j]):
                    node[n_candidates] = children[c]
                    score[n_candidates] = sdnll_one(z, m, means[c], precisions[c], log_dets[c])
                    nearest = min(nearest, score[n_candidates])
                    n_candidates += 1
                # A path's score is the sum of its SDNLL excesses over the best child of each node
                # passed: log-likelihood ratios, comparable between nodes whose SDNLLs are not.
                for i in range(first_candidate, n_candidates):
                    score[i] += beam_score[b] - nearest
            if not expanded:
                break
            size = min(n_active, n_candidates)
            for b in range(size):  # partial selection sort: the beam is small
                best = b
                for i in range(b + 1, n_candidates):
                    if score[i] < score[best]:
                        best = i
                node[b], node[best] = node[best], node[b]
                score[b], score[best] = score[best], score[b]
                beam_node[b], beam_score[b] = node[b], score[b]
        out[s, :size] = beam_node[:size]
        out[s, size:] = -1
    return out


def _grown(array: np.ndarray, needed: int) -> np.ndarray:
    if needed <= len(array):
        return array
    grown = np.zeros((max(needed, 2 * len(array)), *array.shape[1:]), dtype=array.dtype)
    grown[: len(array)] = array
    return grown


class Router:
    """Stacked routing statistics of the internal nodes of one tree.

    Parameters
    ----------
    n_features : int
    n_clusters : int
        q; subspaces are padded to q - 1 dimensions.
    """

    def __init__(self, n_features: int, n_clusters: int):
        width = n_clusters - 1
        self.n_nodes = 0
        self.n_rows = 0
        self.n_cluster_rows = 0
        self.is_leaf = np.ones(16, dtype=np.bool_)
        self.basis_start = np.zeros(16, dtype=np.int64)
        self.basis_rows = np.zeros(16, dtype=np.int64)
        self.cluster_start = np.zeros(16, dtype=np.int64)
        self.cluster_count = np.zeros(16, dtype=np.int64)
        self.basis = np.zeros((16, n_features))
        self.centre_projection = np.zeros(16)
        self.means = np.zeros((16, width))
        self.precisions = np.zeros((16, width, width))
        self.log_dets = np.zeros(16)
        self.children = np.zeros(16, dtype=np.int64)

    @classmethod
    def from_nodes(cls, nodes, n_features: int, n_clusters: int) -> "Router":
        router = cls(n_features, n_clusters)
        router.add_leaves(len(nodes))
        for index, node in enumerate(nodes):
            if not node.is_leaf:
                router.freeze(index, node.stats_, node.children_)
        return router

    def add_leaves(self, count: int) -> None:
        """Make room for ``count`` more nodes, leaves for now."""
        self.n_nodes += count
        for name in ("is_leaf", "basis_start", "basis_rows", "cluster_start", "cluster_count"):
            setattr(self, name, _grown(getattr(self, name), self.n_nodes))
        self.is_leaf[self.n_nodes - count : self.n_nodes] = True

    def freeze(self, index: int, stats: NodeStatistics, children: np.ndarray) -> None:
        """Node ``index`` routes from now on with ``stats`` to ``children``."""
        stats.refresh()
        m, k = len(stats.basis_), stats.n_clusters_
        rows = slice(self.n_rows, self.n_rows + m)
        clusters = slice(self.n_cluster_rows, self.n_cluster_rows + k)
        self.basis = _grown(self.basis, rows.stop)
        self.centre_projection = _grown(self.centre_projection, rows.stop)
        for name in ("means", "precisions", "log_dets", "children"):
            setattr(self, name, _grown(getattr(self, name), clusters.stop))
        self.basis[rows] = stats.basis_
        self.centre_projection[rows] = stats.basis_ @ stats.centre_
        self.means[clusters, :m] = stats.projected_means_
        self.precisions[clusters, :m, :m] = stats.precisions_
        self.log_dets[clusters] = stats.log_dets_
        self.children[clusters] = children
        self.is_leaf[index] = False
        self.basis_start[index], self.basis_rows[index] = rows.start, m
        self.cluster_start[index], self.cluster_count[index] = clusters.start, k
        self.n_rows, self.n_cluster_rows = rows.stop, clusters.stop

    def route(self, X: np.ndarray, n_active: int) -> np.ndarray:
        """Leaves of the k-best search of each row of X: (n, n_active) node indices, -1 padded."""
        out = np.empty((len(X), n_active), dtype=np.int64)
        return _route(np.ascontiguousarray(X), int(n_active), self.is_leaf, self.basis_start, self.basis_rows,
                      self.cluster_start, self.cluster_count, self.basis, self.centre_projection, self.means,
                      self.precisions, self.log_dets, self.children, out)

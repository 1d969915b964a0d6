"""One node of an (LB)IHDR tree: a leaf's primitive prototypes, or an internal node's routing statistics."""

from __future__ import annotations

import numpy as np

from cortexdev.io import register
from cortexdev.plasticity import DEFAULT_SCHEDULE, AmnesicSchedule, phi_scalar
from cortexdev.tree.balance import Y_SPACE, kmeans_groups, plan
from cortexdev.tree.statistics import NodeStatistics

__all__ = ["Node"]


@register
class Node:
    """A node of the tree. Build leaves with :meth:`leaf`; :meth:`freeze` turns a leaf internal.

    Attributes
    ----------
    depth_ : int
        Root is 0.
    children_ : ndarray of int64 (k,)
        Index (in the tree's node list) of the child of each x-cluster; empty for a leaf.
    stats_ : NodeStatistics or None
        An IHDR leaf's live statistics, updated by every sample that reaches
        it (None in an LBIHDR leaf, which builds ``balance_stats_`` instead);
        an internal node's statistics, frozen when it spawned (§2.4.3 step 7),
        which route samples to its children.
    x_, y_, ids_, ages_, sqnorms_ : ndarrays with ``size_`` used rows
        A leaf's primitive prototypes (x^, y^) (§2.4.3 step 4), their stable
        ids, how many samples each has averaged, and |x^|^2. The buffers
        grow by doubling; rows past ``size_`` are zero.
    split_at_ : int
        Prototype count at which the leaf next tries to spawn children.
    balance_state_ : str
        LBIHDR only: "idle", "clustering" (k-means tasks left), "building"
        (new statistics to build) or "ready" (new statistics are updated
        incrementally beside the live ones, until maturity).
    balance_groups_, balance_tasks_, balance_stats_ :
        The balance job: the new cluster of each prototype present when it
        started (-1 while undecided), the k-means tasks left (class or -1 for
        y-space, clusters to form), the new statistics once built.
    """

    def get_params(self, deep: bool = False) -> dict:
        return {}

    @classmethod
    def leaf(cls, depth, X, Y, ids, ages, stats, split_at) -> "Node":
        node = cls()
        node.depth_ = int(depth)
        node.children_ = np.zeros(0, dtype=np.int64)
        node.stats_ = stats
        capacity = max(16, 2 * len(X))
        node.x_ = np.zeros((capacity, X.shape[1]))
        node.y_ = np.zeros((capacity, Y.shape[1]))
        node.ids_ = np.zeros(capacity, dtype=np.int64)
        node.ages_ = np.zeros(capacity, dtype=np.int64)
        node.sqnorms_ = np.zeros(capacity)
        n = len(X)
        node.x_[:n], node.y_[:n], node.ids_[:n], node.ages_[:n] = X, Y, ids, ages
        node.sqnorms_[:n] = np.einsum("ij,ij->i", X, X)
        node.size_ = n
        node.split_at_ = int(split_at)
        node._reset_balance()
        return node

    def _reset_balance(self) -> None:
        self.balance_state_ = "idle"
        self.balance_groups_ = np.zeros(0, dtype=np.int64)
        self.balance_tasks_ = np.zeros((0, 2), dtype=np.int64)
        self.balance_stats_ = None

    @property
    def is_leaf(self) -> bool:
        return len(self.children_) == 0

    def prototypes(self):
        """(x^, y^, ids, ages) of a leaf's prototypes, as views."""
        n = self.size_
        return self.x_[:n], self.y_[:n], self.ids_[:n], self.ages_[:n]

    # ---- §2.4.3 Update-tree steps 4-5 ---------------------------------------------------------------

    def nearest(self, x: np.ndarray) -> tuple[int, float]:
        """Row and Euclidean distance of the prototype nearest x (the leaf must not be empty)."""
        n = self.size_
        squared = self.sqnorms_[:n] - 2.0 * (self.x_[:n] @ x)
        row = int(np.argmin(squared))
        return row, float(np.linalg.norm(self.x_[row] - x))

    def add(self, x: np.ndarray, y: np.ndarray, prototype_id: int) -> None:
        """Keep (x, y) as a new prototype."""
        n = self.size_
        if n == len(self.x_):
            for name in ("x_", "y_", "ids_", "ages_", "sqnorms_"):
                old = getattr(self, name)
                grown = np.zeros((2 * len(old), *old.shape[1:]), dtype=old.dtype)
                grown[:n] = old
                setattr(self, name, grown)
        self.x_[n], self.y_[n], self.ids_[n], self.ages_[n] = x, y, prototype_id, 1
        self.sqnorms_[n] = x @ x
        self.size_ = n + 1

    def merge(self, row: int, x: np.ndarray, y: np.ndarray, schedule: AmnesicSchedule | None) -> None:
        """Incremental (amnesic) averaging of (x, y) into prototype ``row``."""
        s = schedule or DEFAULT_SCHEDULE
        self.ages_[row] += 1
        rate = phi_scalar(float(self.ages_[row]), float(s.t1), float(s.t2), float(s.c), float(s.r))
        self.x_[row] += rate * (x - self.x_[row])
        self.y_[row] += rate * (y - self.y_[row])
        self.sqnorms_[row] = self.x_[row] @ self.x_[row]

    def freeze(self, stats: NodeStatistics, children: np.ndarray) -> None:
        """Become internal: route with ``stats`` to ``children``; the prototypes have moved to them."""
        stats.refresh()
        self.stats_ = stats
        self.children_ = np.asarray(children, dtype=np.int64)
        d, dy = self.x_.shape[1], self.y_.shape[1]
        self.x_, self.y_ = np.zeros((0, d)), np.zeros((0, dy))
        self.ids_, self.ages_, self.sqnorms_ = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        self.size_ = 0
        self._reset_balance()

    # ---- LBIHDR balance job (§2.4.2 time smoothing) ------------------------------------------------

    def start_balance(self, classification: bool, n_clusters: int) -> None:
        """Plan the balance of the prototypes present now (Eq. 2.5-2.7); no clustering yet."""
        self.balance_groups_, self.balance_tasks_ = plan(self.prototypes()[1], classification, n_clusters)
        self.balance_state_ = "clustering" if len(self.balance_tasks_) else "building"

    def balance_step(self, template: NodeStatistics, seed: int, max_points: int) -> None:
        """One step of the balance job: one k-means task (on at most ``max_points`` rows), or building."""
        if self.balance_state_ == "clustering":
            (label, n_clusters), self.balance_tasks_ = self.balance_tasks_[0], self.balance_tasks_[1:]
            n = len(self.balance_groups_)
            if label == Y_SPACE:
                rows = np.arange(n)
                points = self.y_[:n]
            else:
                rows = np.flatnonzero(np.argmax(self.y_[:n], axis=1) == label)
                points = self.x_[rows]
            self.balance_groups_[rows] = self.balance_groups_.max() + 1 + kmeans_groups(points, n_clusters, seed, max_points)
            if not len(self.balance_tasks_):
                self.balance_state_ = "building"
        elif self.balance_state_ == "building":
            n = len(self.balance_groups_)
            groups = np.unique(self.balance_groups_, return_inverse=True)[1]
            stats = template.seeded(self.x_[:n], self.y_[:n], groups)
            # Prototypes kept while the job ran join the new statistics as samples.
            for row in range(n, self.size_):
                stats.update(self.x_[row], self.y_[row])
            self.balance_stats_ = stats
            self.balance_state_ = "ready"

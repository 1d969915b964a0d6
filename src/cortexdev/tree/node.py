"""One node of an (LB)IHDR tree: a leaf's primitive prototypes, or an internal node's routing statistics."""

from __future__ import annotations

import numpy as np

from cortexdev._checks import MAX_COUNT, check_array, check_int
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

    def _check_state(self) -> None:
        """ValueError unless the node's arrays fit each other (:func:`cortexdev.io.load`; the tree checks widths and indices).

        Checks: ``depth_`` an int >= 0; ``children_`` int64 (k,) >= 0;
        ``x_`` (c, d), ``y_`` (c, d_y), ``sqnorms_`` (c,) finite float64,
        ``ids_`` and ``ages_`` int64 (c,) >= 0 with ``size_`` in [0, c] used
        rows of age >= 1; ``split_at_`` an int >= 1. A leaf (k = 0) has
        c >= 1 rows to grow from and ``stats_`` None or NodeStatistics; an
        internal node has no prototypes, an idle balance job and
        NodeStatistics of k clusters. The balance job: a known
        ``balance_state_``, ``balance_groups_`` int64 (at most ``size_``,)
        >= -1 and ``balance_tasks_`` int64 (t, 2) of (class >= -1,
        clusters >= 1); "clustering" has a task and prototypes, "building"
        prototypes, "ready" NodeStatistics in ``balance_stats_``.
        """
        state = vars(self)
        names = ("depth_", "children_", "stats_", "x_", "y_", "ids_", "ages_", "sqnorms_", "size_", "split_at_",
                 "balance_state_", "balance_groups_", "balance_tasks_", "balance_stats_")
        missing = [name for name in names if name not in state]
        if missing:
            raise ValueError(f"the node lacks {', '.join(missing)}")
        check_int("depth_", self.depth_)
        k = len(check_array("children_", self.children_, np.int64, (None,), low=0, high=MAX_COUNT))
        c, _ = check_array("x_", self.x_, np.float64, (None, None)).shape
        check_array("y_", self.y_, np.float64, (c, None))
        check_array("sqnorms_", self.sqnorms_, np.float64, (c,))
        check_array("ids_", self.ids_, np.int64, (c,), low=0, high=MAX_COUNT)
        check_array("ages_", self.ages_, np.int64, (c,), low=0, high=MAX_COUNT)
        size = check_int("size_", self.size_, 0, c)
        check_array("ages_[:size_]", self.ages_[:size], np.int64, (size,), low=1)
        check_int("split_at_", self.split_at_, low=1)
        for name in ("stats_", "balance_stats_"):
            if state[name] is not None and not isinstance(state[name], NodeStatistics):
                raise ValueError(f"{name} must be NodeStatistics or None, got {type(state[name]).__name__}")
        if self.balance_state_ not in ("idle", "clustering", "building", "ready"):
            raise ValueError(f"balance_state_ must be 'idle', 'clustering', 'building' or 'ready', got {self.balance_state_!r}")
        groups = len(check_array("balance_groups_", self.balance_groups_, np.int64, (None,), low=-1, high=MAX_COUNT))
        if groups > size:
            raise ValueError(f"balance_groups_ has {groups} entries, more than the {size} prototypes")
        tasks = check_array("balance_tasks_", self.balance_tasks_, np.int64, (None, 2))
        check_array("balance_tasks_[:, 0]", tasks[:, 0], np.int64, (len(tasks),), low=-1, high=MAX_COUNT)
        check_array("balance_tasks_[:, 1]", tasks[:, 1], np.int64, (len(tasks),), low=1, high=MAX_COUNT)
        job = self.balance_state_
        if job in ("clustering", "building") and not groups or job == "clustering" and not len(tasks):
            raise ValueError(f"a {job!r} balance job needs prototypes{' and a task' if job == 'clustering' else ''}")
        if job == "ready" and self.balance_stats_ is None:
            raise ValueError("a 'ready' balance job needs its statistics in balance_stats_")
        if k:
            if c or job != "idle" or not isinstance(self.stats_, NodeStatistics) or self.stats_.n_clusters_ != k:
                raise ValueError(f"an internal node ({k} children) must hold no prototypes, an idle balance job and "
                                 f"statistics of {k} clusters")
        elif not c:
            raise ValueError("a leaf must have room for at least one prototype (x_ has 0 rows)")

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
            # A merge averages a prototype's outputs, so its class may change while the job runs; a row that
            # no task then took (group -1) must not become a cluster of its own (there would be q + 1):
            # like the prototypes kept while the job ran, it joins the new statistics as a sample.
            planned = np.flatnonzero(self.balance_groups_ >= 0)
            if not len(planned):  # every row changed class: one cluster of them all
                self.balance_groups_[:] = 0
                planned = np.arange(n)
            groups = np.unique(self.balance_groups_[planned], return_inverse=True)[1]
            stats = template.seeded(self.x_[planned], self.y_[planned], groups)
            for row in [*np.flatnonzero(self.balance_groups_ < 0).tolist(), *range(n, self.size_)]:
                stats.update(self.x_[row], self.y_[row])
            self.balance_stats_ = stats
            self.balance_state_ = "ready"

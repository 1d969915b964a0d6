"""The IHDR / LBIHDR tree: update-tree, spawning with redistribution, and k-best retrieval (§2.4.3).

Update-tree for a sample (x, y):

1. From the root, follow at every internal node the x-cluster of smallest
   SDNLL (:mod:`cortexdev.tree.statistics`) to a leaf. Internal nodes are
   frozen (step 7), so a prototype always lies where its x routes.
2. In the leaf, if the nearest prototype is closer than ``merge_threshold``,
   (x, y) updates it by incremental averaging, else (x, y) is kept as a new
   prototype with the next id (step 5). Ids are never reused or moved.
3. IHDR: (x, y) updates the leaf's statistics (Update-node, Eq. 2.2-2.3).
4. LBIHDR: from half maturity (``capacity // 2`` prototypes) the leaf runs a
   balance job, one step per update (Eq. 2.5-2.7 and one k-means, or building
   the new statistics); once built, the new statistics are updated by every
   sample (Eq. 2.2-2.3) until maturity (time smoothing, §2.4.2, step 6).
   Before that the leaf needs no statistics: it answers from its prototypes,
   and the old statistics it would keep in IHDR are the ones balancing
   replaces, so an LBIHDR leaf does not keep them.
5. At maturity (``capacity`` prototypes) the leaf spawns one child per
   x-cluster of its statistics (LBIHDR: the balanced ones), routes each
   prototype to a child by SDNLL and is frozen (step 7); an IHDR child's
   statistics are seeded from its prototypes by the y-cluster rule. Clusters that receive no prototype are
   dropped first; a leaf whose prototypes all route to one cluster (IHDR with
   a single y-cluster) cannot split and tries again ``capacity // 2``
   prototypes later.

Retrieval is IHDR's k-best search: the ``n_active`` paths of smallest score
are kept at each level (leaves reached early keep their place), and the
prototypes of the leaves reached are searched exhaustively. A path's score is
the sum, over the nodes it passes, of the SDNLL of the child it takes minus
the smallest SDNLL among that node's children (a log-likelihood ratio, 0 on
the greedy path): raw SDNLLs of different nodes are not comparable, since
each carries its own subspace's log-determinants. A sample whose leaves hold
fewer prototypes than it asks for is searched over every leaf or, with
``short_leaf="ancestor"``, over the leaves under the nearest ancestor that
hold enough.
"""

from __future__ import annotations

import numpy as np

from cortexdev._checks import check_int, check_learner
from cortexdev.io import register
from cortexdev.tree.node import Node
from cortexdev.tree.pixels import MAX_FEATURES, PixelStore
from cortexdev.tree.router import Router
from cortexdev.tree.statistics import NodeStatistics, assign_y_clusters, check_tree_params

__all__ = ["HDRTree", "SHORT_LEAF", "check_short_leaf"]

SHORT_LEAF = ("tree", "ancestor")
"""Where a query goes whose leaves hold fewer prototypes than it asks for (:meth:`HDRTree.search`'s ``short_leaf``)."""


@register
class HDRTree:
    """The tree behind the estimators of :mod:`cortexdev.tree.estimators`; samples are float64 rows.

    Parameters
    ----------
    n_features, n_outputs : int
        Input dimension d and output dimension d_y.
    n_clusters : int
        q: the most x-clusters per node, so the most children.
    capacity : int
        Prototypes at which a leaf matures and spawns.
    merge_threshold : float
        A sample closer than this to its leaf's nearest prototype updates it.
    euclidean_samples : float
        n_s of the SDNLL.
    schedule : AmnesicSchedule or None
        Amnesic schedule of the statistics and of prototype averaging.
    balanced : bool
        LBIHDR (local balance and time smoothing) instead of IHDR.
    classification : bool
        Outputs are class distributions (one-hot codes, averaged), so
        balancing counts prototypes per class.
    random_state : int
        Seeds the k-means runs.

    Attributes
    ----------
    nodes_ : list of Node
        Node 0 is the root; children follow their parents.
    n_prototypes_ : int
        Prototypes kept; their ids are 0 .. n_prototypes_ - 1.
    n_events_ : dict
        Counts of "balance_steps" and "redistributions" so far (timing studies mark them).
    """

    def __init__(self, n_features, n_outputs, n_clusters=6, capacity=200, merge_threshold=0.0, euclidean_samples=5.0,
                 schedule=None, balanced=False, classification=False, random_state=0):
        self.n_features = n_features
        self.n_outputs = n_outputs
        self.n_clusters = n_clusters
        self.capacity = capacity
        self.merge_threshold = merge_threshold
        self.euclidean_samples = euclidean_samples
        self.schedule = schedule
        self.balanced = balanced
        self.classification = classification
        self.random_state = random_state
        self._rng = np.random.default_rng(random_state)
        root = Node.leaf(0, np.zeros((0, n_features)), np.zeros((0, n_outputs)), np.zeros(0, np.int64),
                         np.zeros(0, np.int64), None if balanced else self._template().empty(n_features, n_outputs),
                         capacity)
        self.nodes_ = [root]
        self.n_prototypes_ = 0
        self.n_events_ = {"balance_steps": 0, "redistributions": 0}

    def get_params(self, deep: bool = False) -> dict:
        names = ("n_features", "n_outputs", "n_clusters", "capacity", "merge_threshold", "euclidean_samples",
                 "schedule", "balanced", "classification", "random_state")
        return {name: getattr(self, name) for name in names}

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the nodes form this tree (:func:`cortexdev.io.load`).

        Checks the parameters and: ``nodes_`` a non-empty list of Node, each
        node's children later in the list than it, one level deeper, and
        each node but the root (depth 0) the child of exactly one node;
        every node's prototypes ``n_features`` wide with ``n_outputs``
        outputs, and its statistics of q = ``n_clusters`` with centroids as
        wide, at most q - 1 MDF directions (the router pads to that), and
        with one cluster per child; an IHDR leaf's live statistics present;
        a balance task's class below ``n_outputs``; the leaves' prototype ids
        exactly 0 .. ``n_prototypes_`` - 1, once each; ``n_events_`` the two
        counts.
        """
        d = check_int("n_features", self.n_features, low=1)
        dy = check_int("n_outputs", self.n_outputs, low=1)
        check_tree_params(self.n_clusters, self.capacity, self.merge_threshold, self.euclidean_samples, self.schedule)
        for name in ("balanced", "classification"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        nodes = getattr(self, "nodes_", None)
        if type(nodes) is not list or not nodes:
            raise ValueError(f"nodes_ must be a non-empty list of nodes, got {type(nodes).__name__}")
        n_prototypes = check_int("n_prototypes_", getattr(self, "n_prototypes_", None))
        events = getattr(self, "n_events_", None)
        if type(events) is not dict or sorted(events) != ["balance_steps", "redistributions"]:
            raise ValueError(f"n_events_ must count 'balance_steps' and 'redistributions', got {events!r}")
        for name, count in events.items():
            check_int(f"n_events_[{name!r}]", count)
        q = self.n_clusters
        parent = np.full(len(nodes), -1)
        ids = []
        for i, node in enumerate(nodes):
            where = f"nodes_[{i}]"
            check_learner(where, node, Node)
            if node.x_.shape[1] != d or node.y_.shape[1] != dy:
                raise ValueError(f"{where} holds prototypes of shape {node.x_.shape[1:]} -> {node.y_.shape[1:]}, "
                                 f"expected ({d},) -> ({dy},)")
            for name in ("stats_", "balance_stats_"):
                stats = getattr(node, name)
                if stats is None:
                    continue
                shapes = (stats.n_clusters, stats.x_means_.shape[1], stats.y_means_.shape[1])
                if shapes != (q, d, dy) or len(stats.basis_) > q - 1:
                    raise ValueError(f"{where}.{name} has (n_clusters, d, d_y) = {shapes} and {len(stats.basis_)} MDF "
                                     f"directions, expected ({q}, {d}, {dy}) and at most {q - 1}")
            if len(node.balance_tasks_) and node.balance_tasks_[:, 0].max() >= dy:
                raise ValueError(f"{where}.balance_tasks_ names class {node.balance_tasks_[:, 0].max()}, "
                                 f"but there are {dy} outputs")
            for child in node.children_:
                if not i < child < len(nodes) or parent[child] >= 0:
                    raise ValueError(f"{where}.children_ holds {child}: children must be later nodes (of "
                                     f"{len(nodes)}), each the child of one node")
                parent[child] = i
                if nodes[child].depth_ != node.depth_ + 1:
                    raise ValueError(f"nodes_[{child}] has depth {nodes[child].depth_}, one below its parent's {node.depth_}")
            if node.is_leaf:
                if not self.balanced and node.stats_ is None:
                    raise ValueError(f"{where} is an IHDR leaf without its statistics (stats_ is None)")
                ids.append(node.ids_[: node.size_])
        orphans = np.flatnonzero(parent[1:] < 0) + 1
        if nodes[0].depth_ != 0 or len(orphans):
            raise ValueError(f"nodes_[0] must be the root (depth 0) and the ancestor of every node, got depth "
                             f"{nodes[0].depth_} and orphans {orphans[:5].tolist()}")
        ids = np.sort(np.concatenate(ids))
        if len(ids) != n_prototypes or not np.array_equal(ids, np.arange(len(ids))):
            raise ValueError(f"the leaves must hold prototype ids 0 .. n_prototypes_ - 1 = {n_prototypes - 1} once "
                             f"each, got {len(ids)} ids in [{ids[:1].tolist()}, {ids[-1:].tolist()}]")

    def _template(self) -> NodeStatistics:
        return NodeStatistics(self.n_clusters, self.euclidean_samples, self.schedule)

    @property
    def depth(self) -> int:
        """Edges from the root to the deepest leaf (0 for a root leaf)."""
        return max(node.depth_ for node in self.nodes_ if node.is_leaf)

    @property
    def router(self) -> Router:
        """The compiled copy of the routing statistics (derived state, rebuilt after loading)."""
        router = getattr(self, "_router", None)
        if router is None or router.n_nodes != len(self.nodes_):
            router = self._router = Router.from_nodes(self.nodes_, self.n_features, self.n_clusters)
        return router

    @property
    def pixels(self) -> PixelStore:
        """The 8-bit copy of every prototype, by id (derived state: built on first use, then kept by :meth:`learn`)."""
        store = getattr(self, "_pixels", None)
        if store is None or store.n_prototypes != self.n_prototypes_:
            leaves = [node for node in self.nodes_ if node.is_leaf]
            store = self._pixels = PixelStore.from_rows(
                np.concatenate([node.ids_[: node.size_] for node in leaves]),
                np.concatenate([node.x_[: node.size_] for node in leaves]), self.n_features)
        return store

    def _family(self) -> tuple[np.ndarray, list]:
        """(parent of each node, -1 for the root; the sorted leaf indices under each node) (derived state).

        Nodes are only ever appended, a leaf's children with it when it
        spawns, so both hold until the number of nodes changes.
        """
        family = getattr(self, "_family_cache", None)
        if family is None or family[0] != len(self.nodes_):
            parent = np.full(len(self.nodes_), -1, dtype=np.int64)
            under = [None] * len(self.nodes_)
            for j in range(len(self.nodes_) - 1, -1, -1):  # children come after their parents
                node = self.nodes_[j]
                if node.is_leaf:
                    under[j] = np.array([j], dtype=np.int64)
                else:
                    parent[node.children_] = j
                    under[j] = np.sort(np.concatenate([under[c] for c in node.children_]))
            family = self._family_cache = (len(self.nodes_), parent, under)
        return family[1], family[2]

    def _short_leaves(self, reached: np.ndarray, n_neighbors: int, short_leaf: str) -> np.ndarray:
        """Sorted leaf indices that a sample is searched over when its ``reached`` leaves (best first) hold too few.

        ``"tree"``: every leaf. ``"ancestor"``: the reached leaves and those
        under the nearest ancestor of the best one whose leaves, with them,
        hold ``n_neighbors`` prototypes (the root's hold all of them).
        """
        parent, under = self._family()
        if short_leaf == "tree":
            return under[0]
        reached = reached[reached >= 0]
        j = int(reached[0])
        while j > 0:
            j = int(parent[j])
            leaves = np.union1d(under[j], reached)
            if sum(self.nodes_[leaf].size_ for leaf in leaves.tolist()) >= n_neighbors:
                return leaves
        return under[0]

    # ---- update-tree --------------------------------------------------------------------------------

    def descend(self, x: np.ndarray) -> int:
        """Index of the leaf that x routes to (greedy: the nearest x-cluster at every node)."""
        return int(self.router.route(x[None, :], 1)[0, 0])

    def learn(self, x: np.ndarray, y: np.ndarray) -> int:
        """Update the tree with one sample; returns the id of the prototype it created or updated."""
        index = self.descend(x)
        leaf = self.nodes_[index]
        row, distance = leaf.nearest(x) if leaf.size_ else (-1, np.inf)
        if distance < self.merge_threshold:
            leaf.merge(row, x, y, self.schedule)
            prototype_id = int(leaf.ids_[row])
        else:
            prototype_id = self.n_prototypes_
            leaf.add(x, y, prototype_id)
            self.n_prototypes_ += 1
            row = leaf.size_ - 1
        if getattr(self, "_pixels", None) is not None:
            self._pixels.set(prototype_id, leaf.x_[row])
        if self.balanced:
            self._balance(leaf, x, y)
        else:
            leaf.stats_.update(x, y)
        if leaf.size_ >= leaf.split_at_:
            self._spawn(index)
        return prototype_id

    def _balance(self, leaf: Node, x: np.ndarray, y: np.ndarray) -> None:
        if leaf.balance_state_ == "ready":
            leaf.balance_stats_.update(x, y)
        elif leaf.balance_state_ != "idle":
            self._balance_step(leaf)
        elif leaf.size_ >= leaf.split_at_ - self.capacity // 2:
            leaf.start_balance(self.classification, self.n_clusters)

    def _balance_step(self, leaf: Node) -> None:
        leaf.balance_step(self._template(), int(self._rng.integers(2**31 - 1)), max(self.capacity // 2, 2))
        self.n_events_["balance_steps"] += 1

    def _spawn(self, index: int) -> None:
        leaf = self.nodes_[index]
        if self.balanced:
            while leaf.balance_state_ != "ready":
                if leaf.balance_state_ == "idle":
                    leaf.start_balance(self.classification, self.n_clusters)
                else:
                    self._balance_step(leaf)
            stats = leaf.balance_stats_
        else:
            stats = leaf.stats_
        X, Y, ids, ages = leaf.prototypes()
        while stats.n_clusters_ >= 2:
            route = np.argmin(stats.distances(X), axis=1)
            used = np.unique(route)
            if len(used) == stats.n_clusters_:
                break
            stats = stats.subset(used)
        if stats.n_clusters_ < 2:
            leaf.split_at_ = leaf.size_ + self.capacity // 2
            if self.balanced:
                leaf._reset_balance()
            return
        router = self.router
        children = []
        for cluster in range(stats.n_clusters_):
            rows = np.flatnonzero(route == cluster)
            child_stats = None
            if not self.balanced:
                groups = assign_y_clusters(Y[rows], self.n_clusters, self.schedule)
                child_stats = self._template().seeded(X[rows], Y[rows], groups)
            children.append(len(self.nodes_))
            self.nodes_.append(
                # A child that starts past half maturity still gets half a capacity of updates to balance in.
                Node.leaf(leaf.depth_ + 1, X[rows], Y[rows], ids[rows], ages[rows], child_stats,
                          max(self.capacity, len(rows) + self.capacity // 2))
            )
        leaf.freeze(stats, np.array(children))
        router.add_leaves(len(children))
        router.freeze(index, leaf.stats_, leaf.children_)
        self.n_events_["redistributions"] += 1

    # ---- retrieval ----------------------------------------------------------------------------------

    def _candidates(self, X, sqnorms, samples, nodes, n_neighbors):
        """(sample, squared distance, id, y^) of the nearest prototypes of each sample in each of its leaves."""
        order = np.argsort(nodes, kind="stable")
        samples, nodes = samples[order], nodes[order]
        starts = np.r_[0, np.flatnonzero(np.diff(nodes)) + 1]
        parts = []
        for start, stop in zip(starts, np.r_[starts[1:], len(nodes)]):
            leaf = self.nodes_[nodes[start]]
            size = leaf.size_
            if size == 0:
                continue
            who = samples[start:stop]
            squared = leaf.sqnorms_[:size] - 2.0 * (X[who] @ leaf.x_[:size].T)
            width = min(n_neighbors, size)
            if width < size:
                rows = np.argpartition(squared, width - 1, axis=1)[:, :width]
                squared = squared[np.arange(len(who))[:, None], rows]
            else:
                rows = np.broadcast_to(np.arange(size), squared.shape)
            parts.append((np.repeat(who, width), (squared + sqnorms[who][:, None]).ravel(),
                          leaf.ids_[rows].ravel(), leaf.y_[rows].reshape(-1, self.n_outputs)))
        if not parts:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64), np.zeros((0, self.n_outputs))
        return tuple(np.concatenate(column) for column in zip(*parts))

    def search(self, X: np.ndarray, n_neighbors: int = 1, n_active: int = 1, short_leaf: str = "tree"):
        """The ``n_neighbors`` nearest prototypes of each row of X among its k-best leaves.

        A sample whose leaves hold fewer than ``n_neighbors`` prototypes in
        all is searched, with ``short_leaf="tree"``, over every leaf; with
        ``"ancestor"``, over its leaves and those under the nearest ancestor
        of its best leaf that, with them, hold enough (a young leaf asks its
        parent before the whole tree). Needs ``n_neighbors <= n_prototypes_``.
        Distances are ``sqrt(|x|^2 + |x^|^2 - 2 x . x^)``, as scikit-learn's
        brute-force search computes them.

        Returns
        -------
        distances : ndarray (n, n_neighbors)
            Euclidean, increasing along each row.
        ids : ndarray of int64 (n, n_neighbors)
            Stable prototype ids.
        outputs : ndarray (n, n_neighbors, n_outputs)
            The prototypes' y^.
        """
        sqnorms = np.einsum("ij,ij->i", X, X)
        n_active = min(int(n_active), len(self.nodes_))  # a beam cannot hold more leaves than the tree has
        check_short_leaf(short_leaf)
        search = self._search_one if len(X) == 1 else self._search_many
        return search(X, sqnorms, n_neighbors, n_active, short_leaf)

    def _search_many(self, X, sqnorms, n_neighbors, n_active, short_leaf):
        """:meth:`search` of a batch: every sample's candidates grouped by leaf, one matrix product a leaf."""
        routed = self.router.route(X, n_active)
        leaves = routed.ravel()
        reached = leaves >= 0
        samples = np.repeat(np.arange(len(X)), n_active)[reached]
        columns = self._candidates(X, sqnorms, samples, leaves[reached], n_neighbors)
        short = np.flatnonzero(np.bincount(columns[0], minlength=len(X)) < n_neighbors)
        if len(short):
            wider = [self._short_leaves(routed[s], n_neighbors, short_leaf) for s in short.tolist()]
            extra = self._candidates(X, sqnorms, np.repeat(short, [len(w) for w in wider]), np.concatenate(wider),
                                     n_neighbors)
            kept = ~np.isin(columns[0], short)
            columns = tuple(np.concatenate([column[kept], more]) for column, more in zip(columns, extra))
        who, squared, ids, outputs = columns
        order = np.lexsort((ids, squared, who))
        keep = order[_rank_within(who[order]) < n_neighbors]
        shape = (len(X), n_neighbors)
        distances = np.sqrt(np.maximum(squared[keep], 0.0)).reshape(shape)
        return distances, ids[keep].reshape(shape), outputs[keep].reshape(*shape, self.n_outputs)

    def neighbor_ids(self, X: np.ndarray, n_neighbors: int = 1, n_active: int = 1,
                     short_leaf: str = "tree") -> np.ndarray:
        """The ids that :meth:`search` returns for each row of X, each row sorted by id, (n, n_neighbors) int64.

        Where a row of X and every prototype it is compared with are 8-bit
        values ``b / 255.0`` (images), the set is found on the bytes, by
        integer distances (:mod:`cortexdev.tree.pixels`: the same set, read
        from an eighth of the memory, most distances bounded or abandoned
        before they are complete); where they are not, or where two
        prototypes tie exactly for the last place, from :meth:`search` on
        the whole of X. The leaves searched are search's.
        """
        check_short_leaf(short_leaf)
        n_active = min(int(n_active), len(self.nodes_))
        ids = np.empty((len(X), n_neighbors), dtype=np.int64)
        undecided = []
        if self.n_features <= MAX_FEATURES and n_neighbors >= 1:
            leaves = self.router.route(X, n_active)
            store = self.pixels
            for s in range(len(X)):
                found = store.nearest(self._candidates_of(leaves[s], n_neighbors, short_leaf), X[s], n_neighbors)
                if found is None:
                    undecided.append(s)
                else:
                    ids[s] = found
        else:
            undecided = list(range(len(X)))
        if undecided:
            ids[undecided] = np.sort(self.search(X, n_neighbors, n_active, short_leaf)[1][undecided], axis=1)
        return ids

    def _candidates_of(self, leaves: np.ndarray, n_neighbors: int, short_leaf: str = "tree") -> np.ndarray | None:
        """Prototype ids in ``leaves`` (best first, -1 padded) or, for a short sample, in search's wider set
        (None: every prototype)."""
        reached = [self.nodes_[j] for j in leaves if j >= 0]
        if sum(leaf.size_ for leaf in reached) < n_neighbors:
            if short_leaf == "tree":
                return None
            reached = [self.nodes_[j] for j in self._short_leaves(leaves, n_neighbors, short_leaf).tolist()]
        if len(reached) == 1:
            return reached[0].ids_[: reached[0].size_]
        return np.concatenate([leaf.ids_[: leaf.size_] for leaf in reached])

    def _search_one(self, X, sqnorms, n_neighbors, n_active, short_leaf):
        """:meth:`_search_many` of one sample (X is (1, d)), bit for bit, with a few numpy calls per leaf.

        The per-leaf arithmetic is :meth:`_candidates`' (the same BLAS call on
        the same shapes, the same partial selection), so the distances and the
        choice among equal ones are the batch path's; what goes is the
        grouping and ranking machinery that one sample does not need, and the
        second pass over a short sample's own leaves.
        """
        routed = self.router.route(X, n_active)[0]
        reached = np.sort(routed)
        parts = {int(j): self._leaf_candidates(X, sqnorms, int(j), n_neighbors) for j in reached[reached >= 0]}
        if sum(len(part[0]) for part in parts.values()) < n_neighbors:
            wider = self._short_leaves(routed, n_neighbors, short_leaf)
            parts = {j: parts[j] if j in parts else self._leaf_candidates(X, sqnorms, j, n_neighbors)
                     for j in wider.tolist()}
        squared, ids, outputs = (np.concatenate(column) for column in zip(*parts.values()))
        keep = np.lexsort((ids, squared))[:n_neighbors]
        distances = np.sqrt(np.maximum(squared[keep], 0.0))[None]
        return distances, ids[keep][None], outputs[keep][None]

    def _leaf_candidates(self, X, sqnorms, index, n_neighbors):
        """(squared distance, id, y^) of the ``n_neighbors`` nearest prototypes of leaf ``index`` to X (1, d)."""
        leaf = self.nodes_[index]
        size = leaf.size_
        squared = leaf.sqnorms_[:size] - 2.0 * (X @ leaf.x_[:size].T)
        if n_neighbors < size:
            rows = np.argpartition(squared, n_neighbors - 1, axis=1)[0, :n_neighbors]
            squared = squared[0, rows]
        else:
            rows = slice(0, size)
            squared = squared[0]
        return squared + sqnorms[0], leaf.ids_[rows], leaf.y_[rows]


def check_short_leaf(short_leaf) -> None:
    """ValueError unless ``short_leaf`` is one of :data:`SHORT_LEAF`."""
    if not isinstance(short_leaf, str) or short_leaf not in SHORT_LEAF:
        raise ValueError(f"short_leaf must be one of {SHORT_LEAF}, got {short_leaf!r}")


def _rank_within(sorted_groups: np.ndarray) -> np.ndarray:
    """Position of each entry within its run of equal values (the array is sorted by group)."""
    if not len(sorted_groups):
        return np.zeros(0, dtype=np.int64)
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_groups)) + 1]
    lengths = np.diff(np.r_[starts, len(sorted_groups)])
    return np.arange(len(sorted_groups)) - np.repeat(starts, lengths)

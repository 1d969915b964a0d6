"""The byte search of ``neighbor_ids`` (bounds, abandoned distances, the id-indexed store) against naive references."""

import copy
import pickle

import numpy as np
import pytest

from cortexdev import io
from cortexdev.tree import IHDRRegressor, LBIHDRClassifier
from cortexdev.tree.pixels import BLOCK, PixelStore, as_bytes, block_sums


def _images(n, d, levels=256, n_templates=4, noise=30, seed=0):
    """bytes / 255 from a few templates with noise; few ``levels`` make equal integer distances common."""
    rng = np.random.default_rng(seed)
    templates = rng.integers(0, levels, (n_templates, d))
    labels = rng.integers(n_templates, size=n)
    pixels = np.clip(templates[labels] + rng.integers(-noise, noise + 1, (n, d)), 0, levels - 1)
    return pixels.astype(np.uint8) / 255.0, labels


def _naive_ids(tree, x, k, n_active):
    """The k nearest by a float64 brute force over the leaves search reaches (all leaves for a short sample).

    None where the k-th and (k + 1)-th integer distances tie (the float64 search's rounding decides).
    """
    reached = [tree.nodes_[j] for j in tree.router.route(x[None], min(n_active, len(tree.nodes_)))[0] if j >= 0]
    if sum(leaf.size_ for leaf in reached) < k:
        reached = [node for node in tree.nodes_ if node.is_leaf]
    ids = np.concatenate([leaf.ids_[: leaf.size_] for leaf in reached])
    prototypes = np.concatenate([leaf.x_[: leaf.size_] for leaf in reached])
    squared = np.array([np.sum((p - x) ** 2) for p in prototypes])
    integers = np.rint(squared * 255.0**2).astype(np.int64)
    order = np.argsort(integers, kind="stable")
    if len(ids) > k and integers[order[k - 1]] == integers[order[k]]:
        return None
    return np.sort(ids[order[:k]])


def _check_against_naive(model, queries, ks):
    """neighbor_ids = the naive set, batched and one row at a time; where the naive search sees a tie,
    kneighbors' set of the same call (a batch and a single row may round, hence break ties, differently).
    Returns the ties seen."""
    ties = 0
    for k in ks:
        k = min(k, model.n_prototypes_)
        got = model.neighbor_ids(queries, k)
        searched = np.sort(model.kneighbors(queries, n_neighbors=k, return_distance=False), axis=1)
        for s, x in enumerate(queries):
            expected = _naive_ids(model.tree_, x, k, model.n_active)
            one = expected
            if expected is None:
                ties += 1
                expected = searched[s]
                one = np.sort(model.kneighbors(x[None], n_neighbors=k, return_distance=False)[0])
            np.testing.assert_array_equal(got[s], expected)
            np.testing.assert_array_equal(model.neighbor_ids(x[None], k)[0], one)
    return ties


def _assert_store_is_fresh(tree):
    """The store learning kept equals one built from the leaves now."""
    leaves = [node for node in tree.nodes_ if node.is_leaf]
    fresh = PixelStore.from_rows(np.concatenate([leaf.ids_[: leaf.size_] for leaf in leaves]),
                                 np.concatenate([leaf.x_[: leaf.size_] for leaf in leaves]), tree.n_features)
    kept = tree.pixels
    n = tree.n_prototypes_
    assert kept is tree._pixels and kept.n_prototypes == fresh.n_prototypes == n
    for name in ("bytes", "sums", "exact"):
        np.testing.assert_array_equal(getattr(kept, name)[:n], getattr(fresh, name)[:n])


def test_block_sums_bound_the_distance_from_below_exactly():
    rng = np.random.default_rng(0)
    for d in (1, 31, 32, 33, 300, 4800):
        a = rng.integers(0, 256, (50, d))
        a[0], a[1] = 0, 255  # the largest sums and differences
        b = rng.integers(0, 256, d)
        distances = ((a - b) ** 2).sum(axis=1)
        sums = block_sums(a.astype(np.uint8)).astype(np.int64)
        bounds = ((sums - block_sums(b[None].astype(np.uint8))) ** 2).sum(axis=1)
        assert np.all(bounds <= BLOCK * distances)
        np.testing.assert_array_equal(block_sums(a.astype(np.uint8))[:, 0], a[:, :BLOCK].sum(axis=1))


@pytest.mark.parametrize("levels", [256, 3])
def test_the_store_finds_the_brute_force_set_and_reports_ties(levels):
    """Random byte rows, candidate subsets and k: the set, or None exactly where the k-th distance ties."""
    rng = np.random.default_rng(levels)
    ties = 0
    for trial in range(300):
        d, n = int(rng.integers(1, 400)), int(rng.integers(1, 150))
        k = int(rng.integers(1, n + 1))
        X, _ = _images(n, d, levels=levels, n_templates=int(rng.integers(1, 6)), noise=int(rng.integers(0, 40)),
                       seed=trial)
        ids = rng.permutation(n)
        store = PixelStore.from_rows(ids, X, d)
        query = rng.integers(0, levels, d).astype(np.uint8) if trial % 3 else as_bytes(X[trial % n])[0]
        candidates = np.sort(rng.choice(n, int(rng.integers(1, n + 1)), replace=False)) if trial % 2 else None
        chosen = np.arange(n) if candidates is None else candidates
        rows = np.empty(n, np.int64)
        rows[ids] = np.arange(n)
        distances = ((as_bytes(X[rows[chosen]])[0].astype(np.int64) - query) ** 2).sum(axis=1)
        got = store.nearest(candidates, query / 255.0, k)
        if len(chosen) <= k:
            np.testing.assert_array_equal(got, chosen)
            continue
        order = np.argsort(distances, kind="stable")
        if distances[order[k - 1]] == distances[order[k]]:
            ties += 1
            assert got is None
        else:
            np.testing.assert_array_equal(got, np.sort(chosen[order[:k]]))
    assert ties > 10 if levels == 3 else True


def test_a_query_or_candidate_that_is_not_bytes_leaves_the_query_to_search():
    X, _ = _images(20, 40)
    X[3, 5] += 1e-3
    store = PixelStore.from_rows(np.arange(20), X, 40)
    assert store.nearest(None, X[0], 5) is None
    assert store.nearest(np.array([3]), X[0], 5) is None
    np.testing.assert_array_equal(store.nearest(np.array([0, 1, 2, 4, 5, 6]), X[0], 2).shape, (2,))
    assert store.nearest(np.array([0, 1, 2, 4, 5, 6]), X[0] + 1e-9, 2) is None  # the query is not bytes


@pytest.mark.parametrize("n_active", [1, 3])
@pytest.mark.parametrize("levels", [256, 4])
def test_neighbor_ids_are_the_naive_sets_on_grown_trees(n_active, levels):
    """Many leaves (some short: the whole tree is searched), random bytes and few levels (ties)."""
    X, y = _images(900, 100, levels=levels, noise=40 if levels == 256 else 2)
    queries, _ = _images(40, 100, levels=levels, noise=40 if levels == 256 else 2, seed=1)
    model = LBIHDRClassifier(capacity=50, n_active=n_active, random_state=0).fit(X, y)
    assert sum(node.is_leaf for node in model.tree_.nodes_) > 5
    ties = _check_against_naive(model, np.vstack([queries, X[:10]]), (1, 5, 40, 120))
    if levels == 4:
        assert ties


@pytest.mark.parametrize("cls", [LBIHDRClassifier, IHDRRegressor])
def test_learning_keeps_the_store_exact_through_adds_merges_and_splits(cls):
    """The agent learns while it is taught: every query between chunks of learning sees the tree as it is."""
    X, y = _images(600, 64, noise=20)
    queries, _ = _images(25, 64, noise=20, seed=1)
    model = cls(capacity=40, merge_threshold=0.3, random_state=0)
    model.partial_fit(X[:30], y[:30])
    model.neighbor_ids(queries, 5)  # the store exists from here on and learning must keep it
    splits = model.tree_.n_events_["redistributions"]
    for start in range(30, len(X), 90):
        model.partial_fit(X[start:start + 90], y[start:start + 90])
        _assert_store_is_fresh(model.tree_)
        _check_against_naive(model, queries, (1, 5, 40))
    assert model.tree_.n_events_["redistributions"] > splits
    model.partial_fit(X[:5] + 0.01, y[:5])  # merged into byte prototypes, which stop being bytes
    _assert_store_is_fresh(model.tree_)
    assert not model.tree_.pixels.exact[: model.n_prototypes_].all()
    for k in (1, 3, 40):
        expected = np.sort(model.kneighbors(X[:20], n_neighbors=k, return_distance=False), axis=1)
        np.testing.assert_array_equal(model.neighbor_ids(X[:20], k), expected)


def test_a_loaded_or_copied_tree_rebuilds_or_keeps_its_store(tmp_path):
    X, y = _images(400, 48)
    queries, _ = _images(20, 48, seed=1)
    model = LBIHDRClassifier(capacity=40, random_state=0).fit(X, y)
    expected = model.neighbor_ids(queries, 7)
    io.save(model, tmp_path / "tree")
    loaded = io.load(tmp_path / "tree")
    assert getattr(loaded.tree_, "_pixels", None) is None  # derived state is not saved
    for other in (loaded, pickle.loads(pickle.dumps(model)), copy.deepcopy(model)):
        np.testing.assert_array_equal(other.neighbor_ids(queries, 7), expected)
        more, labels = _images(100, 48, seed=2)
        other.partial_fit(more, labels)
        _assert_store_is_fresh(other.tree_)
        _check_against_naive(other, queries, (7,))


def test_the_query_is_read_as_bytes_exactly():
    """Every b / 255.0 is a byte query; its float64 neighbours one ulp away are not (fastmath spares the test)."""
    values = np.arange(256) / 255.0
    store = PixelStore.from_rows(np.arange(3), np.stack([values, values[::-1], np.zeros(256)]), 256)
    np.testing.assert_array_equal(store.nearest(None, values, 1), [0])
    for b in range(256):
        for direction in (-np.inf, np.inf):
            x = values.copy()
            x[b] = np.nextafter(x[b], direction)
            assert store.nearest(None, x, 1) is None, (b, direction)

import pickle

import numpy as np
import pytest
from sklearn.datasets import load_digits
from sklearn.neighbors import KNeighborsClassifier, NearestNeighbors
from sklearn.utils.estimator_checks import check_estimator

from cortexdev import io
from cortexdev.experiments.trees import two_class_blobs
from cortexdev.plasticity import AmnesicMeanCovariance, AmnesicSchedule
from cortexdev.tree import IHDRClassifier, IHDRRegressor, LBIHDRClassifier, LBIHDRRegressor, NodeStatistics
from cortexdev.tree.balance import balanced_allotment

ESTIMATORS = [IHDRClassifier, IHDRRegressor, LBIHDRClassifier, LBIHDRRegressor]
CLASSIFIERS = [IHDRClassifier, LBIHDRClassifier]


def blobs(n=400, d=12, n_classes=3, seed=0):
    rng = np.random.default_rng(seed)
    centres = rng.standard_normal((n_classes, d)) * 3
    y = rng.integers(n_classes, size=n)
    return centres[y] + rng.standard_normal((n, d)), y


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_check_estimator(cls):
    results = check_estimator(cls(), on_fail=None)
    failed = [r for r in results if r["status"] == "failed"]
    assert not failed, [(r["check_name"], str(r["exception"])[:200]) for r in failed]


@pytest.mark.parametrize("cls", CLASSIFIERS)
def test_without_growth_or_merging_the_prototypes_are_exact_1nn(cls):
    X, y = blobs()
    Xq, _ = blobs(n=100, seed=1)
    model = cls(capacity=10_000, merge_threshold=0.0).fit(X, y)
    assert model.n_prototypes_ == len(X) and model.depth_ == 0
    distances, ids = model.kneighbors(Xq, n_neighbors=3)
    ref_distances, ref_ids = NearestNeighbors(n_neighbors=3).fit(X).kneighbors(Xq)
    np.testing.assert_array_equal(ids, ref_ids)  # ids are the training order
    np.testing.assert_allclose(distances, ref_distances, rtol=1e-9)
    np.testing.assert_array_equal(model.predict(Xq), KNeighborsClassifier(1).fit(X, y).predict(Xq))


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_grown_tree_finds_every_training_sample_itself_with_a_stable_id(cls):
    # Internal nodes are frozen, so a prototype lies where its x routes: resubstitution is exact (Table 2.1's 0).
    X, y = blobs(n=600, n_classes=8)
    if cls not in CLASSIFIERS:
        y = X[:, 0] + y
    model = cls(capacity=20, n_clusters=4, random_state=0).fit(X, y)
    assert model.depth_ >= 2 and model.tree_.n_events_["redistributions"] >= 4
    distances, ids = model.kneighbors(X, n_neighbors=1)
    np.testing.assert_array_equal(ids[:, 0], np.arange(len(X)))
    np.testing.assert_allclose(distances[:, 0], 0.0, atol=1e-6)
    if cls in CLASSIFIERS:
        assert model.score(X, y) == 1.0


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_covariances_live_in_the_mdf_subspace_only(cls):
    X, y = blobs(n=500, d=50, n_classes=4)
    model = cls(capacity=40, n_clusters=4, random_state=0).fit(X, y)
    internal = [node for node in model.tree_.nodes_ if not node.is_leaf]
    assert internal
    for node in model.tree_.nodes_:
        for stats in (node.stats_, node.balance_stats_):
            if stats is None:
                continue
            m = stats.basis_.shape[0]
            assert m <= stats.n_clusters_ - 1 <= 3
            assert stats.covariances_.shape == (stats.n_clusters_, m, m)
            np.testing.assert_allclose(stats.basis_ @ stats.basis_.T, np.eye(m), atol=1e-8)


def test_lbihdr_balancing_gives_a_two_class_node_more_than_one_discriminant_dimension():
    rng = np.random.default_rng(0)
    X, y, _ = two_class_blobs(400, 60, rng)
    roots = {cls: cls(capacity=200, random_state=0).fit(X, y).tree_.nodes_[0].stats_ for cls in CLASSIFIERS}
    assert roots[IHDRClassifier].n_clusters_ == 2 and roots[IHDRClassifier].basis_.shape[0] == 1  # Eq. 2.4
    # Eq. 2.5-2.7 with q = 6: floor(6 N_i / N_t) clusters per class, 5 or 6 in all (Fig. 2.5).
    assert roots[LBIHDRClassifier].n_clusters_ >= 5
    assert roots[LBIHDRClassifier].basis_.shape[0] == roots[LBIHDRClassifier].n_clusters_ - 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lbihdr_beats_ihdr_on_the_two_class_high_dimensional_case(seed):
    rng = np.random.default_rng(seed)
    X, y, centres = two_class_blobs(1500, 300, rng, separation=6.0)
    X_test, y_test, _ = two_class_blobs(600, 300, rng, centres, separation=6.0)
    # §2.4.2's claim is about the greedy path (n_active=1): IHDR's MDF subspace carries no class information there.
    ihdr = IHDRClassifier(n_active=1, random_state=0).fit(X, y).score(X_test, y_test)
    lbihdr = LBIHDRClassifier(n_active=1, random_state=0).fit(X, y).score(X_test, y_test)
    assert lbihdr > ihdr + 0.02, (ihdr, lbihdr)


def test_lbihdr_is_no_worse_than_ihdr_on_digits_and_close_to_1nn():
    X, y = load_digits(return_X_y=True)
    order = np.random.default_rng(0).permutation(len(X))
    X, y = X[order], y[order]
    scores = {}
    for cls in CLASSIFIERS:
        for n_active in (1, 2):
            scores[cls.__name__, n_active] = cls(n_active=n_active, random_state=0).fit(X[:1300], y[:1300]).score(X[1300:], y[1300:])
    knn = KNeighborsClassifier(1).fit(X[:1300], y[:1300]).score(X[1300:], y[1300:])
    for n_active in (1, 2):
        assert scores["LBIHDRClassifier", n_active] >= scores["IHDRClassifier", n_active] - 0.005, scores
    assert scores["LBIHDRClassifier", 2] >= knn - 0.02, (scores, knn)
    default = LBIHDRClassifier(random_state=0).fit(X[:1300], y[:1300]).score(X[1300:], y[1300:])
    assert default >= knn - 0.01 and default >= scores["LBIHDRClassifier", 1], (default, scores, knn)  # n_active=8


def test_multi_output_regression_predicts_every_output():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, size=(800, 3))
    Y = np.column_stack([np.sin(3 * X[:, 0]), X[:, 1] * X[:, 2], X[:, 0] + X[:, 1]])
    model = LBIHDRRegressor(capacity=50, n_neighbors=3, random_state=0).fit(X, Y)
    X_test = rng.uniform(-1, 1, size=(200, 3))
    Y_test = np.column_stack([np.sin(3 * X_test[:, 0]), X_test[:, 1] * X_test[:, 2], X_test[:, 0] + X_test[:, 1]])
    prediction = model.predict(X_test)
    assert prediction.shape == (200, 3)
    assert np.sqrt(np.mean((prediction - Y_test) ** 2)) < 0.25 * Y_test.std()
    assert model.predict(X[:5]).shape == (5, 3)
    assert IHDRRegressor().fit(X, Y[:, 0]).predict(X[:5]).shape == (5,)


def test_merge_threshold_averages_near_samples_into_one_prototype():
    X = np.array([[0.0, 0.0], [0.1, 0.0], [10.0, 10.0], [10.0, 10.3]])
    model = IHDRRegressor(merge_threshold=0.5, schedule=AmnesicSchedule.plain()).fit(X, [1.0, 3.0, 5.0, 7.0])
    assert model.n_prototypes_ == 2
    np.testing.assert_allclose(model.predict([[0.05, 0.0], [10.0, 10.15]]), [2.0, 6.0])
    _, ids = model.kneighbors([[0.0, 0.1]], n_neighbors=2)
    np.testing.assert_array_equal(ids, [[0, 1]])


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_fit_after_partial_fit_equals_a_fresh_fit_and_chunks_equal_one_batch(cls):
    X, y = blobs(n=500, n_classes=3)
    other, other_y = blobs(n=200, n_classes=3, seed=7)
    fresh = cls(capacity=30, random_state=3).fit(X, y)
    used = cls(capacity=30, random_state=3).partial_fit(other, other_y, **_classes(cls, y)).fit(X, y)
    chunks = cls(capacity=30, random_state=3)
    for part, target in zip(np.array_split(X, 7), np.array_split(y, 7)):
        chunks.partial_fit(part, target, **_classes(cls, y))
    Xq, _ = blobs(n=100, seed=5)
    for model in (used, chunks):
        assert model.n_prototypes_ == fresh.n_prototypes_ and model.depth_ == fresh.depth_
        np.testing.assert_array_equal(model.predict(Xq), fresh.predict(Xq))
        np.testing.assert_array_equal(model.kneighbors(Xq, 4)[1], fresh.kneighbors(Xq, 4)[1])


def _classes(cls, y):
    return {"classes": np.unique(y)} if cls in CLASSIFIERS else {}


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_save_load_round_trip_mid_balance_predicts_and_learns_identically(cls, tmp_path):
    X, y = blobs(n=700)
    model = cls(capacity=40, random_state=0).fit(X[:533], y[:533])
    if cls in (LBIHDRClassifier, LBIHDRRegressor):
        assert {node.balance_state_ for node in model.tree_.nodes_ if node.is_leaf} - {"idle"}
    io.save(model, tmp_path / "tree.safetensors")
    again = io.load(tmp_path / "tree.safetensors")
    np.testing.assert_array_equal(again.predict(X), model.predict(X))
    for m in (model, again):
        m.partial_fit(X[533:], y[533:])
    Xq, _ = blobs(n=100, seed=9)
    np.testing.assert_array_equal(again.predict(Xq), model.predict(Xq))
    np.testing.assert_array_equal(again.kneighbors(Xq, 3)[1], model.kneighbors(Xq, 3)[1])
    assert again.n_prototypes_ == model.n_prototypes_
    if cls in CLASSIFIERS:
        np.testing.assert_array_equal(again.predict_proba(Xq), model.predict_proba(Xq))


@pytest.mark.parametrize(
    "X_bad, y_bad, error",
    [
        (np.full((3, 12), np.nan), [0, 1, 2], ValueError),
        (np.zeros((3, 5)), [0, 1, 2], ValueError),
        (np.zeros((0, 12)), [], ValueError),
        (np.zeros(12), [0], ValueError),
        (np.zeros((3, 12)), [0, 1, 9], ValueError),
        (np.zeros((3, 12)), [0, 1], ValueError),
        (np.array([["a"] * 12] * 3), [0, 1, 2], ValueError),
    ],
)
def test_bad_input_raises_and_leaves_the_model_unchanged(X_bad, y_bad, error):
    X, y = blobs(n=300)
    model = LBIHDRClassifier(capacity=40, random_state=0).fit(X, y)
    before = pickle.dumps(model)
    with pytest.raises(error):
        model.partial_fit(X_bad, y_bad)
    assert pickle.dumps(model) == before


@pytest.mark.parametrize(
    "params, error",
    [({"n_clusters": 0}, ValueError), ({"capacity": "big"}, TypeError), ({"capacity": 1}, ValueError),
     ({"merge_threshold": -1.0}, ValueError), ({"n_active": 0}, ValueError), ({"n_neighbors": 1.5}, TypeError),
     ({"schedule": "amnesic"}, TypeError), ({"euclidean_samples": 0.0}, ValueError)],
)
def test_bad_hyperparameters_raise_clear_errors(params, error):
    X, y = blobs(n=50)
    with pytest.raises(error, match=next(iter(params))):
        IHDRClassifier(**params).fit(X, y)


def test_kneighbors_rejects_more_neighbours_than_prototypes_and_sorts_distances():
    X, y = blobs(n=300)
    model = LBIHDRClassifier(capacity=30, random_state=0).fit(X, y)
    with pytest.raises(ValueError, match="exceeds"):
        model.kneighbors(X[:2], n_neighbors=301)
    distances, ids = model.kneighbors(X[:20] + 0.3, n_neighbors=5)
    assert np.all(np.diff(distances, axis=1) >= 0)
    assert all(len(set(row)) == 5 for row in ids)
    probabilities = model.predict_proba(X[:20])
    np.testing.assert_allclose(probabilities.sum(axis=1), 1.0)


def test_same_seed_same_tree_bit_for_bit():
    X, y = blobs(n=600)
    a = LBIHDRClassifier(capacity=30, random_state=4).fit(X, y)
    b = LBIHDRClassifier(capacity=30, random_state=4).fit(X, y)
    assert pickle.dumps(a.tree_.nodes_) == pickle.dumps(b.tree_.nodes_)


def test_time_smoothing_spreads_balancing_over_updates():
    # Each update performs at most one balance step (one k-means or the build) and never one with a spawn.
    X, y = blobs(n=1500, d=20, n_classes=4)
    model = LBIHDRClassifier(capacity=60, random_state=0)
    for i in range(len(X)):
        before = dict(model.tree_.n_events_) if i else {"balance_steps": 0, "redistributions": 0}
        model.partial_fit(X[i : i + 1], y[i : i + 1], classes=np.arange(4))
        steps = model.tree_.n_events_["balance_steps"] - before["balance_steps"]
        spawns = model.tree_.n_events_["redistributions"] - before["redistributions"]
        assert steps <= 1 and spawns <= 1 and not (steps and spawns), i
    assert model.tree_.n_events_["redistributions"] > 10


def test_balanced_allotment_follows_eq_2_5_to_2_7():
    assert balanced_allotment([50, 30, 20], 6).tolist() == [3, 1, 1]  # floor(6 * share)
    assert balanced_allotment([10, 0, 90], 6).tolist() == [1, 0, 5]  # at least one per present class
    rng = np.random.default_rng(0)
    for _ in range(200):
        counts = rng.integers(0, 50, size=rng.integers(1, 8))
        if counts.sum() == 0:
            continue
        q = int(rng.integers(counts.astype(bool).sum(), 12))
        allotted = balanced_allotment(counts, q)
        assert allotted.sum() <= max(q, 1) and np.all((allotted >= 1) == (counts > 0))


def test_sdnll_matches_its_formula_and_is_euclidean_for_new_clusters():
    rng = np.random.default_rng(0)
    stats = NodeStatistics(n_clusters=4, euclidean_samples=5.0).empty(30, 4)
    for i in range(4):  # one sample per cluster: W_i = rho^2 I for all i, so the ranking is Euclidean
        stats.update(rng.standard_normal(30) * 3, np.eye(4)[i])
    x = rng.standard_normal((50, 30))
    euclidean = ((x[:, None, :] - stats.x_means_[None]) ** 2).sum(-1)
    np.testing.assert_array_equal(np.argmin(stats.distances(x), 1), np.argmin(euclidean, 1))
    for _ in range(300):
        i = int(rng.integers(4))
        stats.update(stats.x_means_[i] + rng.standard_normal(30) * (i + 1) * 0.3, np.eye(4)[i])
    stats.refresh()
    k, m = 4, stats.basis_.shape[0]
    n, p = stats.counts_.sum(), m * (m + 1) / 2
    pooled = sum(stats.counts_[i] / n * stats.covariances_[i] for i in range(k))
    zbar = (stats.x_means_ - stats.centre_) @ stats.basis_.T
    rho2 = np.trace(pooled) / m + 1e-6 * np.mean((zbar**2).sum(1)) / m + 1e-12
    b_m = min(max(n - k, 0) / p, 5.0)
    z = (x - stats.centre_) @ stats.basis_.T
    for i in range(k):
        b_g = max(stats.counts_[i] - 1, 0) / p
        W = (5.0 * rho2 * np.eye(m) + b_m * pooled + b_g * stats.covariances_[i]) / (5.0 + b_m + b_g)
        diff = z - zbar[i]
        expected = 0.5 * np.einsum("ni,ij,nj->n", diff, np.linalg.inv(W), diff) + 0.5 * np.linalg.slogdet(W)[1]
        np.testing.assert_allclose(stats.distances(x)[:, i], expected, rtol=1e-9)


def test_node_means_follow_the_amnesic_average_of_eq_2_2():
    rng = np.random.default_rng(1)
    schedule = AmnesicSchedule(t1=5, t2=50, c=2.0, r=100.0)
    stats = NodeStatistics(n_clusters=2, schedule=schedule).empty(6, 1)
    reference = [AmnesicMeanCovariance(6, schedule=schedule, covariance=False) for _ in range(2)]
    for t in range(400):
        label = t % 2
        x = rng.standard_normal(6) + 4 * label
        assert stats.update(x, np.array([float(label)])) == label
        reference[label].update(x)
    for label in range(2):
        np.testing.assert_allclose(stats.x_means_[label], reference[label].mean_, atol=1e-12)
    assert stats.counts_.tolist() == [200.0, 200.0]


def test_a_huge_beam_is_the_whole_tree_and_allocates_nothing_more():
    """n_active only bounds the search: 2**62 once allocated an (n, 2**62) array; now it is a full search."""
    from cortexdev.tree import LBIHDRClassifier

    rng = np.random.default_rng(3)
    X, y = rng.random((300, 12)), np.arange(300) % 3
    huge = LBIHDRClassifier(capacity=20, n_active=2**62, random_state=0).fit(X, y)
    full = LBIHDRClassifier(capacity=20, n_active=10_000, random_state=0).fit(X, y)
    assert len(huge.tree_.nodes_) > 3  # a tree with levels, so the beam matters
    for a, b in zip(huge.kneighbors(X[:50], n_neighbors=4), full.kneighbors(X[:50], n_neighbors=4)):
        np.testing.assert_array_equal(a, b)


def _byte_images(n, d=300, seed=0):
    """Images as the trees get them: bytes / 255, from a few smooth templates with noise (so that leaves grow)."""
    rng = np.random.default_rng(seed)
    templates = rng.integers(0, 256, (4, d))
    labels = rng.integers(4, size=n)
    pixels = np.clip(templates[labels] + rng.integers(-30, 31, (n, d)), 0, 255).astype(np.uint8)
    return pixels / 255.0, labels


@pytest.mark.parametrize("cls", ESTIMATORS)
@pytest.mark.parametrize("n_active", [1, 3])
@pytest.mark.parametrize("short_leaf", ["tree", "ancestor"])
def test_a_single_sample_search_is_the_batch_search_bit_for_bit(cls, n_active, short_leaf):
    """search() of one row takes its own path; it must give the batch path's distances, ids and outputs exactly."""
    X, y = _byte_images(700)
    Xq, _ = _byte_images(40, seed=1)
    model = cls(capacity=60, n_active=n_active, merge_threshold=1e-3, random_state=0).fit(X, y)
    tree = model.tree_
    assert model.depth_ >= 1
    for k in (1, 7, 40, 200, model.n_prototypes_):  # the last two: short samples, searched over more leaves
        for x in Xq:
            x = x[None]
            sqnorms = np.einsum("ij,ij->i", x, x)
            one = tree._search_one(x, sqnorms, k, n_active, short_leaf)
            many = tree._search_many(x, sqnorms, k, n_active, short_leaf)
            for a, b in zip(one, many):
                assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)


def _leaves_under(tree, j):
    """Leaf indices under node j, by walking the children (the reference for the tree's cached family)."""
    node = tree.nodes_[j]
    return [j] if node.is_leaf else [leaf for child in node.children_ for leaf in _leaves_under(tree, child)]


def _ancestor_reference(tree, X, x, k):
    """Brute force of the ancestor rule for a greedy query: climb from x's leaf until the leaves hold k prototypes,
    then the k nearest of those by float64 distance, ties to the smaller id."""
    leaf = tree.descend(x)
    j = leaf
    while sum(tree.nodes_[i].size_ for i in _leaves_under(tree, j)) < k:
        j = next(p for p, node in enumerate(tree.nodes_) if j in node.children_.tolist())
    rows = np.concatenate([tree.nodes_[i].ids_[: tree.nodes_[i].size_] for i in _leaves_under(tree, j)])
    prototypes = np.concatenate([tree.nodes_[i].x_[: tree.nodes_[i].size_] for i in _leaves_under(tree, j)])
    squared = ((prototypes - x) ** 2).sum(axis=1)
    return np.sort(rows[np.lexsort((rows, squared))[:k]]), j, leaf


@pytest.mark.parametrize("cls", [LBIHDRClassifier, LBIHDRRegressor])
def test_a_short_leaf_is_searched_under_its_nearest_ancestor_holding_enough(cls):
    """short_leaf="ancestor": a greedy query whose leaf holds fewer than k gets the k nearest prototypes under the
    lowest ancestor that holds k (a brute force over those leaves); one whose leaf holds k is not changed."""
    X, y = _byte_images(900)
    Xq, _ = _byte_images(80, seed=1)
    if cls is LBIHDRRegressor:  # outputs that vary within a template, so that its leaves split again
        y = np.c_[y, X[:, :3]]
    whole = cls(capacity=60, n_active=1, merge_threshold=1e-3, random_state=0).fit(X, y)
    near = cls(capacity=60, n_active=1, merge_threshold=1e-3, short_leaf="ancestor", random_state=0).fit(X, y)
    tree = near.tree_
    assert tree.depth >= 2
    widened = 0
    for k in (5, 40, 100):
        short = np.array([tree.nodes_[tree.descend(x)].size_ < k for x in Xq])
        ids_whole = np.sort(whole.kneighbors(Xq, n_neighbors=k, return_distance=False), axis=1)
        ids_near = np.sort(near.kneighbors(Xq, n_neighbors=k, return_distance=False), axis=1)
        np.testing.assert_array_equal(near.neighbor_ids(Xq, k), ids_near)
        np.testing.assert_array_equal(ids_near[~short], ids_whole[~short])
        for i in np.flatnonzero(short):
            expected, ancestor, leaf = _ancestor_reference(tree, X, Xq[i], k)
            np.testing.assert_array_equal(ids_near[i], expected)
            np.testing.assert_array_equal(near.neighbor_ids(Xq[i:i + 1], k)[0], expected)
            widened += ancestor != 0
    assert widened > 0  # some short queries were answered below the root, not by the whole tree
    assert not np.array_equal(near.kneighbors(Xq, 100, return_distance=False),
                              whole.kneighbors(Xq, 100, return_distance=False))
    with pytest.raises(ValueError, match="short_leaf"):
        cls(short_leaf="root").fit(X[:20], y[:20])
    with pytest.raises(ValueError, match="short_leaf"):
        tree.search(Xq[:1], 5, 1, "everything")


@pytest.mark.parametrize("cls", ESTIMATORS)
@pytest.mark.parametrize("short_leaf", ["tree", "ancestor"])
def test_neighbor_ids_are_the_sets_of_kneighbors(cls, short_leaf):
    """On bytes (found from the bytes) and on other data (from search), single rows and batches."""
    X, y = _byte_images(700)
    Xq, _ = _byte_images(60, seed=1)
    for n_active in (1, 3):
        model = cls(capacity=60, n_active=n_active, merge_threshold=1e-3, short_leaf=short_leaf,
                    random_state=0).fit(X, y)
        for queries in (Xq, Xq + 1e-3):  # the second are not bytes: search decides
            for k in (1, 5, 40, model.n_prototypes_):
                expected = np.sort(model.kneighbors(queries, n_neighbors=k, return_distance=False), axis=1)
                np.testing.assert_array_equal(model.neighbor_ids(queries, k), expected)
                for i in range(0, len(queries), 7):
                    one = np.sort(model.kneighbors(queries[i:i + 1], n_neighbors=k, return_distance=False), axis=1)
                    np.testing.assert_array_equal(model.neighbor_ids(queries[i:i + 1], k), one)
    with pytest.raises(ValueError, match="exceeds"):
        model.neighbor_ids(Xq, model.n_prototypes_ + 1)
    with pytest.raises(ValueError):
        model.neighbor_ids(Xq[:, :10], 1)


def test_neighbor_ids_leave_exact_ties_to_search():
    """Two prototypes at the same integer distance compete for the last place: search's float64 choice stands."""
    d = 64
    X = np.zeros((6, d))
    X[1, 0] = X[2, 1] = X[3, 2] = 10 / 255  # three at squared distance 100 (in bytes) from the zero query
    X[4, :] = X[5, :] = 1.0
    model = LBIHDRClassifier(capacity=100).fit(X, np.arange(6) % 2)
    for k in (1, 2, 3, 4):
        expected = np.sort(model.kneighbors(np.zeros((1, d)), n_neighbors=k, return_distance=False), axis=1)
        np.testing.assert_array_equal(model.neighbor_ids(np.zeros((1, d)), k), expected)


@pytest.mark.parametrize("cls", [LBIHDRClassifier, IHDRRegressor])
def test_byte_copies_follow_learning(cls):
    """The tree's byte copies are updated by adds, merges (also of samples that are not bytes) and spawns."""
    X, y = _byte_images(500)
    Xq, _ = _byte_images(30, seed=1)
    model = cls(capacity=60, merge_threshold=0.2, random_state=0)
    for start in range(0, len(X), 50):
        model.partial_fit(X[start:start + 50], y[start:start + 50])
        expected = np.sort(model.kneighbors(Xq, n_neighbors=5, return_distance=False), axis=1)
        np.testing.assert_array_equal(model.neighbor_ids(Xq, 5), expected)
        store = model.tree_.pixels
        for node in model.tree_.nodes_:
            if node.is_leaf and node.size_:
                ids, x = node.ids_[:node.size_], node.x_[:node.size_]
                exact = store.exact[ids]
                np.testing.assert_array_equal(exact, np.all(np.rint(x * 255) / 255 == x, axis=1))
                np.testing.assert_array_equal(store.bytes[ids][exact] / 255.0, x[exact])
    model.partial_fit(X[:5] + 0.01, y[:5])  # merged into byte prototypes, which stop being bytes
    assert not model.tree_.pixels.exact[:model.n_prototypes_].all()
    expected = np.sort(model.kneighbors(X[:20], n_neighbors=3, return_distance=False), axis=1)
    np.testing.assert_array_equal(model.neighbor_ids(X[:20], 3), expected)


def test_squared_distances_of_bytes_are_exact():
    from cortexdev.tree.pixels import as_bytes, squared_distances

    rng = np.random.default_rng(0)
    for d in (1, 255, 1023, 1024, 1025, 4800, 9999, 40000):
        prototypes = rng.integers(0, 256, (7, d)).astype(np.uint8)
        prototypes[0], query = 255, np.zeros(d, np.uint8)  # the largest terms
        expected = ((prototypes.astype(np.int64) - query) ** 2).sum(axis=1)
        got = squared_distances(prototypes, query, np.empty(7, np.int64))
        np.testing.assert_array_equal(got, expected)
    b, exact = as_bytes(np.array([[0.0, 1.0, 128 / 255], [0.5, 0.0, 1.0], [np.nextafter(1 / 255, 1), 0, 0]]))
    np.testing.assert_array_equal(b[0], [0, 255, 128])
    np.testing.assert_array_equal(exact, [True, False, False])


def test_balance_job_keeps_q_clusters_when_a_merge_changes_a_prototypes_class():
    """A merge averages a prototype's outputs, so its class can change while the balance job runs; the row no
    task then takes joins the statistics as a sample, not as a cluster q + 1 (a taught agent once saved such
    a leaf, which then failed to load)."""
    from cortexdev.tree.node import Node
    from cortexdev.tree.statistics import NodeStatistics

    rng = np.random.default_rng(0)
    q, n = 3, 30
    X = rng.normal(size=(n, 4))
    labels = np.array([0] * 26 + [1] * 4)  # class 0 gets 2 clusters (a k-means task), class 1 one (planned now)
    Y = np.eye(2)[labels]
    stats = NodeStatistics(n_clusters=q)
    node = Node.leaf(0, X, Y, np.arange(n), np.ones(n, np.int64), None, 1000)
    node.start_balance(True, q)
    assert node.balance_state_ == "clustering" and (node.balance_groups_[labels == 1] >= 0).all()
    node.y_[0] = [0.4, 0.6]  # a merge moved prototype 0 to class 1 before class 0's k-means ran
    while node.balance_state_ != "ready":
        node.balance_step(stats, seed=0, max_points=1000)
    built = node.balance_stats_
    assert built.n_clusters_ <= q
    built._check_state()
    assert built.counts_.sum() == n  # every prototype counted once, the moved one as a sample

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils.estimator_checks import check_estimator

from cortexdev import io
from cortexdev.data import natural_images
from cortexdev.layers import neighbourhood_offsets
from cortexdev.pathway import LITERAL, SensorimotorPathway, SparseCoder
from cortexdev.pathway.filters import develop_filters
from cortexdev.plasticity import AmnesicSchedule


def literal(**params):
    """The dissertation's pathway (first samples become the neurons, top-1 and its 3×3 neighbours, motor cosine)."""
    return SensorimotorPathway(**{**LITERAL, **params})


@pytest.fixture(scope="module")
def coder():
    bank, _ = develop_filters(
        natural_images("train"), n_neurons=64, n_samples=20_000, n_whitening_samples=10_000, min_updates=0, random_state=0
    )
    return SparseCoder(bank, k=14)


def blobs(n=200, d=6, n_classes=3, seed=0):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0, 3, (n_classes, d)) + 4
    y = rng.integers(0, n_classes, n)
    return centres[y] + rng.normal(0, 1, (n, d)), y


def windows(n=60, seed=0):
    """Two kinds of window: vertical bars (class 0) and horizontal bars (class 1), in noise."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 2, n)
    X = rng.random((n, 56, 56)) * 0.3
    for i in range(n):
        where = rng.integers(4, 40)
        if y[i] == 0:
            X[i, :, where : where + 6] += 0.7
        else:
            X[i, where : where + 6, :] += 0.7
    return X.reshape(n, -1), y


def naive_pathway(X, y, classes, grid=(3, 3), alpha=0.3, tied=False):
    """Alg. 1 written out: one sample, one neuron at a time (``tied``: layer 2's w_t is layer 3's w_b, transposed)."""
    schedule = AmnesicSchedule()
    rows, cols = grid
    n = rows * cols
    W2, T2, age2 = np.zeros((n, X.shape[1])), np.zeros((n, len(classes))), np.ones(n)
    W3, age3 = np.zeros((len(classes), n)), np.ones(len(classes))
    offsets = neighbourhood_offsets((3, 3))

    def cos(a, b):
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        return 0.0 if na == 0 or nb == 0 else a @ b / (na * nb)

    for t, (x, label) in enumerate(zip(X, y)):
        z = (classes == label).astype(float)
        initialising = t < n
        if initialising:
            W2[t], T2[t], age2[t] = x, z, 2
        elif tied:
            T2 = W3.T.copy()
        pre = np.array([(1 - alpha) * cos(W2[i], x) + alpha * cos(T2[i], z) for i in range(n)])
        allowed = np.arange(n) <= t
        winner = int(np.argmax(np.where(allowed, np.round(pre, 12), -np.inf)))
        r, c = divmod(winner, cols)
        firing = [(r + dr) * cols + (c + dc) for dr, dc, _ in offsets if 0 <= r + dr < rows and 0 <= c + dc < cols]
        y2 = np.zeros(n)
        y2[firing] = pre[firing]
        if not initialising:
            for i in firing:
                phi = schedule.learning_rate(age2[i])
                W2[i] = (1 - phi) * W2[i] + phi * y2[i] * x
                T2[i] = (1 - phi) * T2[i] + phi * y2[i] * z
                age2[i] += 1
        j = int(np.flatnonzero(z)[0])
        phi = schedule.learning_rate(age3[j])
        W3[j] = (1 - phi) * W3[j] + phi * y2
        age3[j] += 1
    if tied:
        T2 = W3.T.copy()
    return W2, T2, W3


def test_check_estimator():
    # The defaults (sparse coding off) pass every check, the all-zero rows of check_estimators_dtypes included.
    failures = check_estimator(SensorimotorPathway(), on_fail=None)
    failed = {f["check_name"]: str(f["exception"]) for f in failures if f["status"] == "failed"}
    assert not failed, failed


def test_untied_layers_match_algorithm_1_written_out():
    X, y = blobs(n=40, d=5, n_classes=2)
    model = literal(grid=(3, 3), sparse_coding=False, tied_weights=False).fit(X, y)
    W2, T2, W3 = naive_pathway(X, y, model.classes_)
    np.testing.assert_allclose(model.layer2_.bottom_up_, W2, atol=1e-10)
    np.testing.assert_allclose(model.layer2_.top_down_, T2, atol=1e-10)
    np.testing.assert_allclose(model.layer3_.bottom_up_, W3, atol=1e-10)


def test_tied_weights_match_algorithm_1_written_out():
    """The default: layer 2's top-down weights are the motor's bottom-up weights, transposed (chunked calls too)."""
    X, y = blobs(n=60, d=5, n_classes=3)
    model = literal(grid=(3, 3), sparse_coding=False)  # tied, the default
    model.partial_fit(X[:5], y[:5], classes=[0, 1, 2]).partial_fit(X[5:25], y[5:25]).partial_fit(X[25:], y[25:])
    W2, T2, W3 = naive_pathway(X, y, model.classes_, tied=True)
    np.testing.assert_allclose(model.layer2_.bottom_up_, W2, atol=1e-10)
    np.testing.assert_allclose(model.layer3_.bottom_up_, W3, atol=1e-10)
    np.testing.assert_array_equal(model.layer2_.top_down_, model.layer3_.bottom_up_.T)
    np.testing.assert_allclose(model.layer2_.top_down_, T2, atol=1e-10)
    untied = literal(grid=(3, 3), sparse_coding=False, tied_weights=False).fit(X, y)
    assert not np.allclose(untied.layer2_.top_down_, model.layer2_.top_down_)
    with pytest.raises(TypeError, match="tied_weights"):
        literal(tied_weights="yes").fit(X, y)


def test_first_samples_initialise_layer_2():
    X, y = blobs(n=30)
    model = literal(grid=(4, 4), sparse_coding=False).partial_fit(X[:10], y[:10])
    np.testing.assert_array_equal(model.layer2_.bottom_up_[:10], X[:10])
    assert model.n_initialised_ == 10 and np.all(model.layer2_.bottom_up_[10:] == 0)
    model.partial_fit(X[10:], y[10:])
    assert model.n_initialised_ == 16 and model.storage_elements == 16


def test_chunked_partial_fit_equals_fit():
    X, y = blobs(n=120)
    whole = literal(grid=(5, 5), sparse_coding=False).fit(X, y)
    chunks = literal(grid=(5, 5), sparse_coding=False)
    for part in np.array_split(np.arange(120), 7):
        chunks.partial_fit(X[part], y[part], classes=[0, 1, 2])
    np.testing.assert_allclose(chunks.layer2_.bottom_up_, whole.layer2_.bottom_up_, atol=1e-10)
    np.testing.assert_allclose(chunks.layer3_.bottom_up_, whole.layer3_.bottom_up_, atol=1e-10)
    np.testing.assert_array_equal(chunks.predict(X), whole.predict(X))


def test_k_above_one_while_layer_2_is_set_up():
    """The first samples have fewer than k set neurons: all of them fire, in one call or sample by sample."""
    X, y = blobs(n=80)
    X = np.abs(X) + 0.1  # positive inputs: every cosine between samples is positive
    params = dict(grid=(4, 4), k=3, neighbourhood=None, sparse_coding=False)
    for tied in (True, False):
        whole = literal(tied_weights=tied, **params).fit(X, y)
        steps = literal(tied_weights=tied, **params)
        for part in (*np.split(np.arange(4), 4), np.arange(4, 80)):
            steps.partial_fit(X[part], y[part], classes=[0, 1, 2])
        np.testing.assert_allclose(steps.layer2_.bottom_up_, whole.layer2_.bottom_up_, atol=1e-10)
        np.testing.assert_allclose(steps.layer3_.bottom_up_, whole.layer3_.bottom_up_, atol=1e-10)
    first_two = np.flatnonzero(y != y[0])[:1].tolist()
    pair = [0, *first_two]
    model = literal(tied_weights=False, **params).partial_fit(X[pair], y[pair], classes=[0, 1, 2])
    # The second sample's motor neuron learned (rate 1 at age 1) a response in which both set neurons fire.
    assert np.count_nonzero(model.layer3_.bottom_up_[np.searchsorted(model.classes_, y[pair[1]])]) == 2


def test_new_class_gets_a_new_motor_neuron():
    X, y = blobs(n=240, n_classes=3)
    model = literal(grid=(6, 6), sparse_coding=False)
    model.partial_fit(X[y != 1], y[y != 1])
    assert model.classes_.tolist() == [0, 2] and model.layer3_.n_neurons == 2 and model.layer2_.n_top == 2
    before = model.layer3_.bottom_up_.copy()
    model.partial_fit(X[y == 1], y[y == 1])
    assert model.classes_.tolist() == [0, 1, 2] and model.layer3_.bottom_up_.shape == (3, 36)
    np.testing.assert_array_equal(model.layer3_.bottom_up_[[0, 2]], before)  # old motor neurons untouched
    assert model.predict_proba(X).shape == (240, 3)
    assert model.score(X[y == 1], y[y == 1]) > 0.8


def test_sparse_pathway_learns_windows_and_round_trips(coder, tmp_path):
    X, y = windows(80)
    model = literal(grid=(5, 5), coder=coder).fit(X[:60], y[:60])
    assert model.layer2_.n_inputs == 36 * 64
    assert model.score(X[60:], y[60:]) >= 0.9
    io.save(model, tmp_path / "pathway.safetensors")
    again = io.load(tmp_path / "pathway.safetensors")
    np.testing.assert_array_equal(again.predict_proba(X), model.predict_proba(X))
    np.testing.assert_array_equal(clone(model).fit(X[:60], y[:60]).predict(X), model.predict(X))


def test_switches(coder):
    X, y = windows(40)
    off = literal(grid=(4, 4), coder=coder, top_down=False).fit(X, y)
    assert off.layer2_.top_down_ is None and off.layer2_.alpha == 0.0
    raw = literal(grid=(4, 4), sparse_coding=False).fit(X, y)
    assert raw.layer2_.n_inputs == 56 * 56


def test_bad_input_leaves_the_model_unchanged(coder):
    X, y = windows(30)
    model = literal(grid=(4, 4), coder=coder).fit(X, y)
    state = {key: np.copy(value) for key, value in vars(model.layer2_).items() if key.endswith("_") and value is not None}
    bad_nan = X.copy()
    bad_nan[3, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.partial_fit(bad_nan, y)
    with pytest.raises(ValueError, match="features"):
        model.partial_fit(np.ones((2, 28 * 28)), [0, 1])
    with pytest.raises(ValueError, match="Unknown label type"):
        model.partial_fit(X[:2], [0.5, 1.5])
    fresh = literal(grid=(4, 4), coder=coder)
    with pytest.raises(ValueError, match=r"\(n, 56, 56\)"):
        fresh.fit(np.ones((3, 100)), [0, 1, 0])
    assert not hasattr(fresh, "n_features_in_") and not hasattr(fresh, "classes_")
    for key, value in state.items():
        np.testing.assert_array_equal(getattr(model.layer2_, key), value)
    assert model.classes_.tolist() == [0, 1] and model.n_samples_seen_ == 30
    # A uniform (grey) or blank window is legal: its sparse code is zero, it teaches nothing and gets uniform odds.
    blank = np.stack([np.full(56 * 56, 0.5), np.zeros(56 * 56)])
    model.partial_fit(blank, [0, 1])
    for key, value in state.items():
        np.testing.assert_array_equal(getattr(model.layer2_, key), value)
    assert model.n_samples_seen_ == 32
    np.testing.assert_array_equal(model.predict_proba(blank), np.full((2, 2), 0.5))
    with pytest.raises(ValueError, match="grid"):
        literal(grid=(0, 3)).fit(X, y)
    with pytest.raises(TypeError, match="coder"):
        literal(coder="filters").fit(X, y)


# ------------------------------------------------- recruitment by error and fair share, population read-out
def naive_fair(X, y, classes, n_neurons, alpha=0.3):
    """layers.growth's recruitment written out, one neuron at a time (k = 1, no neighbourhood, tied weights)."""
    schedule = AmnesicSchedule()
    W2, age2 = np.zeros((n_neurons, X.shape[1])), np.ones(n_neurons, dtype=int)
    W3, age3 = np.zeros((len(classes), n_neurons)), np.ones(len(classes), dtype=int)
    used = 0

    def cos(a, b):
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        return 0.0 if na == 0 or nb == 0 else a @ b / (na * nb)

    def owner(i):
        return int(np.argmax(W3[:, i])) if W3[:, i].max() > 0 else -1

    for x, label in zip(X, y):
        c = int(np.searchsorted(classes, label))
        owners = [owner(i) for i in range(used)]
        count = np.bincount([o for o in owners if o >= 0], minlength=len(classes))
        bottom = np.array([cos(W2[i], x) for i in range(used)])
        winner = int(np.argmax(np.round(bottom, 12))) if used else -1
        seen = np.count_nonzero(count) + (count[c] == 0)
        y2 = np.zeros(n_neurons)
        if winner < 0 or owners[winner] != c or count[c] * seen < n_neurons:
            if used < n_neurons:
                j, used = used, used + 1
            else:
                big = int(np.argmax(count))
                members = [i for i in range(used) if owners[i] == big]
                j = min(members, key=lambda i: (age2[i], i))
                if len(members) > 1:
                    nearest = max((i for i in members if i != j), key=lambda i: (round(cos(W2[i], W2[j]), 12), -i))
                    a, b = age2[nearest] - 1, age2[j] - 1
                    W2[nearest] = (a * W2[nearest] + b * W2[j]) / (a + b)
                    age2[nearest] += age2[j] - 1
                    W3[:, nearest] += W3[:, j]
                W3[:, j] = 0
            W2[j], age2[j], y2[j] = x, 2, 1.0
        else:
            top = np.array([W3[c, i] / np.linalg.norm(W3[:, i]) for i in range(used)])
            pre = (1 - alpha) * bottom + alpha * top
            i = int(np.argmax(np.round(pre, 12)))
            y2[i] = pre[i]
            phi = schedule.learning_rate(age2[i])
            W2[i] = (1 - phi) * W2[i] + phi * pre[i] * x
            age2[i] += 1
        phi = schedule.learning_rate(age3[c])
        W3[c] = (1 - phi) * W3[c] + phi * y2
        age3[c] += 1
    return W2, W3, age2, used


def test_fair_recruitment_matches_the_rule_written_out():
    """Recruitment on error and below the fair share, and merging once full, against a plain-Python loop."""
    X, y = blobs(n=150, d=4, n_classes=3, seed=1)
    order = np.argsort(y, kind="stable")  # classes one after another: the layer fills, then merges
    X, y = X[order], y[order]
    model = SensorimotorPathway(grid=(3, 4), centre=False)
    model.partial_fit(X[:40], y[:40], classes=[0, 1, 2]).partial_fit(X[40:], y[40:])
    W2, W3, ages, used = naive_fair(X, y, model.classes_, 12)
    assert model.n_initialised_ == used == 12
    np.testing.assert_allclose(model.layer2_.bottom_up_, W2, atol=1e-10)
    np.testing.assert_allclose(model.layer3_.bottom_up_, W3, atol=1e-10)
    np.testing.assert_array_equal(model.layer2_.ages_, ages)
    np.testing.assert_array_equal(model.layer2_.top_down_, model.layer3_.bottom_up_.T)


def test_classes_met_late_get_their_share():
    """Classes one task at a time: the first-samples rule spends every neuron on the first task, so the later tasks
    have none of their own; fair recruitment learns them as well as from a shuffled stream."""
    X, y = blobs(n=600, d=6, n_classes=6, seed=2)
    order = np.argsort(y // 2, kind="stable")
    X, y = X[order], y[order]
    fair = SensorimotorPathway(grid=(6, 6), centre=False).fit(X, y)
    first = literal(grid=(6, 6), sparse_coding=False, neighbourhood=None).fit(X, y)
    owners = np.argmax(fair.layer3_.bottom_up_, axis=0)
    assert np.bincount(owners, minlength=6).min() >= 36 // 6 - 1
    shuffled = np.random.default_rng(0).permutation(600)
    again = SensorimotorPathway(grid=(6, 6), centre=False).fit(X[shuffled], y[shuffled])
    assert fair.score(X, y) >= again.score(X, y) - 0.03
    later = y >= 2
    assert first.score(X[later], y[later]) < fair.score(X[later], y[later]) - 0.3


def test_population_read_out_against_numpy():
    X, y = blobs(n=200, d=8, n_classes=4, seed=3)
    model = SensorimotorPathway(grid=(4, 5), readout_k=4, sharpness=30.0, centre=True).fit(X[:150], y[:150])
    S = X[150:] - X[150:].mean(axis=1, keepdims=True)
    W = model.layer2_.bottom_up_[: model.n_initialised_]
    C = 0.7 * (S @ W.T) / np.outer(np.linalg.norm(S, axis=1), np.linalg.norm(W, axis=1))
    top = np.argsort(-C, axis=1, kind="stable")[:, :4]
    c = np.take_along_axis(C, top, 1)
    Y = np.zeros((50, 20))
    np.put_along_axis(Y, top, np.exp(30.0 * (c - c[:, :1])), 1)
    np.testing.assert_allclose(model.layer2_response(X[150:]), Y, atol=1e-12)
    W3 = model.layer3_.bottom_up_
    votes = Y @ (W3 / np.linalg.norm(W3, axis=0)).T
    np.testing.assert_allclose(model.motor_response(X[150:]), votes, atol=1e-12)
    np.testing.assert_array_equal(model.predict(X[150:]), model.classes_[np.argmax(votes, axis=1)])


def test_any_image_size_and_blank_images(coder):
    """28×28 images as they come, with or without sparse coding; blank images are legal and teach nothing."""
    rng = np.random.default_rng(4)
    y = rng.integers(0, 2, 80)
    X = rng.random((80, 28, 28)) * 0.2
    for i in range(80):
        X[i, :, 10:16] += 0.8 * (y[i] == 0)
        X[i, 10:16, :] += 0.8 * (y[i] == 1)
    X = X.reshape(80, -1)
    blank = np.zeros((3, 28 * 28))
    small = SparseCoder(coder.filter_bank, k=14, window_size=28, stagger=4)
    for params in ({}, {"sparse_coding": True, "coder": small}):
        model = SensorimotorPathway(grid=(5, 5), **params)
        model.fit(np.vstack([blank[:1], X[:60]]), np.r_[0, y[:60]])
        assert model.n_samples_seen_ == 61 and model.score(X[60:], y[60:]) >= 0.9
        np.testing.assert_array_equal(model.predict_proba(blank), np.full((3, 2), 0.5))
    default = SensorimotorPathway(sparse_coding=True)
    default.n_features_in_ = 28 * 28  # without a coder, the default bank codes windows of the fitted side
    assert default.layer1.window_size == 28
    default.n_features_in_ = 28 * 29
    with pytest.raises(ValueError, match="square"):
        default.layer1


def test_a_size_changed_by_set_params_after_fit_is_refused_until_fit_builds_anew():
    rng = np.random.default_rng(0)
    X, y = rng.random((60, 64)), np.arange(60) % 3
    net = SensorimotorPathway(grid=(4, 5)).fit(X, y)
    before = net.predict(X)
    weights = net.layer2_.bottom_up_.copy()
    for params, words in (({"grid": (5, 5)}, "built as"), ({"top_down": False, "recruit": "first"}, "top-down"),
                          ({"readout_k": "x"}, "readout_k")):
        old = {name: getattr(net, name) for name in params}
        net.set_params(**params)
        for call in (lambda: net.predict(X), lambda: net.partial_fit(X[:3], y[:3])):
            with pytest.raises(ValueError, match=words):
                call()
        net.set_params(**old)
    np.testing.assert_array_equal(net.layer2_.bottom_up_, weights)
    np.testing.assert_array_equal(net.predict(X), before)
    assert net.set_params(grid=(5, 5)).fit(X, y).layer2_.grid[:2] == (5, 5)

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils.estimator_checks import check_estimator

from cortexdev import io
from cortexdev.data import natural_images
from cortexdev.layers import neighbourhood_offsets
from cortexdev.pathway import SensorimotorPathway, SparseCoder
from cortexdev.pathway.filters import develop_filters
from cortexdev.plasticity import AmnesicSchedule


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
    # check_estimators_dtypes feeds an all-zero integer row, whose cosine is undefined: it must fail with our message.
    failures = check_estimator(SensorimotorPathway(sparse_coding=False), on_fail=None)
    failed = {f["check_name"]: str(f["exception"]) for f in failures if f["status"] == "failed"}
    assert set(failed) <= {"check_estimators_dtypes"}, failed
    assert all("all-zero" in message for message in failed.values())


def test_untied_layers_match_algorithm_1_written_out():
    X, y = blobs(n=40, d=5, n_classes=2)
    model = SensorimotorPathway(grid=(3, 3), sparse_coding=False, tied_weights=False).fit(X, y)
    W2, T2, W3 = naive_pathway(X, y, model.classes_)
    np.testing.assert_allclose(model.layer2_.bottom_up_, W2, atol=1e-10)
    np.testing.assert_allclose(model.layer2_.top_down_, T2, atol=1e-10)
    np.testing.assert_allclose(model.layer3_.bottom_up_, W3, atol=1e-10)


def test_tied_weights_match_algorithm_1_written_out():
    """The default: layer 2's top-down weights are the motor's bottom-up weights, transposed (chunked calls too)."""
    X, y = blobs(n=60, d=5, n_classes=3)
    model = SensorimotorPathway(grid=(3, 3), sparse_coding=False)  # tied, the default
    model.partial_fit(X[:5], y[:5], classes=[0, 1, 2]).partial_fit(X[5:25], y[5:25]).partial_fit(X[25:], y[25:])
    W2, T2, W3 = naive_pathway(X, y, model.classes_, tied=True)
    np.testing.assert_allclose(model.layer2_.bottom_up_, W2, atol=1e-10)
    np.testing.assert_allclose(model.layer3_.bottom_up_, W3, atol=1e-10)
    np.testing.assert_array_equal(model.layer2_.top_down_, model.layer3_.bottom_up_.T)
    np.testing.assert_allclose(model.layer2_.top_down_, T2, atol=1e-10)
    untied = SensorimotorPathway(grid=(3, 3), sparse_coding=False, tied_weights=False).fit(X, y)
    assert not np.allclose(untied.layer2_.top_down_, model.layer2_.top_down_)
    with pytest.raises(TypeError, match="tied_weights"):
        SensorimotorPathway(tied_weights="yes").fit(X, y)


def test_first_samples_initialise_layer_2():
    X, y = blobs(n=30)
    model = SensorimotorPathway(grid=(4, 4), sparse_coding=False).partial_fit(X[:10], y[:10])
    np.testing.assert_array_equal(model.layer2_.bottom_up_[:10], X[:10])
    assert model.n_initialised_ == 10 and np.all(model.layer2_.bottom_up_[10:] == 0)
    model.partial_fit(X[10:], y[10:])
    assert model.n_initialised_ == 16 and model.storage_elements == 16


def test_chunked_partial_fit_equals_fit():
    X, y = blobs(n=120)
    whole = SensorimotorPathway(grid=(5, 5), sparse_coding=False).fit(X, y)
    chunks = SensorimotorPathway(grid=(5, 5), sparse_coding=False)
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
        whole = SensorimotorPathway(tied_weights=tied, **params).fit(X, y)
        steps = SensorimotorPathway(tied_weights=tied, **params)
        for part in (*np.split(np.arange(4), 4), np.arange(4, 80)):
            steps.partial_fit(X[part], y[part], classes=[0, 1, 2])
        np.testing.assert_allclose(steps.layer2_.bottom_up_, whole.layer2_.bottom_up_, atol=1e-10)
        np.testing.assert_allclose(steps.layer3_.bottom_up_, whole.layer3_.bottom_up_, atol=1e-10)
    first_two = np.flatnonzero(y != y[0])[:1].tolist()
    pair = [0, *first_two]
    model = SensorimotorPathway(tied_weights=False, **params).partial_fit(X[pair], y[pair], classes=[0, 1, 2])
    # The second sample's motor neuron learned (rate 1 at age 1) a response in which both set neurons fire.
    assert np.count_nonzero(model.layer3_.bottom_up_[np.searchsorted(model.classes_, y[pair[1]])]) == 2


def test_new_class_gets_a_new_motor_neuron():
    X, y = blobs(n=240, n_classes=3)
    model = SensorimotorPathway(grid=(6, 6), sparse_coding=False)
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
    model = SensorimotorPathway(grid=(5, 5), coder=coder).fit(X[:60], y[:60])
    assert model.layer2_.n_inputs == 36 * 64
    assert model.score(X[60:], y[60:]) >= 0.9
    io.save(model, tmp_path / "pathway.safetensors")
    again = io.load(tmp_path / "pathway.safetensors")
    np.testing.assert_array_equal(again.predict_proba(X), model.predict_proba(X))
    np.testing.assert_array_equal(clone(model).fit(X[:60], y[:60]).predict(X), model.predict(X))


def test_switches(coder):
    X, y = windows(40)
    off = SensorimotorPathway(grid=(4, 4), coder=coder, top_down=False).fit(X, y)
    assert off.layer2_.top_down_ is None and off.layer2_.alpha == 0.0
    raw = SensorimotorPathway(grid=(4, 4), sparse_coding=False).fit(X, y)
    assert raw.layer2_.n_inputs == 56 * 56


def test_bad_input_leaves_the_model_unchanged(coder):
    X, y = windows(30)
    model = SensorimotorPathway(grid=(4, 4), coder=coder).fit(X, y)
    state = {key: np.copy(value) for key, value in vars(model.layer2_).items() if key.endswith("_") and value is not None}
    bad_nan = X.copy()
    bad_nan[3, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.partial_fit(bad_nan, y)
    with pytest.raises(ValueError, match="features"):
        model.partial_fit(np.ones((2, 28 * 28)), [0, 1])
    grey = np.full((2, 56 * 56), 0.5)
    with pytest.raises(ValueError, match="all-zero sparse code"):
        model.partial_fit(grey, [0, 1])
    with pytest.raises(ValueError, match="Unknown label type"):
        model.partial_fit(X[:2], [0.5, 1.5])
    fresh = SensorimotorPathway(grid=(4, 4), coder=coder)
    with pytest.raises(ValueError, match=r"\(n, 56, 56\)"):
        fresh.fit(np.ones((3, 100)), [0, 1, 0])
    assert not hasattr(fresh, "n_features_in_") and not hasattr(fresh, "classes_")
    for key, value in state.items():
        np.testing.assert_array_equal(getattr(model.layer2_, key), value)
    assert model.classes_.tolist() == [0, 1] and model.n_samples_seen_ == 30
    with pytest.raises(ValueError, match="grid"):
        SensorimotorPathway(grid=(0, 3)).fit(X, y)
    with pytest.raises(TypeError, match="coder"):
        SensorimotorPathway(coder="filters").fit(X, y)

import numpy as np
import pytest

from cortexdev.layers import InPlaceLayer, neighbourhood_offsets
from cortexdev.plasticity import AmnesicSchedule, learning_rate


def naive_online(layer_params, X, Z=None, local=False):
    """A per-neuron, per-sample reference of Alg. 1 (pre-response, top-k + neighbours, Eq. 4.11)."""
    ref = InPlaceLayer(**layer_params).initialize()
    W = ref.bottom_up_.copy()
    T = None if ref.top_down_ is None else ref.top_down_.copy()
    ages = ref.ages_.copy()
    rows, cols, depth = ref.grid_shape
    n = rows * cols * depth
    alpha, k = ref.alpha, ref.k
    hood = ref.neighbourhood or (1, 1, 1)
    hood = tuple(hood) + (1,) * (3 - len(hood))
    schedule = ref.schedule or AmnesicSchedule()
    responses = []
    for t in range(len(X)):
        pre = np.zeros(n)
        for i in range(n):
            x = X[t, i] if local else X[t]
            nw, nx = np.linalg.norm(W[i]), np.linalg.norm(x)
            b = 0.0 if nw == 0 or nx == 0 else W[i] @ x / (nw * nx)
            td = 0.0
            if Z is not None:
                nt, nz = np.linalg.norm(T[i]), np.linalg.norm(Z[t])
                td = 0.0 if nt == 0 or nz == 0 else T[i] @ Z[t] / (nt * nz)
            pre[i] = (1 - alpha) * b + alpha * td
        order = sorted(range(n), key=lambda i: (-round(pre[i], 12), i))
        winners = order[:k]
        fire = set()
        for w in winners:
            r, c, d = np.unravel_index(w, (rows, cols, depth))
            for dr in range(-(hood[0] // 2), hood[0] // 2 + 1):
                for dc in range(-(hood[1] // 2), hood[1] // 2 + 1):
                    for dd in range(-(hood[2] // 2), hood[2] // 2 + 1):
                        rr, cc, de = r + dr, c + dc, d + dd
                        if 0 <= rr < rows and 0 <= cc < cols and 0 <= de < depth:
                            fire.add(int(np.ravel_multi_index((rr, cc, de), (rows, cols, depth))))
        y = np.zeros(n)
        for i in fire:
            y[i] = pre[i]
            phi = learning_rate(ages[i], schedule)
            x = X[t, i] if local else X[t]
            W[i] = (1 - phi) * W[i] + phi * y[i] * x
            if Z is not None:
                T[i] = (1 - phi) * T[i] + phi * y[i] * Z[t]
            ages[i] += 1
        responses.append(y)
    return np.array(responses), W, T, ages


CASES = [
    dict(grid=(4, 5, 1), n_inputs=6, k=1),
    dict(grid=(4, 5, 2), n_inputs=6, k=3, neighbourhood=(3, 3, 1)),
    dict(grid=(5, 5), n_inputs=6, n_top=3, alpha=0.3, k=1, neighbourhood=(3, 3)),
    dict(grid=(3, 4, 3), n_inputs=5, n_top=2, alpha=0.25, k=2, neighbourhood=(3, 3, 3), init="uniform"),
]


@pytest.mark.parametrize("params", CASES)
def test_update_equals_naive_per_neuron_loop(params):
    rng = np.random.default_rng(3)
    params = dict(params, random_state=7)
    X = rng.standard_normal((40, params["n_inputs"]))
    Z = rng.random((40, params["n_top"])) if params.get("n_top") else None
    layer = InPlaceLayer(**params)
    responses = layer.update(X, Z)
    ref_y, ref_W, ref_T, ref_ages = naive_online(params, X, Z)
    np.testing.assert_allclose(responses, ref_y, atol=1e-12)
    np.testing.assert_allclose(layer.bottom_up_, ref_W, atol=1e-12)
    if Z is not None:
        np.testing.assert_allclose(layer.top_down_, ref_T, atol=1e-12)
    np.testing.assert_array_equal(layer.ages_, ref_ages)


def test_local_receptive_fields_equal_naive_loop():
    rng = np.random.default_rng(4)
    params = dict(grid=(3, 3, 2), n_inputs=5, k=1, neighbourhood=(3, 3, 1), random_state=1)
    layer = InPlaceLayer(**params)
    X = rng.standard_normal((25, layer.n_neurons, 5))
    X[0, 3] = 0.0  # one neuron's own window is blank: its cosine is 0, not NaN
    responses = layer.update(X)
    ref_y, ref_W, _, ref_ages = naive_online(params, X, local=True)
    np.testing.assert_allclose(responses, ref_y, atol=1e-12)
    np.testing.assert_allclose(layer.bottom_up_, ref_W, atol=1e-12)
    np.testing.assert_array_equal(layer.ages_, ref_ages)


def test_batched_respond_equals_per_sample():
    rng = np.random.default_rng(5)
    layer = InPlaceLayer(grid=(6, 6, 1), n_inputs=8, n_top=4, alpha=0.3, k=2, neighbourhood=(3, 3), random_state=0)
    X, Z = rng.standard_normal((30, 8)), rng.random((30, 4))
    batched = layer.respond(X, Z)
    single = np.vstack([layer.respond(X[i], Z[i : i + 1]) for i in range(30)])
    np.testing.assert_allclose(batched, single)
    # compete + learn on a batch equals sequential learning with those responses
    a = InPlaceLayer(**layer.get_params()).initialize()
    b = InPlaceLayer(**layer.get_params()).initialize()
    a.learn(X, Z, batched)
    for i in range(30):
        b.learn(X[i], Z[i : i + 1], batched[i : i + 1])
    np.testing.assert_array_equal(a.bottom_up_, b.bottom_up_)
    np.testing.assert_array_equal(a.ages_, b.ages_)


def test_only_firing_neurons_and_their_ages_change():
    rng = np.random.default_rng(6)
    layer = InPlaceLayer(grid=(8, 8, 1), n_inputs=10, k=1, neighbourhood=(3, 3), random_state=2).initialize()
    W0, A0 = layer.bottom_up_.copy(), layer.ages_.copy()
    x = rng.standard_normal((1, 10))
    y = layer.update(x)[0]
    fired = y != 0
    assert 4 <= fired.sum() <= 9  # a 3x3 box, clipped at the grid border
    changed = np.any(layer.bottom_up_ != W0, axis=1)
    np.testing.assert_array_equal(changed, fired)
    np.testing.assert_array_equal(layer.ages_ - A0, fired.astype(int))
    # Age 1 -> Phi = 1: a first update replaces the weights by y x.
    np.testing.assert_allclose(layer.bottom_up_[fired], y[fired, None] * x)


def test_neighbours_form_a_box_around_the_winner():
    layer = InPlaceLayer(grid=(5, 5, 3), n_inputs=2, neighbourhood=(3, 3, 1), random_state=0).initialize()
    pre = np.full((1, 75), -1.0)
    winner = np.ravel_multi_index((0, 2, 1), (5, 5, 3))
    pre[0, winner] = 1.0
    fired = np.argwhere(layer.firing(pre)[0].reshape(5, 5, 3))
    assert {tuple(c) for c in fired} == {(r, c, 1) for r in (0, 1) for c in (1, 2, 3)}
    assert len(neighbourhood_offsets((3, 3, 3))) == 27


def test_candidates_restrict_the_winner():
    layer = InPlaceLayer(grid=(4, 4, 1), n_inputs=2, random_state=0)
    pre = np.arange(16.0)[None, :]
    allowed = np.zeros((1, 16), dtype=bool)
    allowed[0, [2, 5]] = True
    assert np.flatnonzero(layer.compete(pre, candidates=allowed)[0]).tolist() == [5]


def test_same_seed_bit_identical_different_seed_differs():
    rng = np.random.default_rng(8)
    X = rng.standard_normal((200, 16))

    def run(seed):
        layer = InPlaceLayer(grid=(6, 6, 1), n_inputs=16, k=2, neighbourhood=(3, 3), random_state=seed)
        layer.update(X)
        return layer

    a, b, c = run(11), run(11), run(12)
    assert a.bottom_up_.tobytes() == b.bottom_up_.tobytes()
    np.testing.assert_array_equal(a.ages_, b.ages_)
    assert a.bottom_up_.tobytes() != c.bottom_up_.tobytes()


def test_zero_input_raises_and_leaves_layer_unchanged():
    layer = InPlaceLayer(grid=(3, 3), n_inputs=4, random_state=0)
    layer.update(np.ones((2, 4)))
    W, A = layer.bottom_up_.copy(), layer.ages_.copy()
    bad = np.ones((3, 4))
    bad[1] = 0.0
    with pytest.raises(ValueError, match=r"sample\(s\) \[1\] are all zero"):
        layer.update(bad)
    with pytest.raises(ValueError, match="all zero"):
        layer.pre_response(np.zeros(4))
    with pytest.raises(ValueError, match=r"shape \(n_samples, 4\)"):
        layer.update(np.ones((2, 5)))
    with pytest.raises(ValueError, match="NaN"):
        layer.update(np.array([[1.0, np.nan, 0, 0]]))
    with pytest.raises(ValueError, match="empty"):
        layer.update(np.ones((0, 4)))
    with pytest.raises(TypeError, match="numeric"):
        layer.update(np.array([["a", "b", "c", "d"]]))
    with pytest.raises(ValueError, match="no top-down"):
        layer.update(np.ones((1, 4)), np.ones((1, 2)))
    np.testing.assert_array_equal(layer.bottom_up_, W)
    np.testing.assert_array_equal(layer.ages_, A)
    assert np.all(np.isfinite(layer.bottom_up_))


def test_zero_weight_neuron_has_zero_cosine_not_nan():
    layer = InPlaceLayer(grid=(2, 2), n_inputs=3, init="zeros").initialize()
    pre = layer.pre_response(np.array([[1.0, 2.0, 3.0]]))
    np.testing.assert_array_equal(pre, 0.0)


def test_silent_top_down_contributes_nothing():
    rng = np.random.default_rng(9)
    layer = InPlaceLayer(grid=(3, 3), n_inputs=4, n_top=2, alpha=0.3, random_state=0)
    X = rng.standard_normal((5, 4))
    np.testing.assert_allclose(layer.pre_response(X, np.zeros((5, 2))), layer.pre_response(X))
    np.testing.assert_allclose(layer.pre_response(X), 0.7 * layer.bottom_up_response(X))


@pytest.mark.parametrize(
    "params, message",
    [
        (dict(grid=(0, 3)), "grid"),
        (dict(grid=(3, 3), k=10), "exceeds"),
        (dict(alpha=1.5), "alpha"),
        (dict(alpha=0.3), "n_top=0"),
        (dict(neighbourhood=(2, 2)), "odd"),
        (dict(init="ones"), "init"),
    ],
)
def test_bad_parameters(params, message):
    with pytest.raises(ValueError, match=message):
        InPlaceLayer(**params).initialize()


def test_winner_learns_a_repeated_pattern():
    """A property of Eq. 4.11: a neuron that keeps winning one pattern converges to it (cosine 1)."""
    rng = np.random.default_rng(10)
    patterns = rng.standard_normal((3, 20))
    layer = InPlaceLayer(grid=(4, 4), n_inputs=20, random_state=0)
    X = patterns[rng.integers(0, 3, size=600)] + 0.05 * rng.standard_normal((600, 20))
    layer.update(X)
    best = (layer.respond(patterns) != 0).argmax(axis=1)
    cos = np.sum(layer.bottom_up_[best] * patterns, axis=1) / (
        np.linalg.norm(layer.bottom_up_[best], axis=1) * np.linalg.norm(patterns, axis=1)
    )
    assert np.all(cos > 0.99)


def test_a_size_parameter_changed_after_the_weights_exist_is_refused_before_the_kernels_run():
    """set_params(grid=...) after initialisation: the kernels index by grid and arrays, so the layer refuses."""
    layer = InPlaceLayer(grid=(4, 4, 1), n_inputs=3, neighbourhood=(3, 3), random_state=0)
    X = np.random.default_rng(0).random((5, 3))
    layer.update(X)
    before = layer.bottom_up_.copy(), layer.ages_.copy()
    for change in ({"grid": (8, 8, 1)}, {"n_inputs": 4}, {"n_top": 2, "alpha": 0.3}):
        layer.set_params(**change)
        with pytest.raises(ValueError, match="size parameter changed"):
            layer.update(X if "n_inputs" not in change else np.ones((1, 4)))
        np.testing.assert_array_equal(layer.bottom_up_, before[0])
        np.testing.assert_array_equal(layer.ages_, before[1])
        layer.set_params(grid=(4, 4, 1), n_inputs=3, n_top=0, alpha=0.0)
    layer.set_params(grid=(8, 8, 1)).initialize()  # starting again is allowed
    assert layer.update(X).shape == (5, 64)

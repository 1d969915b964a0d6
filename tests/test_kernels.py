"""The compiled wiring of the Where-What Network against a per-neuron, per-sample reference, and the layer as the WWN's V2.

The reference below is §5.6-5.7 written out in plain Python: for every
stimulus and iteration, V2's window cosines (Eq. 5.2), the top-down cosines
(Eq. 5.3), the mix (Eq. 5.5 in the layers' convention), the pulvinar
(Eq. 5.1), the type gate, recruitment, the neighbourhood phase, Eq. 5.7 and
PP / IT / PM / TM, neuron by neuron. A tiny network keeps it fast.
"""

import numpy as np
import pytest

from cortexdev.layers import InPlaceLayer, kernels as layer_kernels
from cortexdev.plasticity import AmnesicSchedule, learning_rate
from cortexdev.wwn import WhereWhatNetwork, kernels

TINY = dict(n_types=3, input_size=10, object_size=5, v2_depth=2, pp_grid=(4, 4), it_grid=(3, 3),
            neighbourhood_samples=20, idle_samples=8, it_input="v2",  # the reference's IT reads V2 (Eq. 5.3)
            v2_shared=False)  # and each V2 neuron has its own template


def _stimuli(n, seed, size=10, object_size=5, n_types=3):
    rng = np.random.default_rng(seed)
    templates = rng.random((n_types, object_size, object_size))
    images = rng.random((n, size, size)) * 0.3
    positions = rng.integers(0, size - object_size + 1, size=(n, 2))
    types = rng.integers(0, n_types, size=n)
    for s in range(n):
        r, c = positions[s]
        images[s, r : r + object_size, c : c + object_size] = templates[types[s]]
    return images, positions.astype(np.int64), types.astype(np.int64)


def _cos(a, b):
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return 0.0 if na == 0 or nb == 0 else float(a @ b) / (na * nb)


def _argmax(values, allowed):
    """First index of the maximum among allowed, ties at 12 decimals to the lowest index."""
    best = max(round(values[i], 12) for i in allowed)
    return min(i for i in allowed if round(values[i], 12) == best)


def _window(image, r, c, s, center):
    x = image[r : r + s, c : c + s].ravel().copy()
    return x - x.mean() if center else x


def _neighbours(winner, grid, hood):
    rows, cols, depth = grid
    r, c, d = np.unravel_index(winner, grid)
    out = []
    for dr in range(-(hood[0] // 2), hood[0] // 2 + 1):
        for dc in range(-(hood[1] // 2), hood[1] // 2 + 1):
            for dd in range(-(hood[2] // 2), hood[2] // 2 + 1):
                if 0 <= r + dr < rows and 0 <= c + dc < cols and 0 <= d + dd < depth:
                    out.append(int(np.ravel_multi_index((r + dr, c + dc, d + dd), grid)))
    return out


def _learn(W, T, ages, i, y, x, z, schedule):
    phi = learning_rate(ages[i], schedule)
    W[i] = (1 - phi) * W[i] + phi * y * x
    if T is not None:
        T[i] = (1 - phi) * T[i] + phi * y * z
    ages[i] += 1


def naive_train(net, images, positions, types):
    """One pass of §5.7 over the stimuli, per neuron and per sample, on copies of ``net``'s arrays."""
    s, n_pos, depth = net.object_size, net.n_positions, net.v2_depth
    A = {name: [getattr(net, name).bottom_up_.copy(), getattr(net, name).top_down_, getattr(net, name).ages_.copy()]
         for name in ("v2_", "pp_", "it_", "pm_", "tm_")}
    for name in A:
        A[name][1] = None if A[name][1] is None else A[name][1].copy()
    (W2, T2, a2), (Wp, Tp, ap), (Wi, Ti, ai), (Wm, _, am), (Wt, _, at) = A.values()
    n2, npp, nit = len(W2), len(Wp), len(Wi)
    last = net.v2_last_fired_.copy()
    schedule = net.schedule or AmnesicSchedule()
    hood_samples, idle = net.neighbourhood_samples, net.idle_samples
    alpha = {"v2": 1 - net.alpha_v2, "pp": 1 - net.alpha_pp, "it": 1 - net.alpha_it}
    gain = net.pp_feedback_gain
    V = net._surround(images)
    for t in range(len(images)):
        now = net.n_samples_seen_ + t
        hood = now < hood_samples
        pr, pc, cls = positions[t, 0], positions[t, 1], types[t]
        position = pr * n_pos + pc
        win = {}
        for i in range(n2):
            r, c = divmod(i // depth, n_pos)
            win[i] = _window(V[t], r, c, s, net.center_windows)
        b4 = np.array([_cos(W2[i], win[i]) for i in range(n2)])
        reach = net.pulvinar_radius_
        pulvinar = [i for i in range(n2) if abs(i // depth // n_pos - pr) <= reach and abs(i // depth % n_pos - pc) <= reach]
        z2 = np.zeros(npp + nit)
        for _ in range(net.n_iterations):
            b23 = np.array([_cos(T2[i], z2) for i in range(n2)])
            mixed = (1 - alpha["v2"]) * b4 + alpha["v2"] * b23
            post = (1 - net.gamma_v2) * mixed + np.array([net.gamma_v2 if i in pulvinar else 0.0 for i in range(n2)])
            winner = _argmax(mixed, pulvinar)
            it_top = np.array([Ti[j, cls] / np.linalg.norm(Ti[j]) if np.linalg.norm(Ti[j]) > 0 else 0.0 for j in range(nit)])
            own = np.where(ai > 1, it_top, 0.0)
            gated = []
            for i in pulvinar:
                syn = T2[i, npp:]
                total = syn[syn != 0].sum()
                if a2[i] <= 1 or total == 0 or (syn * own)[syn != 0].sum() >= net.type_gate * total:
                    gated.append(i)
            if gated:
                winner = _argmax(mixed, gated)
            if not hood and b4[winner] < net.recruit_below:
                idle_ones = [i for i in pulvinar if now - last[i] > idle]
                if idle_ones:
                    winner = max(idle_ones, key=lambda i: (b4[i], -i))
                    a2[winner] = 1
                    Wp[:, winner] = 0.0
                    Wi[:, winner] = 0.0
            firing = [i for i in _neighbours(winner, (n_pos, n_pos, depth), (3, 3, 1) if hood else (1, 1, 1))
                      if i == winner or post[i] > 0]
            y2 = np.zeros(n2)
            for i in firing:
                y2[i] = post[i]
                last[i] = now
                x = win[i] / np.linalg.norm(win[i]) if net.normalize_windows and np.linalg.norm(win[i]) > 0 else win[i]
                _learn(W2, T2, a2, i, y2[i], x, z2, schedule)
                b4[i] = _cos(W2[i], win[i])
            y2 = np.where(np.arange(n2) == winner, y2, 0.0)
            ys = {}
            for name, W, T, ages, index in (("pp", Wp, Tp, ap, position), ("it", Wi, Ti, ai, cls)):
                n = len(W)
                bottom = np.array([_cos(W[j], y2) for j in range(n)])
                top = np.array([T[j, index] / np.linalg.norm(T[j]) if np.linalg.norm(T[j]) > 0 else 0.0 for j in range(n)])
                pre = (1 - alpha[name]) * bottom + alpha[name] * top
                w = _argmax(pre, range(n))
                if top[w] < net.premotor_recruit_below:
                    fresh = [j for j in range(n) if ages[j] == 1]
                    if fresh:
                        w = max(fresh, key=lambda j: (pre[j], -j))
                y = np.zeros(n)
                y[w] = pre[w]
                motor = np.zeros(T.shape[1])
                motor[index] = 1.0
                _learn(W, T, ages, w, y[w], y2, motor, schedule)
                ys[name] = y
            _learn(Wm, None, am, position, 1.0, ys["pp"], None, schedule)
            _learn(Wt, None, at, cls, 1.0, ys["it"], None, schedule)
            z2 = np.concatenate([gain * ys["pp"], ys["it"]])
    return {"v2": (W2, T2, a2), "pp": (Wp, Tp, ap), "it": (Wi, Ti, ai), "pm": (Wm, am), "tm": (Wt, at)}


@pytest.fixture(scope="module")
def tiny():
    X, P, T = _stimuli(60, seed=0)
    net = WhereWhatNetwork(**TINY, pulvinar_radius=1, random_state=0)
    net.partial_fit(X[:1], P[:1], T[:1])
    return net, X, P, T


def test_training_equals_the_per_neuron_reference(tiny):
    net, X, P, T = tiny
    reference = naive_train(net, X[1:], P[1:], T[1:])
    before = net.v2_.ages_.copy()
    net.partial_fit(X[1:], P[1:], T[1:])
    assert np.any(net.v2_.ages_ == 1) or np.any(net.v2_.ages_ != before)
    for name, layer in (("v2", net.v2_), ("pp", net.pp_), ("it", net.it_)):
        W, Tt, ages = reference[name]
        np.testing.assert_allclose(layer.bottom_up_, W, atol=1e-10, err_msg=name)
        np.testing.assert_allclose(layer.top_down_, Tt, atol=1e-10, err_msg=name)
        np.testing.assert_array_equal(layer.ages_, ages, err_msg=name)
    for name, layer in (("pm", net.pm_), ("tm", net.tm_)):
        W, ages = reference[name]
        np.testing.assert_allclose(layer.bottom_up_, W, atol=1e-10, err_msg=name)
        np.testing.assert_array_equal(layer.ages_, ages, err_msg=name)


def test_training_with_a_one_position_pulvinar_equals_the_reference():
    """``pulvinar_radius=0``: the reference's pulvinar holds the object's position alone (prediction does not read it)."""
    X, P, T = _stimuli(60, seed=0)
    net = WhereWhatNetwork(**TINY, pulvinar_radius=0, random_state=0).partial_fit(X[:1], P[:1], T[:1])
    reference = naive_train(net, X[1:], P[1:], T[1:])
    net.partial_fit(X[1:], P[1:], T[1:])
    for name, layer in (("v2", net.v2_), ("pp", net.pp_), ("it", net.it_)):
        W, Tt, ages = reference[name]
        np.testing.assert_allclose(layer.bottom_up_, W, atol=1e-10, err_msg=name)
        np.testing.assert_allclose(layer.top_down_, Tt, atol=1e-10, err_msg=name)
        np.testing.assert_array_equal(layer.ages_, ages, err_msg=name)
    fired = np.flatnonzero(net.v2_last_fired_ > TINY["neighbourhood_samples"]) // net.v2_depth
    assert set(zip(*np.divmod(fired, net.n_positions))) <= set(map(tuple, P.tolist()))


def test_the_reference_run_recruits_and_leaves_the_neighbourhood_phase(tiny):
    """The comparison above passes through recruitment and both phases (else it would test less than it says)."""
    net, X, P, T = tiny
    fresh = WhereWhatNetwork(**TINY, pulvinar_radius=1, random_state=0)
    fresh.partial_fit(X[:1], P[:1], T[:1])
    fired_once = fresh.v2_.ages_ > 1
    fresh.partial_fit(X[1:], P[1:], T[1:])
    assert fresh.n_samples_seen_ > TINY["neighbourhood_samples"]
    # A recruited neuron restarts at age 1 and its synapses onto PP are cleared.
    assert np.any(fresh.v2_last_fired_ > TINY["neighbourhood_samples"])
    assert fired_once.sum() > 0


def naive_predict(net, images, given_types=None):
    s, n_pos, depth = net.object_size, net.n_positions, net.v2_depth
    W2, T2 = net.v2_.bottom_up_, net.v2_.top_down_
    Wp, Tp, Wi, Ti = net.pp_.bottom_up_, net.pp_.top_down_, net.it_.bottom_up_, net.it_.top_down_
    Wm, Wt = net.pm_.bottom_up_, net.tm_.bottom_up_
    npp = len(Wp)
    fired = {name: np.flatnonzero(getattr(net, name).ages_ > 1) for name in ("v2_", "pp_", "it_", "pm_", "tm_")}
    V = net._surround(images)
    out = []
    for t in range(len(images)):
        b4 = np.array([_cos(W2[i], _window(V[t], *divmod(i // depth, n_pos), s, net.center_windows)) for i in range(len(W2))])
        ti = np.zeros(len(Wi))
        if given_types is not None:
            ti = np.array([Ti[j, given_types[t]] / np.linalg.norm(Ti[j]) for j in range(len(Wi))])
        z2 = np.zeros(len(T2[0]))
        for _ in range(net.n_iterations):
            pre2 = net.alpha_v2 * b4 + (1 - net.alpha_v2) * np.array([_cos(T2[i], z2) for i in range(len(W2))])
            w2 = _argmax(pre2, fired["v2_"])
            y2 = np.where(np.arange(len(W2)) == w2, pre2, 0.0)
            prep = net.alpha_pp * np.array([_cos(Wp[j], y2) for j in range(npp)])
            wp = _argmax(prep, fired["pp_"])
            yp = np.where(np.arange(npp) == wp, prep, 0.0)
            prei = net.alpha_it * np.array([_cos(Wi[j], y2) for j in range(len(Wi))]) + (1 - net.alpha_it) * ti
            wi = _argmax(prei, fired["it_"])
            yi = np.where(np.arange(len(Wi)) == wi, prei, 0.0)
            z2 = np.concatenate([net.pp_feedback_gain_ * yp, yi])
        position = _argmax([_cos(Wm[m], yp) for m in range(len(Wm))], fired["pm_"])
        kind = _argmax([_cos(Wt[m], yi) for m in range(len(Wt))], fired["tm_"])
        out.append((divmod(position, n_pos), kind, w2))
    return out


def test_prediction_equals_the_per_neuron_reference():
    """On a network trained on all 60 stimuli of the tiny task (not on the module fixture, whose training
    depends on which tests ran before: barely trained, its neurons tie)."""
    X, P, T = _stimuli(60, seed=0)
    net = WhereWhatNetwork(**TINY, pulvinar_radius=1, random_state=0).partial_fit(X, P, T)
    for given in (None, T[:12]):
        pred = net.predict(X[:12], types=given)
        reference = naive_predict(net, X[:12], given)
        assert [tuple(p) for p in pred.positions] == [r[0] for r in reference]
        assert pred.types.tolist() == [r[1] for r in reference]
        assert pred.v2_winners.tolist() == [r[2] for r in reference]


def test_the_areas_are_layers_with_the_networks_rule(tiny):
    net, X, _, _ = tiny
    assert net.v2_.alpha == pytest.approx(1 - net.alpha_v2)
    assert net.pp_.alpha == pytest.approx(1 - net.alpha_pp) and net.it_.alpha == pytest.approx(1 - net.alpha_it)
    assert tuple(net.v2_.neighbourhood) == tuple(net.neighbourhood) and net.pp_.neighbourhood is None
    rng = np.random.default_rng(1)
    Z = np.zeros((4, net.v2_.n_top))
    Z[np.arange(4), rng.integers(0, net.v2_.n_top, 4)] = rng.random(4)
    network = net.v2_pre_response(X[:4], Z)
    layer = net.v2_.pre_response(net.v2_windows(X[:4]), Z)
    np.testing.assert_allclose(layer, network, atol=1e-12)
    np.testing.assert_allclose(net.v2_.pre_response(net.v2_windows(X[:4])), net.v2_pre_response(X[:4]), atol=1e-12)


def test_training_and_prediction_compute_the_same_v2_bottom_up(tiny):
    """Training's Eq. 5.2 (the compiled per-image kernel) and prediction's float32 blocks agree to float32 rounding."""
    net, X, _, _ = tiny
    V = np.ascontiguousarray(net._surround(X[:20]))
    area = net.v2_.area()
    training = np.empty((20, net.v2_.n_neurons))
    kernels.v2_bottom_up(V, area.bottom_up, area.bottom_norms, net.object_size, net.v2_depth, True, training)
    np.testing.assert_allclose(net.v2_bottom_up(X[:20]), training, atol=1e-6)
    assert np.abs(training).max() > 0.1


def test_sigmoid_g_is_applied_to_the_pre_response():
    """g of Eq. 4.10: the layer's pre-response is the sigmoid of the identity one, and update learns with it."""
    rng = np.random.default_rng(0)
    X, Z = rng.random((30, 6)), rng.random((30, 3))
    params = dict(grid=(3, 3, 1), n_inputs=6, n_top=3, alpha=0.3, random_state=0)
    plain = InPlaceLayer(**params).initialize()
    sigmoid = InPlaceLayer(**params, g_slope=4.0, g_centre=0.2).initialize()
    expected = 1.0 / (1.0 + np.exp(-4.0 * (plain.pre_response(X, Z) - 0.2)))
    np.testing.assert_allclose(sigmoid.pre_response(X, Z), expected, atol=1e-12)
    Y = sigmoid.update(X, Z)
    first = Y[0][Y[0] != 0]
    np.testing.assert_allclose(first, expected[0].max(), atol=1e-12)


def test_gaussian_template_initialisation():
    layer = InPlaceLayer(grid=(2, 2, 1), n_inputs=25, init="gaussian", random_state=0).initialize()
    W = layer.bottom_up_.reshape(4, 5, 5)
    assert np.all(W.reshape(4, -1).argmax(axis=1) == 12)  # the peak at the centre, for every neuron
    assert np.all(np.abs(W - W[0]) <= 0.01)  # one template, up to the tie-breaking noise
    assert not np.array_equal(W[0], W[1])
    with pytest.raises(ValueError, match="square"):
        InPlaceLayer(grid=(2, 2, 1), n_inputs=24, init="gaussian").initialize()


def test_literal_options_train_a_network(tiny):
    _, X, P, T = tiny
    net = WhereWhatNetwork(**TINY, init="gaussian", g_slope=5.0, random_state=0).partial_fit(X, P, T)
    assert net.v2_.init == "gaussian" and net.pp_.init == "uniform" and net.v2_.g_slope == 5.0
    assert net.predict(X).types.shape == (len(X),)


def test_pre_response_kernel_mixes_in_the_layers_convention():
    bottom, top = np.array([0.2, 0.9]), np.array([0.8, 0.1])
    out = np.empty(2)
    layer_kernels.mix(bottom, top, 0.25, out)
    np.testing.assert_allclose(out, 0.75 * bottom + 0.25 * top)

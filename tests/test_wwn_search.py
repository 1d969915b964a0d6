"""IT's search (``it_search``): V2 proposes places, IT's match chooses the attended window (issue 17)."""

import numpy as np
import pytest

from cortexdev import io
from cortexdev.data import natural_images, paper_objects, where_what_stimuli
from cortexdev.pathway.pooled import PooledCoder
from cortexdev.wwn import WhereWhatNetwork, recall


@pytest.fixture(scope="module")
def stimuli():
    objects, _, _ = paper_objects(with_masks=True)
    return where_what_stimuli(objects, natural_images("train"), rng=11)  # one epoch: each object at each place


@pytest.fixture(scope="module")
def test_stimuli():
    objects, _, _ = paper_objects(with_masks=True)
    return where_what_stimuli(objects, natural_images("test"), n=400, rng=12)


@pytest.fixture(scope="module")
def trained(stimuli):
    return WhereWhatNetwork(n_types=5, neighbourhood_samples=100, it_search=1, random_state=0).partial_fit(*stimuli)


def _greedy_reference(scores, n_pos, k, spacing):
    """The k best positions, each more than ``spacing`` (per axis) from the ones picked before, in a plain loop."""
    chosen = []
    for p in np.argsort(-scores, kind="stable"):
        if not np.isfinite(scores[p]):
            break
        r, c = divmod(int(p), n_pos)
        if all(max(abs(r - q // n_pos), abs(c - q % n_pos)) > spacing for q in chosen):
            chosen.append(int(p))
        if len(chosen) == k:
            break
    return chosen


@pytest.mark.parametrize("k", [1, 3, 8, 40])
def test_the_candidates_are_v2_s_best_places_apart(k):
    rng = np.random.default_rng(k)
    n_pos, depth = 9, 3
    pre = rng.random(n_pos * n_pos * depth)
    candidates = rng.random(pre.shape) > 0.2
    candidates[: 5 * depth] = False  # positions without a candidate neuron never compete
    scores, chosen = np.empty(n_pos * n_pos), np.zeros(k, dtype=np.int64)
    m = recall.search_candidates(pre, candidates, depth, n_pos, k, scores, chosen)
    best = np.where(candidates, pre, -np.inf).reshape(n_pos * n_pos, depth).max(axis=1)
    assert chosen[:m].tolist() == _greedy_reference(best, n_pos, k, recall.SEARCH_SPACING)
    assert m == k or k == 40  # a 9 x 9 grid holds fewer than 40 places two apart
    rows, cols = np.divmod(chosen[:m], n_pos)
    apart = np.maximum(abs(rows[:, None] - rows), abs(cols[:, None] - cols))
    assert np.all(apart[~np.eye(m, dtype=bool)] > recall.SEARCH_SPACING)


def test_attention_goes_where_it_matches_best(trained, test_stimuli):
    """One iteration against a Python reference: V2's candidates, each window's V1 code, IT's best cosine."""
    net = trained
    X = test_stimuli[0][:60]
    k = 6
    net.set_params(n_iterations=1, it_search=k, it_search_below=1.0)
    try:
        response = net.respond(X)
    finally:
        net.set_params(n_iterations=3, it_search=1)
    depth, n_pos = net.v2_depth, net.n_positions
    v2_ok, it_ok = net._candidates(net.v2_), net._candidates(net.it_)
    W = net.it_.bottom_up_
    coder = PooledCoder(window_size=net.object_size)
    moved = 0
    for t in range(len(X)):
        best = np.where(v2_ok, response.v2[t], -np.inf).reshape(-1, depth).max(axis=1)
        places = _greedy_reference(best, n_pos, k, recall.SEARCH_SPACING)
        windows = np.stack([X[t][p // n_pos : p // n_pos + net.object_size, p % n_pos : p % n_pos + net.object_size]
                            for p in places])
        codes = coder.transform(windows)
        codes /= np.linalg.norm(codes, axis=1, keepdims=True)
        codes = (codes - net.it_input_moments_[0]) / net.it_input_moments_[2]  # IT reads them standardised
        with np.errstate(invalid="ignore"):  # a neuron that learned a zero code: cosine 0 with every code
            cos = np.nan_to_num((codes @ W.T) / (np.linalg.norm(codes, axis=1, keepdims=True) * np.linalg.norm(W, axis=1)))
        # A place scores IT's best match plus it_search_v2_weight times V2's best pre-response there.
        match = np.where(it_ok, cos, -np.inf).max(axis=1) * (1 - net.it_.alpha) + net.it_search_v2_weight * best[places]
        order = np.argsort(-match, kind="stable")
        if match[order[0]] - match[order[1]] < 1e-5:
            continue  # a float32 tie
        place = places[order[0]]
        assert response.v2_winners[t] // depth == place
        neurons = np.arange(place * depth, (place + 1) * depth)
        neurons = neurons[v2_ok[neurons]]
        assert response.v2_winners[t] == neurons[np.argmax(response.v2[t, neurons])]
        moved += place != places[0]
    assert moved > 0  # IT moved attention away from V2's own winner somewhere


def test_a_wider_search_finds_the_objects_in_new_backgrounds(trained, test_stimuli):
    X, P, T = test_stimuli
    errors, recognised = {}, {}
    for k in (1, 8):
        net = trained.set_params(it_search=k)
        pred = net.predict(X)
        errors[k] = np.mean(np.linalg.norm(pred.positions - P, axis=1))
        recognised[k] = np.mean(pred.types == T)
    trained.set_params(it_search=1)
    assert errors[8] < 0.8 * errors[1]
    assert recognised[8] >= recognised[1]


def test_the_search_is_a_test_time_setting(trained, stimuli, tmp_path, save_without_params):
    X, P, T = stimuli
    net = trained
    before = {name: getattr(net, name).bottom_up_.copy() for name in ("v2_", "it_")}
    answers = net.predict(X).types.copy()
    net.set_params(it_search=8)
    searched = net.predict(X)
    io.save(net, tmp_path / "net.safetensors")
    loaded = io.load(tmp_path / "net.safetensors")
    assert loaded.it_search == 8
    np.testing.assert_array_equal(loaded.predict(X).v2_winners, searched.v2_winners)
    old = io.load(save_without_params(net, ["it_search"]))
    assert old.it_search == 1
    np.testing.assert_array_equal(old.predict(X).types, answers)
    net.set_params(it_search=1)
    np.testing.assert_array_equal(net.predict(X).types, answers)
    for name, weights in before.items():
        np.testing.assert_array_equal(getattr(net, name).bottom_up_, weights)


def test_it_searches_only_the_windows_it_does_not_know(trained, test_stimuli):
    """``it_search_below``: where IT's best cosine at V2's window reaches it, V2's winner stays; 0 never searches."""
    net = trained
    X = test_stimuli[0]
    plain = net.set_params(it_search=1).respond(X)
    never = net.set_params(it_search=8, it_search_below=0.0).predict(X)
    for field in ("types", "positions", "v2_winners"):
        np.testing.assert_array_equal(getattr(never, field), getattr(plain, field))
    net.set_params(n_iterations=1)
    try:
        first = net.set_params(it_search=1).respond(X)
        known = np.where(net.it_.ages_ > 1, first.it, -np.inf).max(axis=1) / (1.0 - net.it_.alpha)  # its bottom-up part
        threshold = np.median(known)
        searched = net.set_params(it_search=8, it_search_below=threshold).predict(X)
        always = net.set_params(it_search_below=1.0).predict(X)
    finally:
        net.set_params(n_iterations=3, it_search=1, it_search_below=0.9)
    kept = known >= threshold + 1e-6
    np.testing.assert_array_equal(searched.v2_winners[kept], first.v2_winners[kept])
    unknown = known < threshold - 1e-6
    np.testing.assert_array_equal(searched.v2_winners[unknown], always.v2_winners[unknown])
    assert np.any(always.v2_winners[kept] != first.v2_winners[kept]) or np.any(
        always.v2_winners[unknown] != first.v2_winners[unknown])


@pytest.mark.parametrize("value", [0, 2.5, True, 401])
def test_bad_searches_are_refused_and_change_nothing(trained, stimuli, value):
    X, P, T = stimuli
    net = trained
    weights = net.it_.bottom_up_.copy()
    net.set_params(it_search=value)
    try:
        with pytest.raises(ValueError, match="it_search"):
            net.predict(X[:3])
        with pytest.raises(ValueError, match="it_search"):
            net.partial_fit(X[:3], P[:3], T[:3])
    finally:
        net.set_params(it_search=1)
    np.testing.assert_array_equal(net.it_.bottom_up_, weights)


@pytest.mark.parametrize("name, value, kept", [
    *[("it_search_below", value, 0.9) for value in (-0.1, 1.5, "0.9")],
    *[("it_search_v2_weight", value, 0.25) for value in (-0.1, 1.5, "0.25", None)],
])
def test_bad_search_settings_are_refused(trained, stimuli, name, value, kept):
    """A threshold or a V2 share outside [0, 1], or not a number, is refused at predict."""
    net = trained
    net.set_params(**{name: value})
    try:
        with pytest.raises((ValueError, TypeError), match=name):
            net.predict(stimuli[0][:3])
    finally:
        net.set_params(**{name: kept})


def test_v2_s_share_in_the_search_pulls_attention_towards_v2_s_own_choice(trained, test_stimuli):
    """``it_search_v2_weight``: the larger V2's share in a place's score, the more often V2's own winner stays."""
    X = test_stimuli[0]
    net = trained
    first = net.set_params(it_search=1).predict(X).v2_winners
    kept = []
    for weight in (0.0, 0.25, 1.0):
        net.set_params(it_search=8, it_search_below=1.0, it_search_v2_weight=weight)
        kept.append(np.mean(net.predict(X).v2_winners == first))
    net.set_params(it_search=1, it_search_below=0.9, it_search_v2_weight=0.25)
    assert kept[0] <= kept[1] <= kept[2] and kept[0] < kept[2], kept


def test_files_saved_before_v2_s_share_load_with_it_match_alone(trained, stimuli, save_without_params):
    X = stimuli[0][:200]
    net = trained.set_params(it_search=8, it_search_v2_weight=0.0)
    alone = net.predict(X)
    old = io.load(save_without_params(net.set_params(it_search_v2_weight=0.25), ["it_search_v2_weight"]))
    net.set_params(it_search=1)
    assert old.it_search_v2_weight == 0.0
    np.testing.assert_array_equal(old.predict(X).v2_winners, alone.v2_winners)

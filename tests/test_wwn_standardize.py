"""IT adapts to its input (``it_standardize``): the amnesic moments of the V1 codes it sees (issue 17)."""

import numpy as np
import pytest

from cortexdev import io
from cortexdev.data import natural_images, paper_objects, where_what_stimuli
from cortexdev.pathway.pooled import PooledCoder
from cortexdev.plasticity import AmnesicMeanCovariance, AmnesicSchedule
from cortexdev.wwn import WhereWhatNetwork, kernels
from cortexdev.wwn.network import IT_SEARCH_DEFAULT


@pytest.fixture(scope="module")
def stimuli():
    objects, _, _ = paper_objects(with_masks=True)
    return where_what_stimuli(objects, natural_images("train"), n=400, rng=21)


@pytest.fixture(scope="module")
def trained(stimuli):
    return WhereWhatNetwork(n_types=5, random_state=0).partial_fit(*stimuli)


def _object_codes(net, X, P):
    """The unit-length pooled V1 code (PooledCoder's) of the window at each of ``P``: in training, where V2's winner
    is (the object's place)."""
    size = net.object_size
    windows = np.stack([x[r : r + size, c : c + size] for x, (r, c) in zip(X, P)])
    codes = PooledCoder(window_size=size).transform(windows)
    return codes / np.linalg.norm(codes, axis=1, keepdims=True)


def _reference_moments(codes, schedule):
    """The amnesic mean and each input's variance after the codes, by the package's own estimator (Eq. 2.2-2.3)."""
    acc = AmnesicMeanCovariance(codes.shape[1], schedule=schedule).update(codes)
    var = np.diag(acc.covariance_).copy()
    std = np.sqrt(var)
    return acc.mean_, var, std + kernels.SCALE_FLOOR * std.mean()


def _standardized(codes, moments):
    z = (codes - moments[0]) / moments[2]
    return z / np.linalg.norm(z, axis=1, keepdims=True)


def test_the_moments_are_the_amnesic_average_of_the_codes_it_attends(trained, stimuli):
    X, P, _ = stimuli
    net = trained
    assert net.it_standardize_ is True
    mean, var, scale = _reference_moments(_object_codes(net, X, P), AmnesicSchedule())
    assert net.it_inputs_seen_[0] == len(X)  # one window a presentation: the pulvinar holds V2's winner on the object
    np.testing.assert_allclose(net.it_input_moments_[0], mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(net.it_input_moments_[1], var, rtol=0, atol=1e-9)
    np.testing.assert_allclose(net.it_input_moments_[2], scale, rtol=0, atol=1e-9)
    assert var.max() > 0


def test_training_goes_on_across_calls(stimuli):
    X, P, T = stimuli
    once = WhereWhatNetwork(n_types=5, random_state=4).partial_fit(X[:120], P[:120], T[:120])
    twice = WhereWhatNetwork(n_types=5, random_state=4).partial_fit(X[:50], P[:50], T[:50]).partial_fit(
        X[50:120], P[50:120], T[50:120])
    np.testing.assert_allclose(twice.it_input_moments_, once.it_input_moments_, rtol=0, atol=1e-12)
    np.testing.assert_allclose(twice.it_.bottom_up_, once.it_.bottom_up_, rtol=0, atol=1e-12)


def test_it_learns_the_standardized_codes(stimuli):
    """A neuron that learned one code holds that code standardised by the moments it was read with."""
    X, P, T = stimuli
    # Recruitment by match below 1: each code (one iteration a presentation) goes to a neuron that has not fired.
    net = WhereWhatNetwork(n_types=5, n_iterations=1, it_recruit_below=1.0, random_state=0).partial_fit(
        X[:40], P[:40], T[:40])
    codes = _object_codes(net, X[:40], P[:40])
    moments = [_reference_moments(codes[: s + 1], AmnesicSchedule()) for s in range(40)]
    standardized = np.stack([_standardized(codes[s : s + 1], moments[s])[0] for s in range(1, 40)])
    # The neurons that learned one code (Phi(1) = 1 replaced their weights); the first code is zero (no variance yet).
    once = np.flatnonzero((net.it_.ages_ == 2) & (np.linalg.norm(net.it_.bottom_up_, axis=1) > 0))
    assert len(once) >= 30  # nearly every code went to a neuron of its own
    for j in once:
        w = net.it_.bottom_up_[j] / np.linalg.norm(net.it_.bottom_up_[j])
        assert np.max(standardized @ w) > 1 - 1e-9


def test_the_search_reads_the_codes_standardized(trained, stimuli):
    """Test time: IT's cosines at the attended window are those of its standardised code (position given)."""
    X, P, _ = stimuli
    net = trained
    net.set_params(n_iterations=1, it_search=1)
    try:
        response = net.respond(X[:80])
    finally:
        net.set_params(n_iterations=3, it_search=IT_SEARCH_DEFAULT)
    depth, n_pos, size = net.v2_depth, net.n_positions, net.object_size
    places = response.v2_winners // depth
    codes = _object_codes(net, X[:80], np.column_stack(np.divmod(places, n_pos)))
    W = net.it_.bottom_up_
    norms = np.linalg.norm(W, axis=1)
    ok = net._candidates(net.it_) & (norms > 0)  # a neuron that learned a zero code has cosine 0 with every code
    cos = _standardized(codes, net.it_input_moments_) @ (W[ok] / norms[ok, None]).T
    # In the first iteration IT has no top-down input: its pre-response is its bottom-up cosine times (1 - alpha).
    alpha = net.it_.alpha
    np.testing.assert_allclose(response.it[:, ok], (1 - alpha) * cos, rtol=0, atol=1e-5)


def test_the_setting_stays_what_the_network_was_first_trained_with(trained, stimuli, tmp_path):
    X, P, T = stimuli
    io.save(trained, tmp_path / "net.safetensors")
    net = io.load(tmp_path / "net.safetensors")
    assert net.it_standardize_ is True
    np.testing.assert_array_equal(net.it_input_moments_, trained.it_input_moments_)
    answers = trained.predict(X[:100])
    np.testing.assert_array_equal(net.predict(X[:100]).types, answers.types)
    net.set_params(it_standardize=False)
    np.testing.assert_array_equal(net.predict(X[:100]).types, answers.types)
    net.partial_fit(X[:10], P[:10], T[:10])
    assert net.it_inputs_seen_[0] == trained.it_inputs_seen_[0] + 10
    raw = WhereWhatNetwork(n_types=5, it_standardize=False, random_state=0).partial_fit(X[:50], P[:50], T[:50])
    assert raw.it_standardize_ is False and not raw.it_input_moments_.any()


def test_a_network_saved_before_the_option_loads_without_it(stimuli, save_without_params):
    X, P, T = stimuli
    old = WhereWhatNetwork(n_types=5, it_standardize=False, random_state=0).partial_fit(X[:100], P[:100], T[:100])
    for name in ("it_standardize_", "it_input_moments_", "it_inputs_seen_"):
        delattr(old, name)
    loaded = io.load(save_without_params(old, ["it_standardize"]))
    assert loaded.it_standardize is False and not hasattr(loaded, "it_standardize_")
    np.testing.assert_array_equal(loaded.predict(X[:60]).types, old.predict(X[:60]).types)
    before = loaded.it_.bottom_up_.copy()
    loaded.partial_fit(X[100:140], P[100:140], T[100:140])  # trains on, reading the codes as they are
    assert not hasattr(loaded, "it_input_moments_") and not np.array_equal(loaded.it_.bottom_up_, before)


@pytest.mark.parametrize("value", [1, "yes", None])
def test_it_standardize_must_be_a_bool(stimuli, value):
    X, P, T = stimuli
    net = WhereWhatNetwork(n_types=5, it_standardize=value)
    with pytest.raises(TypeError, match="it_standardize"):
        net.partial_fit(X[:2], P[:2], T[:2])
    assert not hasattr(net, "v2_")


@pytest.mark.parametrize("corrupt, match", [
    (lambda net: net.it_input_moments_.__setitem__((1, 3), -1.0), "variances and scales"),
    (lambda net: setattr(net, "it_input_moments_", net.it_input_moments_[:, :-1].copy()), "it_input_moments_"),
    (lambda net: net.it_input_moments_.__setitem__((0, 0), np.nan), "finite"),
    (lambda net: setattr(net, "it_inputs_seen_", np.array([-1])), "it_inputs_seen_"),
])
def test_a_file_with_bad_moments_is_refused(stimuli, tmp_path, corrupt, match):
    X, P, T = stimuli
    net = WhereWhatNetwork(n_types=5, random_state=0).partial_fit(X[:20], P[:20], T[:20])
    corrupt(net)
    io.save(net, tmp_path / "bad.safetensors")
    with pytest.raises(ValueError, match=match):
        io.load(tmp_path / "bad.safetensors")


def test_only_a_pooled_code_is_standardized(stimuli, tmp_path):
    X, P, T = stimuli
    net = WhereWhatNetwork(n_types=5, it_input="v2", random_state=0).partial_fit(X[:20], P[:20], T[:20])
    assert net.it_standardize is True and net.it_standardize_ is False  # IT reading V2 keeps Eq. 5.3's input
    net.it_standardize_ = True
    io.save(net, tmp_path / "bad.safetensors")
    with pytest.raises(ValueError, match="it_standardize_ is True, but IT reads 'v2'"):
        io.load(tmp_path / "bad.safetensors")

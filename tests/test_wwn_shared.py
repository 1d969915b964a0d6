"""V2's templates shared by every position (``v2_shared``, issue 17)."""

import numpy as np
import pytest

from cortexdev import io
from cortexdev.data import natural_images, paper_objects, where_what_stimuli
from cortexdev.wwn import WhereWhatNetwork


@pytest.fixture(scope="module")
def halves():
    """Paper stimuli with the object in the left half (training) and in the right half (test)."""
    objects, _, _ = paper_objects(with_masks=True)
    X, P, T = where_what_stimuli(objects, natural_images("train"), n=1600, rng=11)
    left, right = P[:, 1] < 8, P[:, 1] >= 12
    return (X[left], P[left], T[left]), (X[right], P[right], T[right])


def _v2_error(net, X, P) -> float:
    """Mean distance (px) of V2's free-viewing winner from the object's position."""
    depth, n_pos = net.v2_depth, net.n_positions
    where = net.predict(X).v2_winners // depth
    return float(np.mean(np.hypot(where // n_pos - P[:, 0], where % n_pos - P[:, 1])))


def test_a_shared_template_finds_the_object_where_it_never_learned(halves):
    """Trained with every object left of column 8, V2 finds them right of column 12 only when its templates are shared."""
    (X, P, T), (Xr, Pr, _) = halves
    params = dict(n_types=5, neighbourhood_samples=200, random_state=0)
    shared = WhereWhatNetwork(v2_shared=True, **params).partial_fit(X, P, T)
    own = WhereWhatNetwork(v2_shared=False, **params).partial_fit(X, P, T)
    assert _v2_error(shared, Xr, Pr) < 3.0 < 10.0 < _v2_error(own, Xr, Pr)  # measured: 2.05 px and 13.7 px
    # Every position of a depth holds the depth's one template, of the template's age.
    W, ages = shared.v2_.bottom_up_, shared.v2_.ages_
    rows = np.arange(len(W)) % shared.v2_depth
    np.testing.assert_array_equal(W, W[rows])
    np.testing.assert_array_equal(ages, ages[rows])
    assert ages.min() > 1 and not np.array_equal(own.v2_.bottom_up_, own.v2_.bottom_up_[rows])


def test_shared_training_continues_across_calls_and_survives_a_round_trip(halves, tmp_path):
    (X, P, T), _ = halves
    once = WhereWhatNetwork(n_types=5, v2_shared=True, random_state=3).partial_fit(X, P, T)
    twice = WhereWhatNetwork(n_types=5, v2_shared=True, random_state=3).partial_fit(X[:150], P[:150], T[:150]).partial_fit(
        X[150:], P[150:], T[150:])
    np.testing.assert_allclose(twice.v2_.bottom_up_, once.v2_.bottom_up_, rtol=0, atol=1e-12)
    io.save(once, tmp_path / "net.safetensors")
    loaded = io.load(tmp_path / "net.safetensors")
    assert loaded.v2_shared_ is True
    np.testing.assert_array_equal(loaded.predict(X[:60]).types, once.predict(X[:60]).types)
    # The setting a network was first trained with stays: set_params does not turn a trained V2 into another kind.
    loaded.set_params(v2_shared=False)
    loaded.partial_fit(X[:20], P[:20], T[:20])
    W = loaded.v2_.bottom_up_
    np.testing.assert_array_equal(W, W[np.arange(len(W)) % loaded.v2_depth])


def test_a_file_whose_shared_templates_differ_by_position_is_refused(halves, tmp_path):
    (X, P, T), _ = halves
    net = WhereWhatNetwork(n_types=5, v2_shared=True, random_state=0).partial_fit(X[:50], P[:50], T[:50])
    net.v2_.bottom_up_[7] += 0.01
    io.save(net, tmp_path / "bad.safetensors")
    with pytest.raises(ValueError, match="v2_shared_"):
        io.load(tmp_path / "bad.safetensors")


def test_a_network_saved_before_shared_templates_loads_unshared(halves, save_without_params):
    (X, P, T), _ = halves
    old = WhereWhatNetwork(n_types=5, v2_shared=False, random_state=0).partial_fit(X[:80], P[:80], T[:80])
    del old.v2_shared_
    loaded = io.load(save_without_params(old, ["v2_shared"]))
    assert loaded.v2_shared is False and not hasattr(loaded, "v2_shared_")
    np.testing.assert_array_equal(loaded.predict(X[:40]).types, old.predict(X[:40]).types)
    loaded.partial_fit(X[80:120], P[80:120], T[80:120])  # trains on, unshared
    W = loaded.v2_.bottom_up_
    assert not np.array_equal(W, W[np.arange(len(W)) % loaded.v2_depth])


@pytest.mark.parametrize("value", [1, "yes", None])
def test_v2_shared_must_be_a_bool(halves, value):
    (X, P, T), _ = halves
    net = WhereWhatNetwork(n_types=5, v2_shared=value)
    with pytest.raises(TypeError, match="v2_shared"):
        net.partial_fit(X[:2], P[:2], T[:2])
    assert not hasattr(net, "v2_")

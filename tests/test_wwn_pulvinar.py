"""The pulvinar window in training (``pulvinar_radius``, issue 17): Eq. 5.1's 3 x 3, or the object's position alone."""

import numpy as np
import pytest

from cortexdev import io
from cortexdev.data import natural_images, paper_objects, where_what_stimuli
from cortexdev.wwn import WhereWhatNetwork


@pytest.fixture(scope="module")
def paper():
    return paper_objects(with_masks=True)[0]


def _fired_positions(net) -> set:
    """The (row, col) positions of the V2 neurons that fired in training."""
    fired = np.flatnonzero(net.v2_last_fired_ >= 0) // net.v2_depth
    return set(zip(*np.divmod(fired, net.n_positions)))


def test_radius_zero_keeps_v2s_winner_on_the_objects_position(paper):
    X, P, T = where_what_stimuli(paper, natural_images("train"), n=40, rng=2)
    params = dict(n_iterations=3, neighbourhood_samples=0, recruit_below=0.0, v2_shared=False, random_state=0)
    centred = WhereWhatNetwork(pulvinar_radius=0, **params).partial_fit(X, P, T)
    window = WhereWhatNetwork(pulvinar_radius=1, **params).partial_fit(X, P, T)
    given = set(map(tuple, P.tolist()))
    assert _fired_positions(centred) <= given
    off = _fired_positions(window) - given
    assert off and all(min(max(abs(r - a), abs(c - b)) for a, b in given) == 1 for r, c in off)


def test_shared_templates_learned_on_centred_windows_point_at_the_object(paper):
    """A shared template learned off-centre in the 3 x 3 window is off-centre at every position."""
    X, P, T = where_what_stimuli(paper, natural_images("train"), rng=0)
    test = where_what_stimuli(paper, natural_images("test"), rng=99)
    errors = {}
    for radius in (0, 1):
        net = WhereWhatNetwork(v2_shared=True, pulvinar_radius=radius, random_state=0).partial_fit(X, P, T)
        errors[radius] = net.evaluate(*test)["free"]["position_error_px"]
    assert errors[0] < 0.8 * errors[1]


def test_a_network_saved_before_the_radius_trains_on_with_eq_5_1s_window(paper, save_without_params):
    X, P, T = where_what_stimuli(paper, natural_images("train"), n=120, rng=5)
    params = dict(v2_shared=False, neighbourhood_samples=40, random_state=0)
    reference = WhereWhatNetwork(pulvinar_radius=1, **params).partial_fit(X[:80], P[:80], T[:80])
    old = WhereWhatNetwork(pulvinar_radius=1, **params).partial_fit(X[:80], P[:80], T[:80])
    del old.pulvinar_radius_
    loaded = io.load(save_without_params(old, ["pulvinar_radius"]))
    assert loaded.pulvinar_radius == 1 and not hasattr(loaded, "pulvinar_radius_")
    loaded.set_params(pulvinar_radius=0)  # a file's network keeps the window it was trained with
    reference.partial_fit(X[80:], P[80:], T[80:])
    loaded.partial_fit(X[80:], P[80:], T[80:])
    np.testing.assert_array_equal(loaded.v2_.bottom_up_, reference.v2_.bottom_up_)


@pytest.mark.parametrize("value", [-1, 1.5, "1", True])
def test_pulvinar_radius_must_be_a_non_negative_integer(paper, value):
    X, P, T = where_what_stimuli(paper, natural_images("train"), n=2, rng=0)
    net = WhereWhatNetwork(pulvinar_radius=value)
    with pytest.raises(ValueError, match="pulvinar_radius"):
        net.partial_fit(X, P, T)
    assert not hasattr(net, "v2_")


def test_a_file_with_a_radius_beyond_the_grid_is_refused(paper, tmp_path):
    X, P, T = where_what_stimuli(paper, natural_images("train"), n=20, rng=0)
    net = WhereWhatNetwork(random_state=0).partial_fit(X, P, T)
    io.save(net, tmp_path / "ok.safetensors")
    assert io.load(tmp_path / "ok.safetensors").pulvinar_radius_ == 0
    net.pulvinar_radius_ = net.n_positions
    io.save(net, tmp_path / "bad.safetensors")
    with pytest.raises(ValueError, match="pulvinar_radius_"):
        io.load(tmp_path / "bad.safetensors")

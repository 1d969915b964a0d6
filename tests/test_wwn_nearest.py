import numpy as np
import pytest

from cortexdev.data import natural_images, where_what_stimuli
from cortexdev.experiments.wwn_nearest import SlidingWindowNearest


def naive_ncc(template, mask, window):
    """Pearson correlation of template and window over the mask, one pair at a time."""
    a, b = template[mask], window[mask]
    return 0.0 if np.ptp(a) == 0 or np.ptp(b) == 0 else float(np.corrcoef(a, b)[0, 1])


@pytest.fixture(scope="module")
def instances():
    rng = np.random.default_rng(0)
    objects = [rng.random((3, 9, 9)), rng.random((2, 9, 9))]
    masks = [rng.random((3, 9, 9)) > 0.3, rng.random((2, 9, 9)) > 0.3]
    return objects, masks


@pytest.mark.parametrize("masked", [True, False])
def test_scores_are_the_masked_correlation_written_out(instances, masked):
    objects, masks = instances
    images = np.random.default_rng(1).random((2, 12, 12))
    images[1, :6] = 0.5  # flat rows: windows there have no contrast under some masks
    peer = SlidingWindowNearest(object_size=9).fit(objects, masks if masked else None)
    S = peer.scores(images)
    assert S.shape == (2, 16, 5)
    flat_objects = np.concatenate(objects)
    flat_masks = np.concatenate(masks) if masked else np.ones_like(flat_objects, dtype=bool)
    for n in range(2):
        for q in range(16):
            r, c = divmod(q, 4)
            window = images[n, r:r + 9, c:c + 9]
            for i in range(5):
                assert S[n, q, i] == pytest.approx(naive_ncc(flat_objects[i], flat_masks[i], window), abs=2e-5)
    assert peer.storage_elements == 5 and peer.n_parameters == 5 * 81 * (2 if masked else 1)


def test_its_own_instances_on_new_backgrounds_are_found_exactly(instances):
    rng = np.random.default_rng(2)
    objects = [rng.random((4, 21, 21)) for _ in range(3)]
    images, positions, types = where_what_stimuli(objects, natural_images("test"), n=40, rng=3)
    peer = SlidingWindowNearest().fit(objects)
    scores = peer.evaluate(images, positions, types)
    assert scores["free"] == {"recognition": 1.0, "position_error_px": 0.0}
    assert scores["position_given"]["recognition"] == 1.0 and scores["type_given"]["position_error_px"] == 0.0
    with pytest.raises(ValueError, match="21×21"):
        SlidingWindowNearest().fit([rng.random((9, 9)), rng.random((9, 9))])


@pytest.mark.parametrize("images_per_block", [None, 3], ids=["one block", "blocks of 3 images"])
def test_the_modes_agree_with_the_scores(instances, images_per_block, monkeypatch):
    from cortexdev.experiments import wwn_nearest

    if images_per_block:  # the scores' budget holds 3 images' of 16 windows x 5 instances
        monkeypatch.setattr(wwn_nearest, "_SCORES_PER_BLOCK", images_per_block * 16 * 5)
    objects, masks = instances
    rng = np.random.default_rng(4)
    images, positions, types = rng.random((20, 12, 12)), rng.integers(0, 4, (20, 2)), rng.integers(0, 2, 20)
    peer = SlidingWindowNearest(object_size=9).fit(objects, masks)
    S, kinds = peer.scores(images), peer.types_
    free_positions, free_types = peer.predict(images)
    _, given = peer.predict(images, positions=positions)
    typed, _ = peer.predict(images, types=types)
    for n in range(20):
        q, i = np.unravel_index(np.argmax(S[n]), S[n].shape)
        assert tuple(free_positions[n]) == divmod(q, 4) and free_types[n] == kinds[i]
        assert given[n] == kinds[np.argmax(S[n, positions[n, 0] * 4 + positions[n, 1]])]
        assert tuple(typed[n]) == divmod(int(np.argmax(np.where(kinds == types[n], S[n], -np.inf).max(axis=1))), 4)

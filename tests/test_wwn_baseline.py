"""The two-head CNN peer of the Where-What Network (cortexdev.experiments.wwn_baseline)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from cortexdev.experiments import wwn_baseline  # noqa: E402

# Chance on the paper task: 1 / 5 types; the best constant position guess
# (the grid centre) is 7.67 px from a uniform true position on the 20 x 20 grid.
CHANCE_RECOGNITION = 0.2
CONSTANT_GUESS_PX = 7.67


@pytest.fixture(scope="module")
def one_epoch():
    return wwn_baseline.run(wwn_baseline.Config(epochs=1, seed=0))


def test_result_has_the_fields(one_epoch):
    r = one_epoch
    for key in ("config", "objects", "n_test", "n_parameters", "epochs", "recognition", "position_error_px",
                "train_seconds", "presentations", "test_images_per_second"):
        assert key in r, key
    assert r["n_test"] == 2000 and r["presentations"] == 2000 and len(r["objects"]) == 5
    assert r["n_parameters"] == sum(p.numel() for p in r["model"].parameters()) > 0
    (row,) = r["epochs"]
    assert row["epoch"] == 1 and row["train_seconds"] > 0 and row["test_seconds"] > 0
    assert set(row["free"]) == {"recognition", "position_error_px"}
    assert r["recognition"] == row["free"]["recognition"]
    assert r["config"]["position_head"] == "classification"


def test_one_epoch_beats_chance_clearly(one_epoch):
    assert one_epoch["recognition"] > 2 * CHANCE_RECOGNITION


def test_regression_head_locates_above_chance_after_one_epoch():
    r = wwn_baseline.run(wwn_baseline.Config(epochs=1, seed=0, position_head="regression"))
    assert r["recognition"] > 2 * CHANCE_RECOGNITION
    assert r["position_error_px"] < 0.8 * CONSTANT_GUESS_PX


def test_seeded_and_same_test_set_as_the_wwn_experiment():
    cfg = wwn_baseline.Config(epochs=1, seed=3)
    _, _, test_a, epochs_a = wwn_baseline.stimuli(cfg)
    _, _, test_b, epochs_b = wwn_baseline.stimuli(cfg)
    for a, b in zip((*test_a, *epochs_a()), (*test_b, *epochs_b())):
        np.testing.assert_array_equal(a, b)
    # The WWN experiment's convention: test set first, then the epochs, from one default_rng(seed).
    from cortexdev.data import natural_images, paper_objects, where_what_stimuli

    rng = np.random.default_rng(3)
    objects, _ = paper_objects(21)
    expected = where_what_stimuli(objects, natural_images("test"), rng=rng)
    for a, b in zip(test_a, expected):
        np.testing.assert_array_equal(a, b)


def test_bad_position_head_is_refused():
    with pytest.raises(ValueError, match="position_head"):
        wwn_baseline.build_model(wwn_baseline.Config(position_head="heatmap"), n_types=5)

import numpy as np
import pytest

from cortexdev import io
from cortexdev.data import natural_images, sample_patches
from cortexdev.pathway.filters import FilterBank, develop_filters, filter_statistics


@pytest.fixture(scope="module")
def images():
    return natural_images("train")


@pytest.fixture(scope="module")
def developed(images):
    return develop_filters(images, n_neurons=64, patch_size=8, n_samples=40_000, n_whitening_samples=10_000, random_state=0)


def test_whitening_gives_identity_covariance(images):
    patches = sample_patches(images, 20_000, 8, rng=1)
    bank = FilterBank(patch_size=8).fit_whitening(patches)
    assert bank.whitening_.shape == (63, 64)  # the DC is removed, so one dimension goes
    white = bank.whiten(patches)
    np.testing.assert_allclose(np.cov(white, rowvar=False), np.eye(63), atol=1e-8)
    # De-whitening inverts whitening on DC-free, centred patches (Eq. 4.4).
    centred = patches - patches.mean(axis=1, keepdims=True) - bank.mean_
    np.testing.assert_allclose(white @ bank.dewhitening_.T, centred, atol=1e-8)


def test_developed_filters_are_oriented_and_localised(developed):
    bank, layer = developed
    stats = filter_statistics(bank)
    rf = stats["receptive_field"]
    # The null is built so that 5 % of random filters pass each test.
    assert rf["fraction_oriented"] > 0.6
    assert rf["orientation_index_median"] > 3 * rf["orientation_index_null_median"]
    assert stats["dewhitened"]["fraction_oriented"] > 0.3


def test_immature_neurons_dropped_and_oldest_first(images, developed):
    bank, layer = developed
    updates = layer.ages_ - 1
    assert np.all(bank.ages_ > 20)
    assert len(bank.ages_) == np.sum(updates > 20)
    assert np.all(np.diff(bank.ages_) <= 0)
    kept = develop_filters(images, n_neurons=32, patch_size=8, n_samples=5_000, n_whitening_samples=2_000, n_keep=10, random_state=0)[0]
    assert len(kept.ages_) == 10
    with pytest.raises(ValueError, match="n_keep"):
        develop_filters(images, n_samples=10, n_keep=0)


def test_same_seed_same_filters(images):
    a = develop_filters(images, n_neurons=16, patch_size=8, n_samples=3_000, n_whitening_samples=2_000, random_state=3)[0]
    b = develop_filters(images, n_neurons=16, patch_size=8, n_samples=3_000, n_whitening_samples=2_000, random_state=3)[0]
    assert a.weights_.tobytes() == b.weights_.tobytes()


def test_filter_bank_saves_and_loads(tmp_path, developed):
    bank, layer = developed
    io.save(bank, tmp_path / "bank.safetensors")
    io.save(layer, tmp_path / "layer.safetensors")
    loaded = io.load(tmp_path / "bank.safetensors")
    np.testing.assert_array_equal(loaded.pixel_filters(), bank.pixel_filters())
    patches = sample_patches(natural_images("test"), 10, 8, rng=0)
    np.testing.assert_array_equal(loaded.whiten(patches), bank.whiten(patches))
    layer2 = io.load(tmp_path / "layer.safetensors")
    x = bank.whiten(patches)
    np.testing.assert_array_equal(layer2.respond(x), layer.respond(x))


def test_bad_patches_raise():
    bank = FilterBank(patch_size=8)
    with pytest.raises(ValueError, match=r"shape \(n, 64\)"):
        bank.fit_whitening(np.ones((10, 63)))
    with pytest.raises(ValueError, match="NaN"):
        bank.fit_whitening(np.full((10, 64), np.nan))

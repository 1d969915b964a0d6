import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view

from cortexdev import io
from cortexdev.pathway import SensorimotorPathway
from cortexdev.pathway.pooled import PooledCoder, small_filter_bank


def naive_code(coder, image):
    """The module docstring's formula, one position and one filter at a time."""
    bank = coder.bank
    p = bank.patch_size
    fields = bank.receptive_fields().reshape(len(bank.weights_), -1)
    fields = fields - fields.mean(axis=1, keepdims=True)
    fields /= np.linalg.norm(fields, axis=1, keepdims=True)
    image = image / np.abs(image).max() if np.abs(image).max() > 0 else image
    patches = sliding_window_view(image, (p, p)).reshape(-1, p * p)
    centred = patches - patches.mean(axis=1, keepdims=True)
    energy = np.einsum("ij,ij->i", centred, centred)
    energy[energy <= 1e-20] = 0.0
    floor = 0.01 * energy.mean()
    side = image.shape[0] - p + 1
    cells = np.zeros(side, dtype=int)
    for cell, part in enumerate(np.array_split(np.arange(side), coder.cells_per_side)):
        cells[part] = cell
    code = np.zeros((coder.cells_per_side, coder.cells_per_side, len(fields)))
    for q, (patch, e) in enumerate(zip(centred, energy)):
        if e == 0:
            continue
        r = np.array([f @ patch for f in fields]) / np.sqrt(e + floor)
        code[cells[q // side], cells[q % side]] += np.maximum(r - r.mean(), 0.0)
    return code.ravel()


def strokes(n, side=28, seed=0):
    """Two classes of image: a vertical or a horizontal bar, 3 pixels wide, anywhere, on faint noise."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 2, n)
    X = rng.random((n, side, side)) * 0.1
    for i in range(n):
        at = rng.integers(2, side - 5)
        if y[i]:
            X[i, at:at + 3, 4:-4] += 1.0
        else:
            X[i, 4:-4, at:at + 3] += 1.0
    return X.reshape(n, -1), y


def test_code_matches_the_formula_written_out():
    rng = np.random.default_rng(1)
    images = rng.random((3, 16, 16))
    images[1, :, 8:] = 0.3  # half flat: those positions contribute nothing
    images[2] *= 200.0  # another brightness scale
    coder = PooledCoder(window_size=16)
    code = coder.transform(images)
    assert code.shape == (3, coder.n_features_out) == (3, 36 * 32)
    for image, row in zip(images, code):
        np.testing.assert_allclose(row, naive_code(coder, image), rtol=1e-10, atol=1e-12)


def test_code_is_scale_free_nonnegative_and_silent_on_flat_images():
    X, _ = strokes(4)
    coder = PooledCoder()
    code = coder.transform(X)
    assert np.all(code >= 0) and np.all(code.sum(axis=1) > 0)
    np.testing.assert_allclose(coder.transform(X * 1e-3), code, rtol=1e-9)
    np.testing.assert_allclose(coder.transform(X * 1e60), code, rtol=1e-9)
    flat = np.vstack([np.zeros(784), np.full(784, 0.7), np.full(784, -3.0)])
    assert not np.any(coder.transform(flat))


def test_a_shifted_stroke_keeps_most_of_its_code():
    """Complex cells: a 1-pixel shift changes the pooled code much less than it changes the pixels."""
    X, _ = strokes(20, seed=2)
    images = X.reshape(-1, 28, 28)
    shifted = np.roll(images, 1, axis=2).reshape(len(X), -1)
    coder = PooledCoder()

    def cos(a, b):
        return np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))

    centre = lambda Z: Z - Z.mean(axis=1, keepdims=True)  # noqa: E731
    pixels = cos(centre(X), centre(shifted))
    pooled = cos(coder.transform(X), coder.transform(shifted))
    assert np.all(pooled > pixels) and pooled.mean() > 0.9 > pixels.mean()


def test_bad_images_are_refused():
    coder = PooledCoder(window_size=28)
    with pytest.raises(ValueError, match=r"\(n, 28, 28\) or \(n, 784\)"):
        coder.transform(np.zeros((2, 783)))
    with pytest.raises(ValueError, match="NaN"):
        coder.transform(np.full((1, 784), np.nan))
    with pytest.raises(ValueError, match="empty"):
        coder.transform(np.zeros((0, 784)))
    with pytest.raises(ValueError, match="larger than the image"):
        PooledCoder(window_size=4).transform(np.zeros((1, 16)))
    with pytest.raises(ValueError, match="grid must be a positive integer"):
        PooledCoder(grid=0).fit()
    with pytest.raises(TypeError, match="FilterBank"):
        PooledCoder(filter_bank="bank").fit()


def test_small_images_pool_over_the_cells_they_have():
    coder = PooledCoder(window_size=8)  # a 4×4 response map: 4×4 cells of one position
    assert coder.cells_per_side == 4 and coder.transform(np.random.default_rng(0).random((2, 64))).shape == (2, 512)


def test_pathway_pools_square_images_by_default_and_learns_strokes_anywhere(tmp_path):
    X, y = strokes(260, seed=3)
    pooled = SensorimotorPathway(grid=(4, 5)).fit(X[:200], y[:200])
    assert isinstance(pooled.layer1, PooledCoder) and pooled.layer2_.n_inputs == 1152
    assert pooled.score(X[200:], y[200:]) >= 0.95
    io.save(pooled, tmp_path / "pathway.safetensors")
    loaded = io.load(tmp_path / "pathway.safetensors")
    np.testing.assert_array_equal(loaded.predict_proba(X[200:]), pooled.predict_proba(X[200:]))
    pixels = SensorimotorPathway(grid=(4, 5), pooled=False).fit(X[:200], y[:200])
    assert pixels.layer1 is None and pixels.layer2_.n_inputs == 784
    # "auto" leaves what is not a square image of side >= 10 as it is
    for n_features in (64, 81, 30, 783):
        model = SensorimotorPathway()
        model.n_features_in_ = n_features
        assert model.layer1 is None


def test_pathway_refuses_pooling_it_cannot_do_and_changes_nothing():
    X, y = strokes(40)
    model = SensorimotorPathway(grid=(3, 3)).fit(X, y)
    weights = model.layer2_.bottom_up_.copy()
    with pytest.raises(ValueError, match="choose one"):
        model.set_params(pooled=True, sparse_coding=True).partial_fit(X, y)
    with pytest.raises(TypeError, match="pooled must be a bool or 'auto'"):
        model.set_params(pooled="yes", sparse_coding=False).partial_fit(X, y)
    np.testing.assert_array_equal(model.layer2_.bottom_up_, weights)
    with pytest.raises(ValueError, match="square images"):
        SensorimotorPathway(pooled=True).fit(np.zeros((4, 30)) + np.arange(30), [0, 1, 0, 1])
    assert small_filter_bank().weights_.shape == (32, 24)  # every one of the 32 filters, in 24 whitened dimensions


def test_a_coder_with_its_own_bank_round_trips_without_pickle(tmp_path):
    from cortexdev.data import natural_images
    from cortexdev.pathway.filters import develop_filters

    bank, _ = develop_filters(natural_images("train"), n_neurons=8, patch_size=3, n_samples=5_000, min_updates=0)
    coder = PooledCoder(bank, grid=4, window_size=12)
    io.save(coder, tmp_path / "coder.safetensors")
    loaded = io.load(tmp_path / "coder.safetensors")
    X = np.random.default_rng(5).random((3, 144))
    assert loaded.get_params()["grid"] == 4 and loaded.transform(X).shape == (3, 16 * 8)
    np.testing.assert_array_equal(loaded.transform(X), coder.transform(X))

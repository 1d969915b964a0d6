import numpy as np
import pytest
from sklearn.base import clone

from cortexdev import io
from cortexdev.data import natural_images
from cortexdev.pathway.filters import develop_filters
from cortexdev.pathway.sparse import SparseCoder


@pytest.fixture(scope="module")
def bank():
    bank, _ = develop_filters(
        natural_images("train"), n_neurons=64, n_samples=20_000, n_whitening_samples=10_000, min_updates=0, random_state=0
    )
    return bank


@pytest.fixture(scope="module")
def windows():
    rng = np.random.default_rng(0)
    W = rng.random((5, 56, 56))
    W[1, 20:, :] = 0.5  # a small window: the lower part is uniform grey padding
    W[1, :, 30:] = 0.5
    return W


def naive_code(bank, window, k, stagger=8):
    """Eq. 4.5-4.6 one column and one filter at a time."""
    p = bank.patch_size
    filters = bank.weights_
    code = []
    for r in range(0, 56 - p + 1, stagger):
        for c in range(0, 56 - p + 1, stagger):
            field = window[r : r + p, c : c + p].reshape(1, -1)
            if np.ptp(field) == 0:
                code.append(np.zeros(len(filters)))
                continue
            white = bank.whiten(field)[0]
            s = np.array([w @ white / (np.linalg.norm(w) * np.linalg.norm(white)) for w in filters])
            kth = np.sort(s)[::-1][k - 1]
            code.append(np.where(s >= kth, s, 0.0))
    return np.concatenate(code)


def test_code_matches_naive_equations(bank, windows):
    coder = SparseCoder(bank, k=14)
    codes = coder.transform(windows)
    assert codes.shape == (5, 36 * 64) and coder.n_columns == 36
    for i in range(len(windows)):
        np.testing.assert_allclose(codes[i], naive_code(bank, windows[i], 14), atol=2e-5)


def test_top_k_per_column_and_grey_columns_silent(bank, windows):
    codes = SparseCoder(bank, k=14).transform(windows).reshape(5, 36, 64)
    nonzero = (codes != 0).sum(axis=2)
    assert np.all(nonzero[0] == 14)
    grey = np.array([[r >= 24 or c >= 32 for c in range(0, 41, 8)] for r in range(0, 41, 8)]).ravel()
    assert np.all(nonzero[1][grey] == 0) and np.all(nonzero[1][~grey] == 14)


def test_batched_equals_one_by_one_and_flat_input(bank, windows):
    coder = SparseCoder(bank, k=10)
    batch = coder.transform(windows)
    for i in range(len(windows)):
        np.testing.assert_array_equal(coder.transform(windows[i : i + 1].reshape(1, -1))[0], batch[i])


def test_bad_windows_are_rejected(bank):
    coder = SparseCoder(bank, k=14)
    with pytest.raises(ValueError, match=r"\(n, 56, 56\)"):
        coder.transform(np.zeros((2, 28, 28)))
    with pytest.raises(ValueError, match="NaN"):
        coder.transform(np.full((1, 56, 56), np.nan))
    with pytest.raises(ValueError, match="empty"):
        coder.transform(np.zeros((0, 56, 56)))
    with pytest.raises(ValueError, match="exceeds"):
        SparseCoder(bank, k=65).transform(np.zeros((1, 56, 56)))
    with pytest.raises(TypeError, match="FilterBank"):
        SparseCoder(filter_bank="bank").fit()


def test_clone_and_save_keep_the_filters(bank, windows, tmp_path):
    coder = SparseCoder(bank, k=10)
    np.testing.assert_array_equal(clone(coder).transform(windows), coder.transform(windows))
    io.save(coder, tmp_path / "coder.safetensors")
    np.testing.assert_array_equal(io.load(tmp_path / "coder.safetensors").transform(windows), coder.transform(windows))

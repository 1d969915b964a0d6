import numpy as np
import pytest
from sklearn.utils.estimator_checks import check_estimator

from cortexdev.decomposition import CCIPCA, hebb_update, oja_update
from cortexdev.plasticity import AmnesicSchedule


def known_spectrum(n=20000, d=30, seed=0):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((d, d)))
    eigenvalues = 40.0 * 0.6 ** np.arange(d)
    X = (rng.standard_normal((n, d)) * np.sqrt(eigenvalues)) @ Q.T + 5.0
    return X, Q, eigenvalues


def test_check_estimator():
    failures = check_estimator(CCIPCA(n_components=1), on_fail=None)
    failed = [f for f in failures if f["status"] == "failed"]
    assert not failed, [(f["check_name"], str(f["exception"])[:200]) for f in failed]


def test_top5_components_match_eigh():
    X, _, eigenvalues = known_spectrum()
    pca = CCIPCA(n_components=5).fit(X)
    w, v = np.linalg.eigh(np.cov(X.T))
    reference = v[:, ::-1][:, :5].T
    cosines = np.abs(np.sum(pca.components_ * reference, axis=1))
    assert np.all(cosines >= 0.99), cosines
    np.testing.assert_allclose(pca.explained_variance_, w[::-1][:5], rtol=0.15)
    np.testing.assert_allclose(pca.mean_, X.mean(axis=0), atol=1e-9)


def test_partial_fit_in_chunks_equals_fit():
    X, _, _ = known_spectrum(n=3000, d=10)
    whole = CCIPCA(n_components=4).fit(X)
    chunks = CCIPCA(n_components=4)
    for part in np.array_split(X, 7):
        chunks.partial_fit(part)
    np.testing.assert_allclose(chunks.components_, whole.components_, atol=1e-12)
    np.testing.assert_allclose(chunks.explained_variance_, whole.explained_variance_, rtol=1e-12)
    assert chunks.n_samples_seen_ == 3000


def test_fit_after_partial_fit_resets():
    X, _, _ = known_spectrum(n=2000, d=8)
    other = np.random.default_rng(5).standard_normal((500, 8)) * 7
    fresh = CCIPCA(n_components=3).fit(X)
    used = CCIPCA(n_components=3).partial_fit(other).partial_fit(other)
    used.fit(X)
    np.testing.assert_array_equal(used.components_, fresh.components_)
    np.testing.assert_array_equal(used.mean_, fresh.mean_)
    assert used.n_samples_seen_ == 2000


def test_transform_inverse_transform_roundtrip_with_all_components():
    X, _, _ = known_spectrum(n=5000, d=6)
    pca = CCIPCA().fit(X)
    Y = pca.transform(X[:50])
    assert Y.shape == (50, 6)
    # components are nearly orthonormal, so the full projection nearly inverts
    np.testing.assert_allclose(pca.inverse_transform(Y), X[:50], atol=0.5)


def test_amnesic_tracks_a_changed_subspace_better_than_plain():
    rng = np.random.default_rng(1)
    a = rng.standard_normal((6000, 5)) * [5, 1, 1, 1, 1]
    b = rng.standard_normal((3000, 5)) * [1, 5, 1, 1, 1]
    stream = np.vstack([a, b])
    amnesic = CCIPCA(n_components=1).fit(stream)
    plain = CCIPCA(n_components=1, schedule=AmnesicSchedule.plain()).fit(stream)
    assert abs(amnesic.components_[0, 1]) > abs(plain.components_[0, 1])


def test_bad_input_and_parameters():
    pca = CCIPCA(n_components=2).fit(np.random.default_rng(0).standard_normal((20, 3)))
    before = pca.components_.copy()
    with pytest.raises(ValueError, match="3 features"):
        pca.partial_fit(np.ones((5, 4)))
    with pytest.raises(ValueError):
        pca.partial_fit(np.array([[np.nan, 1.0, 2.0]]))
    np.testing.assert_array_equal(pca.components_, before)
    with pytest.raises(ValueError, match="n_components=5 must be <= n_features=3"):
        CCIPCA(n_components=5).fit(np.ones((4, 3)))
    with pytest.raises(ValueError, match="positive integer"):
        CCIPCA(n_components=0).fit(np.ones((4, 3)))


def test_hebb_grows_oja_converges_to_first_component():
    rng = np.random.default_rng(2)
    X, Q, _ = known_spectrum(n=6000, d=8, seed=3)
    X = (X - X.mean(axis=0)) / 5.0
    w_hebb = w_oja = rng.standard_normal(8) * 0.1
    for t, x in enumerate(X):
        rate = 1.0 / (50.0 + t)
        w_oja = oja_update(w_oja, x, rate)
        if t < 1000:
            w_hebb = hebb_update(w_hebb, x, 0.01)
    assert np.linalg.norm(w_hebb) > 100  # Hebb's rule is unstable
    assert np.linalg.norm(w_oja) == pytest.approx(1.0, abs=0.05)
    assert abs(w_oja @ Q[:, 0]) / np.linalg.norm(w_oja) > 0.99


def test_rules_on_a_stack_of_neurons():
    W = np.array([[1.0, 0.0], [0.0, 2.0]])
    x = np.array([1.0, 1.0])
    np.testing.assert_allclose(hebb_update(W, x, 0.5), [hebb_update(W[0], x, 0.5), hebb_update(W[1], x, 0.5)])
    np.testing.assert_allclose(oja_update(W, x, 0.5), [oja_update(W[0], x, 0.5), oja_update(W[1], x, 0.5)])
    with pytest.raises(ValueError, match="length"):
        oja_update(W, np.ones(3), 0.1)

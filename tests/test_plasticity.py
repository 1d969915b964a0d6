import numpy as np
import pytest

from cortexdev.plasticity import (
    AmnesicMeanCovariance,
    AmnesicSchedule,
    amnesic_mu,
    amnesic_weights,
    learning_rate,
    sample_weights,
)


def test_mu_three_sections_eq_3_18():
    s = AmnesicSchedule(t1=20, t2=200, c=2.0, r=2000.0)
    assert amnesic_mu(1, s) == 0.0
    assert amnesic_mu(20, s) == 0.0
    assert amnesic_mu(110, s) == pytest.approx(1.0)
    assert amnesic_mu(200, s) == pytest.approx(2.0)
    assert amnesic_mu(2200, s) == pytest.approx(3.0)
    n = np.arange(1, 5000)
    mu = amnesic_mu(n, s)
    assert np.all(np.diff(mu) >= 0), "mu is non-decreasing"
    # Continuous at the section borders.
    assert amnesic_mu(20.0001, s) == pytest.approx(0.0, abs=1e-4)
    assert amnesic_mu(200.0001, s) == pytest.approx(2.0, abs=1e-4)


def test_learning_rate_and_weights():
    s = AmnesicSchedule()
    assert learning_rate(1, s) == 1.0
    n = np.arange(1, 100)
    keep, phi = amnesic_weights(n, s)
    np.testing.assert_allclose(keep + phi, 1.0)
    np.testing.assert_allclose(phi, (1 + amnesic_mu(n, s)) / n)
    # Eq. 3.17 at time t = n + 1.
    t = n + 1
    np.testing.assert_allclose(keep, (t - 2 - amnesic_mu(n, s)) / (t - 1))


def test_phi_tends_to_one_over_r():
    for r in (500.0, 2000.0, 10000.0):
        s = AmnesicSchedule(r=r)
        phi = [learning_rate(n, s) for n in (10**6, 10**7, 10**8)]
        assert abs(phi[-1] - 1 / r) < abs(phi[0] - 1 / r)
        assert phi[-1] == pytest.approx(1 / r, rel=1e-3)


@pytest.mark.parametrize("schedule", [AmnesicSchedule(), AmnesicSchedule(t1=5, t2=50, c=3, r=100), AmnesicSchedule.plain()])
@pytest.mark.parametrize("n", [1, 2, 19, 21, 250, 3000])
def test_sample_weights_sum_to_one_eq_4_16(schedule, n):
    omega = sample_weights(n, schedule)
    assert omega.shape == (n,)
    assert np.all(omega >= 0)
    assert omega.sum() == pytest.approx(1.0, abs=1e-12)


def test_sample_weights_reproduce_the_recursion():
    """Omega of Eq. 4.15 is exactly the weight the recursion Eq. 4.13 gives each sample."""
    rng = np.random.default_rng(0)
    u = rng.standard_normal((300, 4))
    w = rng.standard_normal(4)  # initial value: replaced at age 1
    s = AmnesicSchedule()
    for age, sample in enumerate(u, start=1):
        keep, phi = amnesic_weights(age, s)
        w = keep * w + phi * sample
    np.testing.assert_allclose(w, sample_weights(len(u), s) @ u, rtol=1e-10)


def test_unbiased_eq_4_17():
    rng = np.random.default_rng(1)
    n, trials, mean = 400, 4000, 3.0
    omega = sample_weights(n)
    estimates = rng.normal(mean, 2.0, size=(trials, n)) @ omega
    # Standard error of the mean of the estimates: sqrt(eps * var / trials).
    se = np.sqrt(np.sum(omega**2) * 4.0 / trials)
    assert abs(estimates.mean() - mean) < 4 * se
    # And its variance is the error coefficient times the sample variance (Eq. 4.18).
    assert estimates.var() == pytest.approx(np.sum(omega**2) * 4.0, rel=0.1)


@pytest.mark.parametrize("n", [1, 7, 100, 1000])
def test_error_coefficient_with_mu_zero_is_one_over_n_eq_4_19(n):
    omega = sample_weights(n, AmnesicSchedule.plain())
    np.testing.assert_allclose(omega, 1.0 / n)
    assert np.sum(omega**2) == pytest.approx(1.0 / n)


def test_amnesic_error_coefficient_exceeds_plain_mean():
    # The amnesic average trades variance for plasticity: eps(n) > 1/n past t1.
    assert np.sum(sample_weights(1000) ** 2) > 1 / 1000
    assert np.sum(sample_weights(20) ** 2) == pytest.approx(1 / 20)


def test_schedule_validation():
    with pytest.raises(ValueError, match="t1 < t2"):
        AmnesicSchedule(t1=200, t2=20)
    with pytest.raises(ValueError, match="negative retention"):
        AmnesicSchedule(t1=0, t2=10, c=2.0)
    with pytest.raises(TypeError):
        AmnesicSchedule(c="2")
    with pytest.raises(ValueError, match=">= 1"):
        learning_rate(0)


def test_amnesic_mean_covariance_plain_matches_batch():
    rng = np.random.default_rng(2)
    X = rng.standard_normal((500, 3)) @ np.array([[2.0, 0.3, 0], [0, 1, 0.5], [0, 0, 0.2]])
    acc = AmnesicMeanCovariance(3, schedule=AmnesicSchedule.plain())
    acc.update(X[:200]).update(X[200:])
    np.testing.assert_allclose(acc.mean_, X.mean(axis=0), atol=1e-12)
    # Eq. 2.3 with mu = 0 converges to the sample covariance (it uses the running mean).
    np.testing.assert_allclose(acc.covariance_, np.cov(X.T, bias=True), rtol=0.03, atol=0.02)
    assert acc.n_samples_seen_ == 500


def test_amnesic_mean_tracks_a_change():
    # After a jump in the stream the amnesic mean follows faster than the plain mean.
    X = np.concatenate([np.zeros((3000, 1)), np.ones((2000, 1))])
    amnesic = AmnesicMeanCovariance(1, covariance=False).update(X)
    plain = AmnesicMeanCovariance(1, schedule=AmnesicSchedule.plain(), covariance=False).update(X)
    assert plain.mean_[0] == pytest.approx(0.4)
    assert amnesic.mean_[0] > 0.8


def test_amnesic_mean_bad_input_leaves_state():
    acc = AmnesicMeanCovariance(2).update(np.ones((3, 2)))
    before = (acc.mean_.copy(), acc.covariance_.copy(), acc.n_samples_seen_)
    with pytest.raises(ValueError, match="2 features"):
        acc.update(np.ones((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        acc.update(np.array([[1.0, np.nan]]))
    np.testing.assert_array_equal(acc.mean_, before[0])
    np.testing.assert_array_equal(acc.covariance_, before[1])
    assert acc.n_samples_seen_ == before[2]


def test_a_long_schedule_is_checked_without_an_array_of_its_ages():
    """The retention check reads each section's first and last ages, not all t2 of them (a file may ask t2 = 1e12)."""
    schedule = AmnesicSchedule(t1=20, t2=1e12, c=2.0, r=2000.0)
    assert schedule.t2 == 1e12
    with pytest.raises(ValueError, match="negative retention"):
        AmnesicSchedule(t1=1, t2=1e12, c=1e12)

import numpy as np
import pytest
from sklearn.neighbors import NearestNeighbors

from cortexdev import io
from cortexdev.motivation import MotivationalSystem, TemperatureSchedule, boltzmann_probabilities, q_learning_update
from cortexdev.navigation.convergence import Config, run, visits_to_converge
from cortexdev.plasticity import AmnesicSchedule


def states(n=6, seed=0):
    """A NearestNeighbors stand-in for a tree: state i is the point i on a line."""
    points = np.arange(n, dtype=np.float64)[:, None] * np.ones((1, 3))
    return NearestNeighbors().fit(points), points


def test_eq_2_9_against_hand_computed_update():
    # (1 - alpha) Q + alpha (r + gamma Q') = 0.75 * 0.5 + 0.25 * (1 + 0.1 * 2)
    assert q_learning_update(0.5, 1.0, 2.0, 0.25, 0.1) == pytest.approx(0.675)
    tree, points = states()
    m = MotivationalSystem(n_actions=3, discount=0.5, schedule=AmnesicSchedule.plain(), random_state=0)
    m.observe(tree, points[2])
    m.reward(2.0, action=1)
    m.observe(tree, points[4])  # Q(s4) is 0 everywhere: Q(s2, a1) = Phi(1) * (2 + 0.5 * 0) = 2
    assert m.q_values_[2].tolist() == [0.0, 2.0, 0.0]
    m.reward(3.0, action=0)
    m.observe(tree, points[2])  # Q(s4, a0) = 3 + 0.5 * max Q(s2) = 3 + 0.5 * 2
    assert m.q_values_[4].tolist() == [4.0, 0.0, 0.0]
    m.reward(1.0, action=1)
    m.observe(tree, points[4])  # second update of Q(s2, a1): alpha = Phi(2) = 1/2, Q' = max Q(s4) = 4
    assert m.q_values_[2, 1] == pytest.approx(0.5 * 2.0 + 0.5 * (1.0 + 0.5 * 4.0))
    assert m.ages_[[2, 4]].tolist() == [2, 1] and m.visits_[[2, 4]].tolist() == [2, 2]


def test_step_size_follows_the_amnesic_schedule():
    tree, points = states()
    schedule = AmnesicSchedule(t1=1, t2=4, c=1.0, r=10.0)
    m = MotivationalSystem(n_actions=2, discount=0.0, schedule=schedule)
    expected = 0.0
    for n, r in enumerate([1.0, 0.0, 1.0, 1.0, 0.0, 0.0], start=1):
        m.observe(tree, points[0])
        m.reward(r, action=0)
        m.end_episode()
        phi = schedule.learning_rate(n)
        expected = (1 - phi) * expected + phi * r
        assert m.q_values_[0, 0] == pytest.approx(expected)


def test_prototype_updating_queue_updates_the_k_nearest_states():
    tree, points = states()
    m = MotivationalSystem(n_actions=2, n_neighbors=3, discount=0.0)
    queue = m.observe(tree, points[3] + 0.1)
    assert queue.tolist() == [3, 4, 2]
    m.reward(1.0, action=1)
    m.end_episode()
    assert m.q_values_[:, 1].tolist() == [0, 0, 1, 1, 1]  # the table grows to the largest id seen
    assert m.q_values_[:, 0].tolist() == [0] * 5
    assert m.ages_.tolist() == [0, 0, 1, 1, 1] and m.visits_.tolist() == [0, 0, 0, 1, 0]


def test_boltzmann_probabilities_follow_eq_2_10_and_sum_to_one():
    q = np.array([[0.3, -1.0, 2.0, 0.0, 0.5], [1.0, 1.0, 1.0, 1.0, 1.0]])
    tau = np.array([0.7, 3.0])
    p = boltzmann_probabilities(q, tau)
    expected = np.exp(q / tau[:, None]) / np.exp(q / tau[:, None]).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(p, expected, rtol=1e-12)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    cold = boltzmann_probabilities(np.array([1000.0, 999.0]), 1e-3)  # no overflow at a tiny temperature
    np.testing.assert_allclose(cold, [1.0, 0.0])
    with pytest.raises(ValueError, match="positive"):
        boltzmann_probabilities(q, 0.0)


def test_actions_are_drawn_with_the_boltzmann_probabilities():
    tree, points = states()
    m = MotivationalSystem(n_actions=3, random_state=1, temperature=TemperatureSchedule(c1=0.0, c2=1.0))
    m.observe(tree, points[0])
    m.q_values_[0] = [0.0, 1.0, -1.0]
    counts = np.bincount([m.act() for _ in range(20_000)], minlength=3) / 20_000
    np.testing.assert_allclose(counts, m.probabilities(), atol=0.015)


def test_temperature_follows_eq_2_11():
    s = TemperatureSchedule(c1=10.0, c2=0.2, mu=6.0, sigma=2.0)
    ages = np.array([0, 3, 6, 9, 30])
    expected = 10.0 / (np.sqrt(2 * np.pi) * 2.0) * np.exp(-0.5 * ((ages - 6.0) / 2.0) ** 2) + 0.2
    np.testing.assert_allclose(s(ages), expected, rtol=1e-12)
    tau = TemperatureSchedule()(np.arange(60))
    assert tau[0] < tau[10] and np.argmax(tau) == 10 and tau[-1] == pytest.approx(0.05)
    with pytest.raises(ValueError, match="c2"):
        TemperatureSchedule(c2=0.0)


def test_temperature_uses_the_state_age():
    tree, points = states()
    schedule = TemperatureSchedule(c1=5.0, c2=0.1, mu=2.0, sigma=1.0)
    m = MotivationalSystem(n_actions=2, n_neighbors=2, temperature=schedule)
    m.observe(tree, points[0])
    m.q_values_[:2] = [[1.0, 0.0], [1.0, 0.0]]
    m.ages_[:2] = [0, 2]
    np.testing.assert_allclose(m.probabilities([0, 1]),
                               boltzmann_probabilities(np.array([[1.0, 0.0]] * 2), schedule(np.array([0, 2]))))


def test_same_seed_same_run_and_save_load_round_trip(tmp_path):
    tree, points = states()

    def drive(m, steps):
        actions = []
        for t in range(steps):
            m.observe(tree, points[t % 6])
            a = m.act()
            m.reward(1.0 if a == 2 else -1.0, action=a)
            actions.append(a)
        return actions

    a = MotivationalSystem(n_neighbors=2, random_state=7)
    b = MotivationalSystem(n_neighbors=2, random_state=7)
    assert drive(a, 40) == drive(b, 40)
    np.testing.assert_array_equal(a.q_values_, b.q_values_)
    io.save(a, tmp_path / "m.safetensors")
    c = io.load(tmp_path / "m.safetensors")
    assert c.get_params() == a.get_params()
    for name in ("q_values_", "ages_", "visits_", "action_updates_", "queue_"):
        np.testing.assert_array_equal(getattr(c, name), getattr(a, name))
    assert c.pending_ == a.pending_
    assert drive(a, 20) == drive(c, 20)
    np.testing.assert_array_equal(a.q_values_, c.q_values_)


def test_bad_input_raises_and_leaves_the_state_unchanged():
    tree, points = states()
    m = MotivationalSystem(n_actions=3)
    with pytest.raises(ValueError, match="observe"):
        m.act()
    m.observe(tree, points[1])
    before = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(m).items() if k.endswith("_")}
    with pytest.raises(ValueError, match="action"):
        m.reward(1.0, action=3)
    with pytest.raises(ValueError, match="reward"):
        m.reward(np.nan, action=0)
    with pytest.raises(ValueError, match=">= 0"):
        m.observe_states([-1])
    with pytest.raises(TypeError, match="integers"):
        m.observe_states([1.5])
    with pytest.raises(ValueError, match="never observed"):
        m.predict([10])
    with pytest.raises(ValueError, match="one sample"):
        m.observe(tree, points[:2])
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(m, k), v)
    m.reward(1.0, action=0)
    with pytest.raises(ValueError, match="already waiting"):
        m.reward(1.0, action=0)


def test_visits_to_converge():
    assert visits_to_converge([0, 1, 1, 1], 1) == 2
    assert visits_to_converge([1, 1], 1) == 1
    assert visits_to_converge([1, 0, 1, 3, 1, 1], 1) == 5
    assert visits_to_converge([1, 1, 0], 1) == 0


def test_figs_2_9_to_2_11_knn_updating_converges_at_least_3x_faster():
    result = run(Config(seed=0))
    m = result.metrics
    assert m["top1_converged"] == 1.0 and m["topk_converged"] == 1.0
    assert 12 <= m["top1_visits_mean"] <= 24  # the dissertation: about 17 visits
    assert m["topk_visits_mean"] <= 6  # about 5
    assert m["top1_visits_mean"] >= 3 * m["topk_visits_mean"]
    final = result.top1_trace.q_values[-1]  # Fig. 2.9: a2 largest, the other actions negative
    assert np.argmax(final) == 1 and np.all(np.delete(final, 1) < 0)
    trace = result.topk_trace  # Fig. 2.10: k-NN updating ages a state ~k times per visit
    assert len(trace.q_values) > 3 * len(trace.actions) and trace.visited.sum() == len(trace.actions)
    np.testing.assert_allclose(trace.probabilities.sum(axis=1), 1.0)  # Fig. 2.11a
    assert len(trace.draws) == len(trace.actions) == len(trace.probabilities) > 0
    for p, u, action in zip(trace.probabilities, trace.draws, trace.actions):  # Fig. 2.11: u picks its range
        assert np.sum(np.cumsum(p)[:-1] <= u) == action
    np.testing.assert_array_equal(run(Config(seed=0)).topk_visits, result.topk_visits)


def test_a_state_id_beyond_max_states_is_refused_before_any_allocation():
    m = MotivationalSystem(n_actions=3, random_state=0)
    m.observe_states([4])
    before = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in vars(m).items() if k != "_rng"}
    with pytest.raises(ValueError, match="max_states"):
        m.observe_states([10**9])
    for key, value in before.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(getattr(m, key), value)
        else:
            assert getattr(m, key) == value
    assert m.q_values_.shape == (5, 3)
    small = MotivationalSystem(n_actions=2, max_states=10)
    small.observe_states([9])
    with pytest.raises(ValueError, match="below max_states=10"):
        small.observe_states([10])

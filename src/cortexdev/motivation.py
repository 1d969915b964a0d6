"""The motivational system (§2.5): Q-learning of internal actions over tree states.

A first-level tree (:mod:`cortexdev.tree`) maps a window image to its nearest
prototypes; each prototype id is a *state* s with one Q-value per internal
action (the boundary types a1..a5). The motivational system picks an action
by Boltzmann exploration and learns from the teacher's rewards:

=========================  =================================================  =========
symbol                     meaning                                            equation
=========================  =================================================  =========
Q(s, a)                    value of internal action a in state s              Eq. 2.9
alpha = Phi(n)             step size: amnesic learning rate of the n-th       Eq. 2.9,
                           update of Q(s, a) (:mod:`cortexdev.plasticity`)    Eq. 4.11
gamma                      discount rate                                      Eq. 2.9
p(s, a_i)                  Boltzmann probability of action a_i                Eq. 2.10
tau(t)                     temperature at state age t (Gaussian + floor)      Eq. 2.11
c1, c2, mu, sigma          temperature area, floor, peak age and width        Eq. 2.11
PUQ                        prototype updating queue: the k nearest states,    §2.5.3
                           all updated by each reward
=========================  =================================================  =========

A state's *age* t is the number of Q-updates it has received (n_u of §2.7.2);
its *visits* count the times it was the top-1 match (n_v). With top-k
updating a state ages about k times faster than it is visited, so it passes
its exploration phase (the temperature's peak) in about 1/k of the visits.

The dissertation gives no values for c1, c2, mu, sigma or gamma. The defaults
here put the temperature's peak (about 2, where a Q gap of 2 still leaves a
wrong action likely) at age 10 and let it fall back to its floor 0.05 by about
age 20, so a single state visited alone converges in about 17 visits as in
Fig. 2.9; gamma = 0.1 keeps the punished actions' values negative (Fig. 2.9).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cortexdev._checks import (
    MAX_COUNT, check_array, check_finite_scale, check_schedule, check_unit_interval, has_state, is_int,
)
from cortexdev.io import register
from cortexdev.plasticity import learning_rate

__all__ = [
    "MotivationalSystem",
    "NeighbourSearch",
    "TemperatureSchedule",
    "boltzmann_probabilities",
    "q_learning_update",
]


class NeighbourSearch(Protocol):
    """What the prototype updating queue needs of a tree: its k nearest prototypes.

    :class:`cortexdev.tree.LBIHDRClassifier` and a fitted
    :class:`sklearn.neighbors.NearestNeighbors` both qualify.
    """

    def kneighbors(self, X, n_neighbors=None, return_distance=True):
        """(distances, ids), each (n_samples, n_neighbors), nearest first."""


@register
@dataclass(frozen=True)
class TemperatureSchedule:
    """The age-dependent Gaussian temperature of Eq. 2.11.

    ``tau(t) = c1 / (sqrt(2 pi) sigma) * exp(-(t - mu)^2 / (2 sigma^2)) + c2``:
    small for a new state, largest (``c1 / (sqrt(2 pi) sigma) + c2``) at age
    ``mu``, then back to the floor ``c2``.

    Parameters
    ----------
    c1 : float
        Area of the Gaussian; sets the largest temperature.
    c2 : float
        Floor: the temperature of a new and of a mature state (> 0).
    mu : float
        Age of the largest temperature.
    sigma : float
        Width of the exploration phase, in updates.

    Examples
    --------
    >>> s = TemperatureSchedule(c1=10.0, c2=0.1, mu=5.0, sigma=2.0)
    >>> round(float(s(5)), 4)
    2.0947
    """

    c1: float = 25.0
    c2: float = 0.05
    mu: float = 10.0
    sigma: float = 5.0

    def __post_init__(self) -> None:
        for name in ("c1", "c2", "mu", "sigma"):
            _finite(getattr(self, name), f"TemperatureSchedule.{name}")
        if self.c1 < 0:
            raise ValueError(f"TemperatureSchedule.c1 must be >= 0, got {self.c1}")
        if not self.c2 > 0:
            raise ValueError(f"TemperatureSchedule.c2 must be > 0 (the temperature must stay positive), got {self.c2}")
        if not self.sigma > 0:
            raise ValueError(f"TemperatureSchedule.sigma must be > 0, got {self.sigma}")

    def __call__(self, age):
        """tau at state age ``age`` (Eq. 2.11), vectorised."""
        t = np.asarray(age, dtype=np.float64)
        z = (t - self.mu) / self.sigma
        tau = self.c1 / (np.sqrt(2.0 * np.pi) * self.sigma) * np.exp(-0.5 * z * z) + self.c2
        return tau if np.ndim(tau) else float(tau)


def q_learning_update(q, reward, next_value, step_size, discount):
    """The modified Q-learning update of Eq. 2.9.

    ``Q(s(t), a*(t)) <- (1 - alpha) Q(s(t), a*(t)) + alpha (r(t+1) + gamma Q(s(t+1), a*(t+1)))``

    Parameters
    ----------
    q : float or ndarray
        Current Q(s(t), a*(t)) (one per state of the queue).
    reward : float
        r(t+1).
    next_value : float
        Q(s(t+1), a*(t+1)), the value of the best action in the next state.
    step_size : float or ndarray
        alpha, in [0, 1].
    discount : float
        gamma, in [0, 1].

    Examples
    --------
    >>> q_learning_update(0.5, 1.0, 2.0, 0.25, 0.1)
    0.675
    """
    return (1.0 - step_size) * q + step_size * (reward + discount * next_value)


def boltzmann_probabilities(q_values, temperature):
    """Boltzmann (softmax) action probabilities of Eq. 2.10.

    ``p(s, a_i) = exp(Q(s, a_i) / tau) / sum_j exp(Q(s, a_j) / tau)``, along
    the last axis of ``q_values``; ``temperature`` broadcasts against the
    other axes. Computed with the largest Q subtracted, so a small tau does
    not overflow.
    """
    q = np.asarray(q_values, dtype=np.float64)
    tau = np.asarray(temperature, dtype=np.float64)
    if np.any(~(tau > 0)) or np.any(~np.isfinite(tau)):
        raise ValueError(f"temperature must be positive and finite, got {temperature!r}")
    scaled = q / tau[..., None]
    scaled -= scaled.max(axis=-1, keepdims=True)
    weights = np.exp(scaled)
    return weights / weights.sum(axis=-1, keepdims=True)


@register
class MotivationalSystem:
    """Q-values of internal actions per tree state, Boltzmann exploration and k-NN updating (§2.5).

    One time step, as in §2.6 steps 3, 5 and 6::

        ids = motivation.observe(tree, x)   # fills the PUQ with the k nearest states
        a = motivation.act()                # Boltzmann choice at the top-1 state
        motivation.reward(r)                # teacher's reward for a

    The update of Eq. 2.9 needs Q(s(t+1), a*(t+1)), so a reward waits in the
    queue until the next :meth:`observe` (or :meth:`end_episode`, where the
    next value is 0) and is then applied to action ``a`` of every queued state.

    Parameters
    ----------
    n_actions : int, default 5
        Internal actions (boundary types a1..a5).
    n_neighbors : int, default 1
        k of the prototype updating queue (1: top-1 updating).
    discount : float, default 0.1
        gamma of Eq. 2.9.
    schedule : AmnesicSchedule or None
        Step-size schedule: alpha = Phi(n) for the n-th update of Q(s, a), so
        the first update replaces the initial value and alpha tends to 1/r.
        None means ``AmnesicSchedule()``.
    temperature : TemperatureSchedule or None
        Eq. 2.11; None means ``TemperatureSchedule()``.
    initial_value : float, default 0.0
        Q of a state never updated.
    random_state : int, Generator or None
        Seeds the Boltzmann draws.
    max_states : int, default 1 000 000
        The largest number of states the table may hold: a state id must be
        below it (the Q-table grows to the largest id seen, 8 bytes per action
        and state, so an id is a memory request).

    Rewards, next values and ``initial_value`` must be finite with |value| <= 1e75
    (``cortexdev._checks.MAX_MAGNITUDE``); a rejected call changes nothing.

    Attributes
    ----------
    q_values_ : ndarray (n_states, n_actions)
    ages_ : ndarray of int64 (n_states,)
        Q-updates each state received (n_u); the temperature's t.
    visits_ : ndarray of int64 (n_states,)
        Times each state was the top-1 match (n_v).
    action_updates_ : ndarray of int64 (n_states, n_actions)
        Updates of each Q(s, a): n of its step size Phi(n).
    queue_ : ndarray of int64 (k,)
        The prototype updating queue: the states of the last :meth:`observe`, nearest first.
    pending_ : tuple or None
        (action, reward) awaiting the next state's value.

    Examples
    --------
    >>> from sklearn.neighbors import NearestNeighbors
    >>> states = NearestNeighbors().fit(np.eye(3))
    >>> m = MotivationalSystem(n_actions=2, n_neighbors=2, random_state=0)
    >>> m.observe(states, np.eye(3)[0]).tolist()
    [0, 1]
    >>> m.reward(1.0, action=1)
    >>> m.end_episode()
    >>> m.q_values_[:2].tolist()
    [[0.0, 1.0], [0.0, 1.0]]
    """

    def __init__(self, n_actions=5, n_neighbors=1, discount=0.1, schedule=None, temperature=None,
                 initial_value=0.0, random_state=None, max_states=1_000_000):
        self.n_actions = n_actions
        self.n_neighbors = n_neighbors
        self.discount = discount
        self.schedule = schedule
        self.temperature = temperature
        self.initial_value = initial_value
        self.random_state = random_state
        self.max_states = max_states

    def get_params(self, deep: bool = False) -> dict:
        return {name: getattr(self, name) for name in (
            "n_actions", "n_neighbors", "discount", "schedule", "temperature", "initial_value", "random_state",
            "max_states")}

    # -- the time step -------------------------------------------------------------------------------------

    def observe(self, tree: NeighbourSearch, x) -> np.ndarray:
        """Query ``tree`` for the k nearest states of the sample ``x`` and queue them (§2.6 step 3).

        Returns the queued state ids, nearest first. A pending reward is first
        applied with the new top-1 state's best value as Q(s(t+1), a*(t+1)).
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 1 or not len(x):
            raise ValueError(f"x must be one sample, a non-empty 1-d array, got shape {x.shape}")
        _, ids = tree.kneighbors(x[None, :], n_neighbors=self.n_neighbors)
        return self.observe_states(np.asarray(ids)[0])

    def observe_states(self, states) -> np.ndarray:
        """Queue the state ids ``states`` (nearest first, as a tree's ``kneighbors`` row gives them)."""
        self._check_params()
        states = _state_ids(states)
        if len(states) > self.n_neighbors:
            raise ValueError(f"got {len(states)} states, but the queue holds n_neighbors={self.n_neighbors}")
        if states.max() >= self.max_states:
            raise ValueError(f"state ids must be below max_states={self.max_states}, got {int(states.max())}")
        self._grow(int(states.max()) + 1)
        if self.pending_ is not None:
            self._apply_pending(float(self.q_values_[states[0]].max()))
        self.queue_ = states
        self.visits_[states[0]] += 1
        return states

    def probabilities(self, states=None) -> np.ndarray:
        """Boltzmann probabilities (Eq. 2.10) at each state's own temperature (Eq. 2.11).

        ``states`` None: the top-1 queued state, (n_actions,); else (len(states), n_actions).
        """
        self._check_fitted()
        if states is None:
            return self.probabilities(self.queue_[:1])[0]
        states = self._known(states)
        return boltzmann_probabilities(self.q_values_[states], self._temperature(self.ages_[states]))

    def act(self, return_draw: bool = False):
        """Draw an internal action at the top-1 queued state by Boltzmann exploration.

        The action is the range of the cumulative probabilities that a uniform
        draw u falls in (Fig. 2.11a); ``return_draw`` returns ``(action, u)``.
        """
        p = self.probabilities()
        draw = float(self._rng.random())
        action = int(min(np.searchsorted(np.cumsum(p), draw, side="right"), self.n_actions - 1))
        return (action, draw) if return_draw else action

    def reward(self, value: float, action: int) -> None:
        """The teacher's reward r(t+1) for ``action`` taken at the queued states (§2.6 step 5)."""
        self._check_params()
        self._check_fitted()
        value = _finite(value, "reward")
        _check_action(action, self.n_actions)
        if self.pending_ is not None:
            raise ValueError("a reward is already waiting for the next state; call observe() or end_episode() first")
        self.pending_ = (int(action), value)

    def end_episode(self) -> None:
        """Apply a pending reward with no next state (Q(s(t+1), a*(t+1)) = 0)."""
        if getattr(self, "pending_", None) is not None:
            self._apply_pending(0.0)

    def predict(self, states) -> np.ndarray:
        """a*: the action of largest Q-value of each state."""
        self._check_fitted()
        return np.argmax(self.q_values_[self._known(states)], axis=1)

    def update(self, states, action: int, reward: float, next_value: float) -> None:
        """Eq. 2.9 on Q(s, action) for every s in ``states``, each with its own step size Phi(n)."""
        self._check_params()
        self._check_fitted()
        states = np.unique(self._known(states))
        _check_action(action, self.n_actions)
        reward, next_value = _finite(reward, "reward"), _finite(next_value, "next_value")
        self.action_updates_[states, action] += 1
        self.ages_[states] += 1
        alpha = learning_rate(self.action_updates_[states, action], self.schedule)
        self.q_values_[states, action] = q_learning_update(
            self.q_values_[states, action], reward, next_value, alpha, self.discount)

    # -- internals -----------------------------------------------------------------------------------------

    def _apply_pending(self, next_value: float) -> None:
        action, value = self.pending_
        self.update(self.queue_, action, value, next_value)
        self.pending_ = None

    def _temperature(self, ages):
        return (self.temperature or TemperatureSchedule())(ages)

    def _grow(self, n_states: int) -> None:
        if not hasattr(self, "q_values_"):
            self.q_values_ = np.empty((0, self.n_actions))
            self.ages_ = np.zeros(0, dtype=np.int64)
            self.visits_ = np.zeros(0, dtype=np.int64)
            self.action_updates_ = np.zeros((0, self.n_actions), dtype=np.int64)
            self.queue_ = np.zeros(0, dtype=np.int64)
            self.pending_ = None
            self._rng = np.random.default_rng(self.random_state)
        extra = n_states - len(self.ages_)
        if extra > 0:
            self.q_values_ = np.vstack([self.q_values_, np.full((extra, self.n_actions), float(self.initial_value))])
            self.ages_ = np.concatenate([self.ages_, np.zeros(extra, dtype=np.int64)])
            self.visits_ = np.concatenate([self.visits_, np.zeros(extra, dtype=np.int64)])
            self.action_updates_ = np.vstack([self.action_updates_, np.zeros((extra, self.n_actions), dtype=np.int64)])

    def _known(self, states) -> np.ndarray:
        states = _state_ids(states)
        if states.max() >= len(self.ages_):
            raise ValueError(f"state {int(states.max())} was never observed; {len(self.ages_)} states are known")
        return states

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the table fits them (:func:`cortexdev.io.load`).

        Checks the parameters and, once a state was observed, for n states
        (n <= ``max_states``): ``q_values_`` finite float64 (n, n_actions),
        ``ages_`` and ``visits_`` int64 (n,) and ``action_updates_`` int64
        (n, n_actions), all >= 0; ``queue_`` int64 of at most
        ``n_neighbors`` state ids in [0, n); ``pending_`` None or (action in
        [0, n_actions), finite reward) with a non-empty queue; the generator.
        """
        self._check_params()
        names = ("q_values_", "ages_", "visits_", "action_updates_", "queue_", "pending_", "_rng")
        if not has_state(self, names, "the system"):
            return
        n = len(check_array("ages_", self.ages_, np.int64, (None,), low=0, high=MAX_COUNT))
        if n > self.max_states:
            raise ValueError(f"the table holds {n} states, more than max_states={self.max_states}")
        check_array("q_values_", self.q_values_, np.float64, (n, self.n_actions))
        check_array("visits_", self.visits_, np.int64, (n,), low=0, high=MAX_COUNT)
        check_array("action_updates_", self.action_updates_, np.int64, (n, self.n_actions), low=0, high=MAX_COUNT)
        queue = check_array("queue_", self.queue_, np.int64, (None,), low=0, high=n - 1)
        if len(queue) > self.n_neighbors:
            raise ValueError(f"queue_ holds {len(queue)} states, more than n_neighbors={self.n_neighbors}")
        pending = self.pending_
        if pending is not None:
            if type(pending) is not tuple or len(pending) != 2 or not len(queue):
                raise ValueError(f"pending_ must be None or (action, reward) awaiting a queued state, got {pending!r}")
            _check_action(pending[0], self.n_actions)
            _finite(pending[1], "pending_ reward")
        if not isinstance(self._rng, np.random.Generator):
            raise ValueError(f"_rng must be a numpy Generator, got {type(self._rng).__name__}")

    def _check_fitted(self) -> None:
        if not hasattr(self, "q_values_") or not len(self.queue_):
            raise ValueError("no state observed yet; call observe() first")

    def _check_params(self) -> None:
        for name in ("n_actions", "n_neighbors", "max_states"):
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        check_unit_interval("discount", self.discount)
        _finite(self.initial_value, "initial_value")
        check_schedule(self.schedule)
        if self.temperature is not None and not isinstance(self.temperature, TemperatureSchedule):
            raise TypeError(f"temperature must be a TemperatureSchedule or None, got {type(self.temperature).__name__}")
        if hasattr(self, "q_values_") and self.q_values_.shape[1] != self.n_actions:
            raise ValueError(f"n_actions={self.n_actions}, but the Q-table was built for {self.q_values_.shape[1]}")


def _state_ids(states) -> np.ndarray:
    array = np.asarray(states)
    if array.ndim == 0:
        array = array[None]
    if array.ndim != 1 or not len(array):
        raise ValueError(f"states must be a non-empty 1-d array of prototype ids, got shape {array.shape}")
    if array.dtype.kind not in "iu":
        raise TypeError(f"state ids must be integers, got dtype {array.dtype}")
    if array.min() < 0:
        raise ValueError(f"state ids must be >= 0, got {int(array.min())}")
    return array.astype(np.int64)


def _check_action(action, n_actions: int) -> None:
    if not is_int(action) or not 0 <= action < n_actions:
        raise ValueError(f"action must be an int in [0, {n_actions}), got {action!r}")


def _finite(value, name: str) -> float:
    """``value`` as a float, if it is a finite real number of magnitude at most ``MAX_MAGNITUDE``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return float(check_finite_scale(name, float(value)))

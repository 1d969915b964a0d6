"""Q-learning of covert behaviours (§2.7.2, Figs. 2.9-2.11): visits until a state's action converges.

Two runs of the motivational system (:mod:`cortexdev.motivation`) over the
states of a first-level LBIHDR tree, the teacher rewarding the correct
boundary type with +1 and any other with -1:

- *top-1*: one window image visited ``n_visits`` times, only its own state
  updated (Fig. 2.9; the dissertation: about 17 visits to converge);
- *top-k*: ``n_images`` consecutive, slowly changing images presented
  ``n_repeats`` times in order, each reward updating the k nearest states
  (Figs. 2.10-2.11; the dissertation: about 5 visits with k = 5).

A state has *converged* at visit n when every later visit chooses the correct
action: ``visits_to_converge`` is one more than the last visit with a wrong
choice. The window images are drawn here (grass left of a road edge that
drifts slowly through range a2), so the run needs no recorded frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cortexdev.motivation import MotivationalSystem, TemperatureSchedule
from cortexdev.tree import LBIHDRClassifier

__all__ = ["Config", "Result", "RunTrace", "run", "visits_to_converge", "window_images"]

WINDOW_SHAPE = (20, 80, 3)
GRASS = np.array([102.0, 204.0, 102.0])
ROAD = np.array([102.0, 102.0, 102.0])


@dataclass
class Config:
    """Settings of the two runs."""

    n_actions: int = 5
    """Internal actions (boundary types a1..a5)."""
    correct_action: int = 1
    """The action the teacher rewards (a2, as in §2.7.2)."""
    n_visits: int = 30
    """Top-1 run: visits of the single image (Fig. 2.9 plots 30)."""
    n_runs: int = 20
    """Top-1 run: independent repetitions averaged (one run is one sample of the Boltzmann draws)."""
    n_images: int = 50
    """Top-k run: consecutive images."""
    n_repeats: int = 20
    """Top-k run: presentations of the whole sequence."""
    n_neighbors: int = 5
    """k of the top-k run's prototype updating queue."""
    discount: float = 0.1
    """gamma of Eq. 2.9."""
    temperature: TemperatureSchedule = field(default_factory=TemperatureSchedule)
    """Eq. 2.11."""
    noise: float = 8.0
    """Pixel noise (standard deviation, 0-255 scale) of the window images."""
    seed: int = 0


@dataclass
class RunTrace:
    """What one state went through (the curves of Figs. 2.9-2.11)."""

    q_values: np.ndarray
    """(n_updates + 1, n_actions): Q after each of the state's updates, the initial values first (Fig. 2.10)."""
    visited: np.ndarray
    """(n_updates + 1,) bool: the state was the top-1 match when it reached this row's Q (the '+' of Fig. 2.10)."""
    probabilities: np.ndarray
    """(n_visits, n_actions): Boltzmann probabilities at each top-1 visit (Fig. 2.11a)."""
    draws: np.ndarray
    """(n_visits,): the uniform number that picked the action (the '+' of Fig. 2.11a)."""
    actions: np.ndarray
    """(n_visits,): the chosen action (Fig. 2.11b)."""


@dataclass
class Result:
    config: Config
    top1_visits: np.ndarray
    """(n_runs,): visits to converge of the single image, per run (0 if it never converged)."""
    topk_visits: np.ndarray
    """(n_images,): visits to converge of each image's state in the top-k run."""
    top1_trace: RunTrace
    """The first top-1 run."""
    topk_trace: RunTrace
    """The top-k run's middle image."""

    @property
    def metrics(self) -> dict:
        return {
            "top1_visits_mean": float(self.top1_visits.mean()),
            "topk_visits_mean": float(self.topk_visits.mean()),
            "speedup": float(self.top1_visits.mean() / self.topk_visits.mean()),
            "top1_converged": float(np.mean(self.top1_visits > 0)),
            "topk_converged": float(np.mean(self.topk_visits > 0)),
            "dissertation": {"top1_visits": 17, "topk_visits": 5},
        }


def window_images(edges, noise: float, rng: np.random.Generator) -> np.ndarray:
    """Window images (n, 20*80*3) in [0, 1]: grass left of column ``edge``, road right, plus noise."""
    columns = np.arange(WINDOW_SHAPE[1]) + 0.5
    road = np.clip(columns[None, :] - np.asarray(edges, dtype=np.float64)[:, None] + 0.5, 0.0, 1.0)
    rows = road[:, None, :, None] * ROAD + (1.0 - road[:, None, :, None]) * GRASS
    images = np.broadcast_to(rows, (len(road), *WINDOW_SHAPE)) + rng.normal(0.0, noise, (len(road), *WINDOW_SHAPE))
    return (np.clip(images, 0.0, 255.0) / 255.0).reshape(len(road), -1)


def visits_to_converge(actions, correct_action: int) -> int:
    """One more than the last visit (counted from 1) with a wrong action; 0 if the last visit was wrong."""
    wrong = np.flatnonzero(np.asarray(actions) != correct_action)
    if not len(wrong):
        return 1
    return 0 if wrong[-1] == len(actions) - 1 else int(wrong[-1]) + 2


def _states(images: np.ndarray, seed: int) -> LBIHDRClassifier:
    """The first-level tree over the images: one prototype each, ids in image order."""
    tree = LBIHDRClassifier(n_active=1, random_state=seed)
    return tree.partial_fit(images, np.zeros(len(images), dtype=np.int64), classes=np.arange(1))


def _present(motivation: MotivationalSystem, tree, images, order, correct_action: int, watched: int):
    """Present ``images[order]`` in turn; return the actions chosen per state and the watched state's trace."""
    actions: dict[int, list[int]] = {}
    q_values, visited, probabilities, draws = [], [], [], []
    age = -1

    def record(top1: bool) -> None:
        nonlocal age
        if watched < len(motivation.ages_) and motivation.ages_[watched] != age:
            age = motivation.ages_[watched]
            q_values.append(motivation.q_values_[watched].copy())
            visited.append(top1)

    for i in order:
        state = int(motivation.observe(tree, images[i])[0])
        record(state == watched)
        p = motivation.probabilities()
        action, draw = motivation.act(return_draw=True)
        motivation.reward(1.0 if action == correct_action else -1.0, action)
        actions.setdefault(state, []).append(action)
        if state == watched:
            probabilities.append(p)
            draws.append(draw)
    motivation.end_episode()
    record(False)
    trace = RunTrace(np.array(q_values), np.array(visited), np.array(probabilities), np.array(draws),
                     np.array(actions.get(watched, [])))
    return actions, trace


def run(config: Config) -> Result:
    """Both runs, seeded from ``config.seed``."""
    rng = np.random.default_rng(config.seed)
    seeds = rng.integers(2**31, size=config.n_runs + 1)

    def motivation(n_neighbors: int, seed) -> MotivationalSystem:
        return MotivationalSystem(config.n_actions, n_neighbors, config.discount, temperature=config.temperature,
                                  random_state=int(seed))

    single = window_images([24.0], config.noise, rng)
    tree = _states(single, config.seed)
    top1, traces = [], []
    for seed in seeds[:-1]:
        actions, trace = _present(motivation(1, seed), tree, single, np.zeros(config.n_visits, dtype=np.int64),
                                  config.correct_action, 0)
        top1.append(visits_to_converge(actions[0], config.correct_action))
        traces.append(trace)

    images = window_images(np.linspace(18.0, 30.0, config.n_images), config.noise, rng)
    tree = _states(images, config.seed)
    order = np.tile(np.arange(config.n_images), config.n_repeats)
    actions, topk_trace = _present(motivation(config.n_neighbors, seeds[-1]), tree, images, order,
                                   config.correct_action, config.n_images // 2)
    topk = [visits_to_converge(actions[s], config.correct_action) for s in range(config.n_images)]
    return Result(config, np.array(top1), np.array(topk), traces[0], topk_trace)

"""The navigation agent of Fig. 2.2: covert boundary attention by reinforcement, overt heading by supervision.

Two levels of cognitive mapping (§2.3, the steps of §2.6):

*Covert behaviour.* Each of the six attention windows (80×20×3, flattened,
scaled to [0, 1]) has its own first-level :class:`~cortexdev.tree.LBIHDRClassifier`
and :class:`~cortexdev.motivation.MotivationalSystem`. Per frame and window:

1. query the tree for the ``n_neighbors`` nearest states (step 3), the
   prototype updating queue;
2. update the tree with the window and a*(t), the best action of the matched
   state (step 4: merged into a prototype closer than ``merge_threshold``,
   otherwise kept as a new state; the prototype is the pair (r(t), a*(t)) of §2.4);
3. choose an internal action (a boundary type: a1..a5 in the dissertation,
   ``n_types`` ranges here) by Boltzmann
   exploration at the matched state; the teacher rewards it +1 if it is the
   window's ground-truth type and -1 otherwise (§2.7.2, step 5);
4. the reward updates every queued state by Eq. 2.9 (step 6), the new state
   of step 2 included, so that a new state starts from the teacher's verdict
   on its own image.

A person teaches the same steps frame by frame: :meth:`covert_act` runs
steps 1-3 on one view and :meth:`covert_reward` gives the person's verdict
on one window's action (``cortexdev.teach.navigation``).

The attended boundary location e_i is the middle column of the chosen range
(§2.2). Predicting, the action is the largest-Q action of the nearest state.

*Overt behaviour.* The road vector e = (e_1..e_6), centred on each window and
divided by a range width (16 px for five types), plus the desired path (10 points, metres,
divided by ``PATH_SCALE``) form the 26-d input of the seventh tree (LBIHDR or
IHDR regressor). Per frame (steps 7-10): retrieve the heading of the nearest
state; if it is within ``heading_tolerance`` of the teacher's heading it is
kept as the prototype's action, otherwise the teacher imposes his heading;
the tree is updated with that pair (merged below ``heading_merge_threshold``,
else saved).

:meth:`partial_fit` runs a call's frames through the covert level first
(``covert_epochs`` times), then through the overt level with e from the covert behaviour *as learned*
(:meth:`attend`, the largest-Q types), not from the exploratory actions taken
while learning: in Fig. 2.12 the teacher supervises the heading on the edge
points the covert module provides, and teaching it on exploration noise
would give it inputs it never meets when driving (docs/design-notes.md,
"Navigation agent"). Covert learning never reads the
heading tree, so two agents can share a covert level (``copy.deepcopy``
after :meth:`learn_covert`, then :meth:`learn_overt` on each).

Examples
--------
>>> agent = NavigationAgent(random_state=0)                       # doctest: +SKIP
>>> agent.partial_fit(rec["view"], rec["path"], rec["boundary_type"], rec["heading"])  # doctest: +SKIP
>>> agent.predict(rec["view"], rec["path"])                       # doctest: +SKIP
"""

from __future__ import annotations

import numbers

import numpy as np
from sklearn.base import BaseEstimator

from cortexdev._checks import (
    MAX_COUNT, check_array, check_finite_scale, check_int, check_learner, check_unit_interval, is_int,
    unchanged_on_error,
)
from cortexdev.io import register
from cortexdev.motivation import MotivationalSystem, TemperatureSchedule
from cortexdev.navigation.road import (
    FRAME_SHAPE,
    PATH_POINTS,
    VIEW_ROWS,
    WINDOW_ORIGINS,
    WINDOW_SHAPE,
    attention_windows,
)
from cortexdev.tree import IHDRRegressor, LBIHDRClassifier, LBIHDRRegressor
from cortexdev.tree.tree import check_short_leaf

__all__ = ["ATTEND_NEIGHBORS", "BOUNDARY_TYPES", "COVERT_EPOCHS", "HEADING_NEIGHBORS", "HEADING_TREES", "MAX_COVERT_EPOCHS", "MERGE_REPEATS", "NavigationAgent",
           "PATH_SCALE", "WINDOW_SHORT_LEAF", "attended_locations", "road_vector"]

HEADING_TREES = {"lbihdr": LBIHDRRegressor, "ihdr": IHDRRegressor}
"""The seventh tree's kinds."""
ATTEND_NEIGHBORS = 40
"""Default nearest states whose boundary types a window reads (chosen on seed-1 recordings: docs/design-notes.md#attend_neighbors)."""
BOUNDARY_TYPES = 10
"""Default boundary types per window (the dissertation: 5; chosen with ATTEND_NEIGHBORS)."""
COVERT_EPOCHS = 5
"""Default passes of :meth:`NavigationAgent.partial_fit` through the covert level (chosen with ATTEND_NEIGHBORS)."""
HEADING_NEIGHBORS = 5
"""Default nearest heading prototypes averaged (the dissertation: 1; chosen in closed loop on validation seeds:
docs/design-notes.md#heading_neighbors)."""
MAX_COVERT_EPOCHS = 1000
"""Largest ``covert_epochs`` (more only makes a call slower)."""
MERGE_REPEATS = 1e-3
"""Default covert merge threshold: below the smallest distance of two distinct windows (1/255)."""
PATH_SCALE = 10.0
"""Metres per unit of the path part of the heading tree's input (the path spans about 35 m ahead)."""
WINDOW_SHORT_LEAF = "ancestor"
"""Default search of a window tree's young leaf (chosen in closed loop on validation seeds: docs/design-notes.md#short_leaf)."""
_VIEW_SHAPE = (VIEW_ROWS[1] - VIEW_ROWS[0], FRAME_SHAPE[1], 3)
_N_WINDOWS = len(WINDOW_ORIGINS)


def attended_locations(actions, n_types: int = BOUNDARY_TYPES) -> np.ndarray:
    """Attended boundary location (frame column) of boundary types (..., 6): the middle of each range (§2.2)."""
    x0 = np.array([x for x, _ in WINDOW_ORIGINS], dtype=np.float64)
    return x0 + WINDOW_SHAPE[1] / n_types * (np.asarray(actions, dtype=np.float64) + 0.5)


def road_vector(actions, paths, n_types: int = BOUNDARY_TYPES) -> np.ndarray:
    """Input of the heading tree (n, 6 + 20): e centred per window in range widths, then the path / PATH_SCALE.

    ``actions`` are boundary types of ``n_types`` ranges (or neighbour means of them).
    """
    centre = np.array([x + WINDOW_SHAPE[1] / 2 for x, _ in WINDOW_ORIGINS])
    e = (attended_locations(actions, n_types) - centre) / (WINDOW_SHAPE[1] / n_types)
    paths = np.asarray(paths, dtype=np.float64)
    return np.hstack([e, paths.reshape(len(paths), -1) / PATH_SCALE])


@register
class NavigationAgent(BaseEstimator):
    """Six covert LBIHDR trees with motivational systems and one overt heading tree (Fig. 2.2, §2.6).

    Parameters
    ----------
    n_types : int, default ``BOUNDARY_TYPES`` (10)
        Boundary types (internal actions) per window: the window's 80 columns
        cut into this many equal ranges. The dissertation has five (a1..a5,
        16 px each); ten 8-px ranges are learned less often right, but the
        heading read from them is better (docs/design-notes.md#n_types). The teacher's types must be
        given for this many ranges (``road.boundary_types(edge_x, n_types)``).
    n_neighbors : int, default 5
        k of each prototype updating queue: the retrieved states a reward
        updates (besides the new state of the window itself).
    merge_threshold : float, default ``MERGE_REPEATS`` (1e-3)
        epsilon of step 4 (window pixels in [0, 1]). Two distinct windows
        differ by at least 1/255, so the default merges only a window seen
        again (the next covert epoch) into its own state and keeps every other
        window as a state of its own; 0 keeps even repeats apart.
    covert_epochs : int, default ``COVERT_EPOCHS`` (5)
        Times :meth:`partial_fit` runs its frames through the covert level
        (steps 1-6) before the overt level learns. A window's state gets its
        Q-values from the rewards of the few windows whose queues it joins
        (4 updates in one pass, median); like the repeated images of
        Figs. 2.9-2.10 it needs more visits to converge
        (docs/design-notes.md#covert_epochs).
    heading_tree : {"lbihdr", "ihdr"}, default "lbihdr"
        The seventh tree.
    heading_merge_threshold : float, default 0.0
        epsilon of step 8, in units of the heading tree's input.
    heading_tolerance : float, default 0.01
        Radians (about 0.57°): a retrieved heading further than this from the
        teacher's is wrong, and the teacher imposes his (step 10).
    heading_neighbors : int, default ``HEADING_NEIGHBORS`` (5)
        The heading tree answers with the mean heading of this many nearest
        prototypes; 1 is the dissertation's retrieval of the nearest one.
        Driving, one prototype's wrong heading at a bend's entry can spin
        the car; the mean of five spun it off the road less often
        (docs/design-notes.md#heading_neighbors).
    attend_neighbors : int, default ``ATTEND_NEIGHBORS`` (40)
        The attended location of a window that the heading tree reads: the
        mean of the largest-Q boundary types of this many nearest states
        (:meth:`locate`), so that it can fall between the five ranges; 1 is
        the dissertation's middle of the nearest state's range. Averaging
        reads the covert level as a population code: many states that each
        know one range place the edge finer than any one of them.
    short_leaf : {"ancestor", "tree"}, default ``WINDOW_SHORT_LEAF`` ("ancestor")
        The window trees' search of a leaf that holds fewer states than a
        query asks for (``attend_neighbors``: a leaf young after a split):
        "ancestor" searches the states under its nearest ancestor that holds
        enough, a few hundred; "tree" every state. Each window tree takes it
        when it is built (:class:`cortexdev.tree.LBIHDRClassifier`'s
        ``short_leaf``). "ancestor" decides a taught agent's frame about a third faster;
        on 48 validation tracks the two drove alike (docs/design-notes.md#short_leaf).
    capacity : int, default 200
        Prototypes at which a leaf of any tree matures.
    n_clusters : int, default 6
        q of every tree.
    discount : float, default 0.1
        gamma of Eq. 2.9.
    temperature : TemperatureSchedule or None
        Eq. 2.11; None is ``TemperatureSchedule()``.
    random_state : int or None
        Seeds every tree and every motivational system (through one ``SeedSequence``).

    Paths and headings must be finite with every |value| <= 1e75
    (``cortexdev._checks.MAX_MAGNITUDE``); a rejected call changes nothing.

    Attributes
    ----------
    windows_ : list of 6 LBIHDRClassifier
        The first-level trees, window order of ``road.WINDOW_ORIGINS``.
    motivation_ : list of 6 MotivationalSystem
    heading_ : LBIHDRRegressor or IHDRRegressor
        The seventh tree (created by the first :meth:`learn_overt`).
    covert_rewards_ : ndarray of int64 (2,)
        Positive and negative rewards the teacher gave the covert actions.
    imposed_ : int
        Frames where the teacher imposed the heading (step 10).
    n_frames_seen_ : int
        Frames through the covert level.
    """

    _params_before_saved = {"n_types": 5, "covert_epochs": 1, "short_leaf": "tree"}
    """What an agent saved before these parameters existed was built with (read by :func:`cortexdev.io.load`)."""

    def __init__(self, n_types=BOUNDARY_TYPES, n_neighbors=5, merge_threshold=MERGE_REPEATS,
                 covert_epochs=COVERT_EPOCHS, heading_tree="lbihdr", heading_merge_threshold=0.0,
                 heading_tolerance=0.01, heading_neighbors=HEADING_NEIGHBORS, attend_neighbors=ATTEND_NEIGHBORS,
                 short_leaf=WINDOW_SHORT_LEAF, capacity=200, n_clusters=6, discount=0.1, temperature=None,
                 random_state=None):
        self.n_types = n_types
        self.n_neighbors = n_neighbors
        self.covert_epochs = covert_epochs
        self.heading_neighbors = heading_neighbors
        self.attend_neighbors = attend_neighbors
        self.short_leaf = short_leaf
        self.merge_threshold = merge_threshold
        self.heading_tree = heading_tree
        self.heading_merge_threshold = heading_merge_threshold
        self.heading_tolerance = heading_tolerance
        self.capacity = capacity
        self.n_clusters = n_clusters
        self.discount = discount
        self.temperature = temperature
        self.random_state = random_state

    # -- learning ------------------------------------------------------------------------------------------

    def partial_fit(self, views, paths, boundary_types, headings) -> "NavigationAgent":
        """Learn recorded frames in order: covert boundary types from rewards, then the heading by supervision.

        Parameters
        ----------
        views : array (n, 80, 160, 3) uint8
            Road views (``collect``'s ``view``).
        paths : array (n, 10, 2)
            Desired paths.
        boundary_types : array of int (n, 6)
            Ground-truth types 0..4: what the teacher rewards against.
        headings : array (n,)
            Teacher headings, radians.
        """
        views, paths = self._check_frames(views, paths)
        self._check_params()
        boundary_types = _check_types(boundary_types, len(views), self.n_types)
        headings = _check_headings(headings, len(views))
        windows = _window_inputs(views)
        for _ in range(self.covert_epochs):
            self._learn_covert(windows, boundary_types)
        return self.learn_overt(self.locate(views), paths, headings)

    def fit(self, views, paths, boundary_types, headings) -> "NavigationAgent":
        """Forget everything learned, then :meth:`partial_fit` (bad input raises first, forgetting nothing)."""
        views, paths = self._check_frames(views, paths)
        self._check_params()
        _check_types(boundary_types, len(views), self.n_types)
        _check_headings(headings, len(views))
        with unchanged_on_error(self):
            for name in [key for key in vars(self) if key.endswith("_")]:
                delattr(self, name)
            return self.partial_fit(views, paths, boundary_types, headings)

    def learn_covert(self, views, boundary_types) -> np.ndarray:
        """Covert behaviour (steps 1-6) on each frame; returns the internal actions taken, (n, 6) int64."""
        views, _ = self._check_frames(views)
        self._check_params()
        boundary_types = _check_types(boundary_types, len(views), self.n_types)
        return self._learn_covert(_window_inputs(views), boundary_types)

    def _learn_covert(self, windows: np.ndarray, boundary_types: np.ndarray) -> np.ndarray:
        """:meth:`learn_covert` on checked windows (``_window_inputs``) and types: one episode per window."""
        if not hasattr(self, "windows_"):
            self._build_covert()
        actions = np.empty((len(windows), _N_WINDOWS), dtype=np.int64)
        for i in range(_N_WINDOWS):
            for t in range(len(windows)):
                actions[t, i] = self._covert_step(i, windows[t, i], int(boundary_types[t, i]))
            self.motivation_[i].end_episode()
        self.n_frames_seen_ += len(windows)
        return actions

    def learn_overt(self, actions, paths, headings) -> "NavigationAgent":
        """Overt behaviour (steps 7-10): the heading tree learns from the covert ``actions`` (n, 6) and paths.

        ``actions`` are boundary types 0..n_types-1 (:meth:`attend`) or, with
        ``attend_neighbors > 1``, their neighbour means (:meth:`locate`).
        """
        self._check_params()
        actions = _check_locations(actions, self.n_types)
        paths = _check_paths(paths, len(actions))
        headings = _check_headings(headings, len(actions))
        inputs = road_vector(actions, paths, self.n_types)
        if not hasattr(self, "heading_"):
            seed = int(self._seeds(_N_WINDOWS * 2 + 1)[-1])
            self.heading_ = HEADING_TREES[self.heading_tree](
                n_clusters=self.n_clusters, capacity=self.capacity, merge_threshold=self.heading_merge_threshold,
                n_neighbors=self.heading_neighbors, n_active=1, random_state=seed)
            self.imposed_ = 0
        for x, heading in zip(inputs, headings):
            x = x[None, :]
            target = heading
            if hasattr(self.heading_, "tree_"):
                retrieved = float(self.heading_.predict(x)[0])
                if abs(retrieved - heading) <= self.heading_tolerance:
                    target = retrieved
                else:
                    self.imposed_ += 1
            else:
                self.imposed_ += 1
            self.heading_.partial_fit(x, [target])
        return self

    def reset_overt(self) -> "NavigationAgent":
        """Forget the overt level (the heading tree and its count of imposed headings), keep the covert level:
        the next :meth:`learn_overt` starts a new heading tree, as the first one did."""
        for name in ("heading_", "imposed_"):
            vars(self).pop(name, None)
        return self

    def covert_act(self, view) -> np.ndarray:
        """Steps 1-3 on one view (80, 160, 3) uint8: per window, queue, update the tree, choose a boundary type.

        Returns the six internal actions taken, (6,) int64, window order of
        ``road.WINDOW_ORIGINS``; each window's queue then holds the states its
        action was chosen at (the top-1 one first), awaiting the teacher's
        verdict by :meth:`covert_reward`. A frame the teacher judges through
        these two methods is the step of :meth:`learn_covert` with a person
        in place of the ground truth.
        """
        views, _ = self._check_frames(np.asarray(view)[None])
        self._check_params()
        windows = _window_inputs(views)[0]
        if not hasattr(self, "windows_"):
            self._build_covert()
        actions = np.array([self._covert_propose(i, windows[i]) for i in range(_N_WINDOWS)], dtype=np.int64)
        self.n_frames_seen_ += 1
        return actions

    def covert_reward(self, window: int, reward: float, action: int, end_episode: bool = False) -> None:
        """Steps 5-6 for one window: the teacher's ``reward`` for ``action``, taken at the window's queued states.

        Eq. 2.9 needs the next state's value, so the reward waits for the
        window's next queue; ``end_episode`` applies it at once with no next
        state (Q(s(t+1), a*(t+1)) = 0), as a person's verdict on one frame is.
        A positive reward counts in ``covert_rewards_[0]``, any other in ``[1]``.
        """
        self._check_fitted("motivation_")
        if not is_int(window) or not 0 <= window < _N_WINDOWS:
            raise ValueError(f"window must be an int in 0..{_N_WINDOWS - 1}, got {window!r}")
        motivation = self.motivation_[window]
        motivation.reward(reward, action)
        self.covert_rewards_[0 if reward > 0 else 1] += 1
        if end_episode:
            motivation.end_episode()

    # -- behaviour -----------------------------------------------------------------------------------------

    def attend(self, views) -> np.ndarray:
        """Covert behaviour without learning: the largest-Q boundary type of each window's nearest state, (n, 6)."""
        self._check_fitted("windows_")
        views, _ = self._check_frames(views)
        windows = _window_inputs(views)
        actions = np.empty((len(views), _N_WINDOWS), dtype=np.int64)
        for i, (tree, motivation) in enumerate(zip(self.windows_, self.motivation_)):
            ids = _window_neighbors(tree, windows[:, i], 1)
            actions[:, i] = _best_actions(motivation, ids[:, 0])
        return actions

    def locate(self, views) -> np.ndarray:
        """What the heading tree reads of each window, (n, 6) float, in boundary-type units.

        The mean largest-Q type of the ``attend_neighbors`` nearest states;
        with 1 it is :meth:`attend`.
        """
        self._check_params()
        if self.attend_neighbors == 1:
            return self.attend(views).astype(np.float64)
        self._check_fitted("windows_")
        views, _ = self._check_frames(views)
        windows = _window_inputs(views)
        located = np.empty((len(views), _N_WINDOWS))
        for i, (tree, motivation) in enumerate(zip(self.windows_, self.motivation_)):
            ids = _window_neighbors(tree, windows[:, i], min(self.attend_neighbors, tree.n_prototypes_))
            # a set: the mean of integers does not see the order (a float64 sum of integers, exact, over k: np.mean)
            located[:, i] = _best_actions(motivation, ids).sum(axis=1, dtype=np.float64) / ids.shape[1]
        return located

    def predict(self, views, paths) -> np.ndarray:
        """Heading (radians, (n,)) of each frame: attend (:meth:`locate`), then retrieve from the heading tree."""
        self._check_fitted("heading_")
        views, paths = self._check_frames(views, paths)
        return self.heading_.predict(road_vector(self.locate(views), paths, self.n_types))

    # -- internals -----------------------------------------------------------------------------------------

    def _covert_step(self, i: int, x: np.ndarray, truth: int) -> int:
        action = self._covert_propose(i, x)
        self.covert_reward(i, 1.0 if action == truth else -1.0, action)
        return action

    def _covert_propose(self, i: int, x: np.ndarray) -> int:
        tree, motivation = self.windows_[i], self.motivation_[i]
        x = x[None, :]
        if not hasattr(tree, "tree_"):  # the first window: it becomes state 0, knowing nothing
            tree.partial_fit(x, [0], classes=np.arange(self.n_types))
            queue = np.array([0])
        else:
            k = min(self.n_neighbors, tree.n_prototypes_)
            queue = tree.kneighbors(x, n_neighbors=k, return_distance=False)[0]
            known = queue[0] < len(getattr(motivation, "ages_", ()))
            best = int(motivation.predict(queue[:1])[0]) if known else 0
            before = tree.n_prototypes_
            tree.partial_fit(x, [best])
            if tree.n_prototypes_ > before:
                queue = np.append(queue, tree.n_prototypes_ - 1)
        motivation.observe_states(queue)
        return motivation.act()

    def _build_covert(self) -> None:
        seeds = self._seeds(_N_WINDOWS * 2 + 1)
        self.windows_ = [
            LBIHDRClassifier(n_clusters=self.n_clusters, capacity=self.capacity, merge_threshold=self.merge_threshold,
                             n_active=1, short_leaf=self.short_leaf, random_state=int(seed))
            for seed in seeds[:_N_WINDOWS]
        ]
        self.motivation_ = [
            MotivationalSystem(self.n_types, self.n_neighbors + 1, self.discount, temperature=self.temperature,
                               random_state=int(seed))
            for seed in seeds[_N_WINDOWS:2 * _N_WINDOWS]
        ]
        self.covert_rewards_ = np.zeros(2, dtype=np.int64)
        self.n_frames_seen_ = 0

    def _seeds(self, n: int) -> np.ndarray:
        return np.random.SeedSequence(self.random_state).generate_state(n)

    def _check_params(self) -> None:
        if not is_int(self.n_types) or self.n_types < 2:
            raise ValueError(f"n_types must be an int >= 2, got {self.n_types!r}")
        if hasattr(self, "motivation_") and self.motivation_[0].n_actions != self.n_types:
            raise ValueError(f"n_types={self.n_types!r}, but the covert level was built with "
                             f"{self.motivation_[0].n_actions} boundary types")
        for name in ("n_neighbors", "covert_epochs", "heading_neighbors", "attend_neighbors", "capacity", "n_clusters"):
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if self.covert_epochs > MAX_COVERT_EPOCHS:
            raise ValueError(f"covert_epochs must be at most {MAX_COVERT_EPOCHS} (each is a pass of every frame "
                             f"through the six window trees), got {self.covert_epochs!r}")
        for name in ("merge_threshold", "heading_merge_threshold", "heading_tolerance"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        check_short_leaf(self.short_leaf)
        built = getattr(self, "windows_", None)
        if type(built) is list and built and isinstance(built[0], LBIHDRClassifier) and built[0].short_leaf != self.short_leaf:
            raise ValueError(f"short_leaf={self.short_leaf!r}, but the window trees were built with "
                             f"{built[0].short_leaf!r}")
        if self.heading_tree not in HEADING_TREES:
            raise ValueError(f"heading_tree must be one of {sorted(HEADING_TREES)}, got {self.heading_tree!r}")
        if hasattr(self, "heading_") and type(self.heading_) is not HEADING_TREES[self.heading_tree]:
            raise ValueError(f"heading_tree={self.heading_tree!r}, but the heading tree was built as "
                             f"{type(self.heading_).__name__}")
        if self.temperature is not None and not isinstance(self.temperature, TemperatureSchedule):
            raise TypeError(f"temperature must be a TemperatureSchedule or None, got {type(self.temperature).__name__}")
        check_unit_interval("discount", self.discount)
        if self.random_state is not None and not is_int(self.random_state):
            raise TypeError(f"random_state must be an int or None, got {type(self.random_state).__name__}")

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the trees and systems fit them (:func:`cortexdev.io.load`).

        Checks the parameters and, once the covert level is built: ``windows_``
        a list of 6 LBIHDRClassifiers, each unfitted or fitted on
        4800-pixel windows with classes 0 .. n_types - 1; ``motivation_`` a
        list of 6 MotivationalSystems of n_types actions, each with a state
        per prototype of its tree; ``covert_rewards_`` int64 (2,) >= 0 and
        ``n_frames_seen_`` an int >= 0; once the overt level is: ``heading_``
        the kind ``heading_tree`` names, unfitted or fitted on the
        26-dimensional road vector with one output, and ``imposed_`` an int
        >= 0. Each tree and system checked its own state when it was loaded.
        """
        self._check_params()
        state = vars(self)
        covert = ("windows_", "motivation_", "covert_rewards_", "n_frames_seen_")
        present = [name for name in covert if name in state]
        if present and len(present) < len(covert) or not present and any(n in state for n in ("heading_", "imposed_")):
            raise ValueError(f"the agent holds {', '.join(present)}: the covert level needs all of {', '.join(covert)}")
        if present:
            pixels = WINDOW_SHAPE[0] * WINDOW_SHAPE[1] * 3
            for name, cls in (("windows_", LBIHDRClassifier), ("motivation_", MotivationalSystem)):
                parts = state[name]
                if type(parts) is not list or len(parts) != _N_WINDOWS:
                    raise ValueError(f"{name} must be a list of {_N_WINDOWS}, got {parts!r:.80}")
                for i, part in enumerate(parts):
                    check_learner(f"{name}[{i}]", part, cls)
            for i, (tree, motivation) in enumerate(zip(self.windows_, self.motivation_)):
                if motivation.n_actions != self.n_types:
                    raise ValueError(f"motivation_[{i}] has {motivation.n_actions} actions, expected n_types={self.n_types}")
                if tree.short_leaf != self.short_leaf:
                    raise ValueError(f"windows_[{i}] searches a short leaf by {tree.short_leaf!r}, expected "
                                     f"short_leaf={self.short_leaf!r}")
                if not hasattr(tree, "tree_"):
                    continue
                if tree.n_features_in_ != pixels or not np.array_equal(tree.classes_, np.arange(self.n_types)):
                    raise ValueError(f"windows_[{i}] must be fitted on {pixels}-pixel windows with classes "
                                     f"0..{self.n_types - 1}, got {tree.n_features_in_} pixels and {tree.classes_!r:.80}")
                if len(getattr(motivation, "ages_", ())) != tree.n_prototypes_:
                    raise ValueError(f"motivation_[{i}] must hold a state per prototype of windows_[{i}] "
                                     f"({tree.n_prototypes_}), got {len(getattr(motivation, 'ages_', ()))}")
            check_array("covert_rewards_", self.covert_rewards_, np.int64, (2,), low=0, high=MAX_COUNT)
            check_int("n_frames_seen_", self.n_frames_seen_)
        if ("heading_" in state) != ("imposed_" in state):
            raise ValueError("the overt level needs both heading_ and imposed_")
        if "heading_" in state:
            check_learner("heading_", self.heading_, HEADING_TREES[self.heading_tree])
            check_int("imposed_", self.imposed_)
            heading = self.heading_
            if hasattr(heading, "tree_") and (heading.n_features_in_ != _N_WINDOWS + 2 * PATH_POINTS or heading.n_outputs_ != 1):
                raise ValueError(f"heading_ must be fitted on {_N_WINDOWS + 2 * PATH_POINTS} inputs with one output, "
                                 f"got {heading.n_features_in_} inputs and {heading.n_outputs_} outputs")

    def _check_fitted(self, attribute: str) -> None:
        if not hasattr(self, attribute):
            raise ValueError("the agent has learned nothing yet; call partial_fit() first")

    @staticmethod
    def _check_frames(views, paths=None):
        views = np.asarray(views)
        if views.ndim != 4 or views.shape[1:] != _VIEW_SHAPE or not len(views):
            raise ValueError(f"views must be a non-empty (n, 80, 160, 3) array of road views, got shape {views.shape}")
        if views.dtype != np.uint8:
            raise ValueError(f"views must be uint8 pixels as RoadEnv gives them, got dtype {views.dtype}")
        return views, None if paths is None else _check_paths(paths, len(views))


def _window_inputs(views: np.ndarray) -> np.ndarray:
    """The six windows of each view flattened and scaled to [0, 1], (n, 6, 4800)."""
    windows = attention_windows(views)
    return windows.reshape(len(views), _N_WINDOWS, -1).astype(np.float64) / 255.0


def _best_actions(motivation: MotivationalSystem, ids: np.ndarray) -> np.ndarray:
    """``motivation.predict(ids)`` for state ids a window tree returned (int64, >= 0), without its input checks."""
    q = getattr(motivation, "q_values_", None)
    if q is None or ids.max() >= len(q):  # the checks' ValueError: no state, or one the system never observed
        return motivation.predict(ids.ravel()).reshape(ids.shape)
    return np.argmax(q[ids], axis=-1)


def _window_neighbors(tree: LBIHDRClassifier, windows: np.ndarray, k: int) -> np.ndarray:
    """``tree.neighbor_ids(windows, k)`` of a fitted window tree, 1 <= k <= its states, without the input checks.

    The windows are bytes / 255 of a checked view, of the width the tree
    was fitted on (``_check_state``), so finite and in [0, 1].
    """
    if "tree_" not in vars(tree):
        return tree.neighbor_ids(windows, k)  # NotFittedError
    return tree.tree_.neighbor_ids(windows, k, tree.n_active, tree.short_leaf)


def _check_paths(paths, n: int) -> np.ndarray:
    paths = np.asarray(paths, dtype=np.float64)
    if paths.shape != (n, PATH_POINTS, 2):
        raise ValueError(f"paths must have shape ({n}, {PATH_POINTS}, 2), one per frame, got {paths.shape}")
    if not np.isfinite(paths).all():
        raise ValueError("paths contain NaN or infinite values")
    return check_finite_scale("paths", paths)


def _check_types(types, n: int | None, n_types: int) -> np.ndarray:
    types = np.asarray(types)
    expected = (len(types) if n is None else n, _N_WINDOWS)
    if types.shape != expected or not len(types):
        raise ValueError(f"boundary types must have shape {expected}, one per frame and window, got {types.shape}")
    if types.dtype.kind not in "iu":
        raise ValueError(f"boundary types must be integers 0..{n_types - 1}, got dtype {types.dtype}")
    if types.min() < 0 or types.max() >= n_types:
        raise ValueError(f"boundary types must be in 0..{n_types - 1}, got values {types.min()}..{types.max()}")
    return types.astype(np.int64)


def _check_locations(actions, n_types: int) -> np.ndarray:
    """Boundary types (int) or neighbour means of them (float), (n, 6), within 0..n_types-1."""
    actions = np.asarray(actions)
    if actions.ndim != 2 or actions.shape[1] != _N_WINDOWS or not len(actions):
        raise ValueError(f"boundary types must have shape (n, {_N_WINDOWS}), one per frame and window, got {actions.shape}")
    if actions.dtype.kind not in "iuf":
        raise ValueError(f"boundary types must be numbers in 0..{n_types - 1}, got dtype {actions.dtype}")
    actions = actions.astype(np.float64)
    if not np.isfinite(actions).all() or actions.min() < 0 or actions.max() > n_types - 1:
        raise ValueError(f"boundary types must be in 0..{n_types - 1}, got values {actions.min()}..{actions.max()}")
    return actions


def _check_headings(headings, n: int) -> np.ndarray:
    headings = np.asarray(headings, dtype=np.float64)
    if headings.shape != (n,):
        raise ValueError(f"headings must have shape ({n},), one per frame, got {headings.shape}")
    if not np.isfinite(headings).all():
        raise ValueError("headings contain NaN or infinite values")
    return check_finite_scale("headings", headings)

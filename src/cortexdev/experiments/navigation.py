"""Chapter 2 on CarRacing: Table 2.1 (heading error of IHDR and LBIHDR), peers, Figs. 2.9-2.11, closed loop.

Data: the teacher driver with exploration noise on ``n_tracks`` seeded tracks
(:func:`cortexdev.navigation.collect.collect`). One
:class:`~cortexdev.navigation.agent.NavigationAgent` covert level is trained
per protocol, tracks in order, each track one episode; the IHDR and the
LBIHDR heading trees are then taught on the same covert outputs, so the two
rows of Table 2.1 differ only by the seventh tree. Protocols:

- *resubstitution*: train on every frame, test on every frame;
- *1 in 6*: frames 6j + 5 of each track held out (the dissertation's protocol;
  at 50 fps a held-out frame lies 20 ms from a trained one: nearly interpolation);
- *held-out tracks*: the last ``n_test_tracks`` tracks held out whole.

Beside them, on the same frames: ridge regression and an ALVINN-style CNN
(:mod:`cortexdev.navigation.baselines`) on the view and the path, and ridge
regression on the heading tree's own input (each covert level's road vector
and the path). Error is
the RMS (Eq. 2.14) of the heading in degrees; test time is per frame, one
frame at a time, the whole agent (six window queries + the heading tree).

Closed loop (``n_drive_tracks`` > 0): the agent trained on all recorded tracks
drives tracks it never saw, steering ``-gain * heading`` from its heading and
the teacher's speed control; the teacher (no noise) drives the same tracks.

Teaching in the closed loop (``teach_rounds`` > 0, :func:`teach`): DAgger
(Ross, Gordon & Bagnell, AISTATS 2011) before the drives. In round i the
agent drives ``teach_tracks`` new training tracks, the teacher's heading
steering a step with probability beta_i = ``teach_beta`` ** i and the
agent's otherwise; every state reached is labelled with the teacher's
heading and boundary types, the agent learns the round's frames
incrementally (``partial_fit``), and the peers are fitted on the aggregate,
recording and every round's frames. The learning curve is the agent's mean
reward on the unseen tracks before teaching and after each round.

Over seeds (:func:`run_seeds`): the whole job once per seed, each recording,
training, teaching and driving its own tracks; the unseen tracks of every
seed pooled per driver (mean ± std, the worst track, each track).

Per-frame timing is :func:`cortexdev.experiments.protocol.seconds_per_sample`;
figures, report.md and the command-line summaries are
:mod:`cortexdev.experiments.navigation_report`'s.
"""

from __future__ import annotations

import copy
import functools
import itertools
import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from cortexdev import io
from cortexdev.experiments.protocol import seconds_per_sample
from cortexdev.experiments.summary import Progress, no_progress
from cortexdev.experiments.sweep import run_tasks
from cortexdev.navigation import convergence
from cortexdev.navigation.agent import ATTEND_NEIGHBORS, BOUNDARY_TYPES, COVERT_EPOCHS, HEADING_NEIGHBORS, WINDOW_SHORT_LEAF, NavigationAgent
from cortexdev.navigation.road import boundary_types

__all__ = ["Config", "DISSERTATION", "PROTOCOLS", "LITERAL", "Result", "closed_loop", "drive_track", "run", "run_seeds",
           "closed_loop_drivers", "table_seed", "teach", "teaching_tracks", "train_agents", "unseen_tracks"]

DISSERTATION = {
    "table_2_1": {
        "IHDR": {"resubstitution_deg": 0.252, "disjoint_deg": 1.165, "test_ms": 22.4},
        "LBIHDR": {"resubstitution_deg": 0.0, "disjoint_deg": 0.683, "test_ms": 12.8},
    },
    "disjoint_protocol": "1 frame in 6 held out, 4000 road images at 4 Hz on the Crosser vehicle",
    "convergence_visits": {"top1": 17, "top5": 5},
}
PROTOCOLS = ("resubstitution", "one_in_six", "held_out_tracks")
HEADING_TREES = {"LBIHDR": "lbihdr", "IHDR": "ihdr"}
LITERAL = {"n_types": 5, "covert_epochs": 1, "attend_neighbors": 1, "heading_neighbors": 1, "heading_merge_threshold": 0.0}
"""The dissertation's agent's settings (the literal rows)."""
LITERAL_SUFFIX = ", literal"


@dataclass
class Config:
    """Settings of the navigation experiment; the defaults run in about three minutes on one core."""

    n_tracks: int = 6
    """Recorded tracks (the teacher with exploration noise), each from its own seed."""
    n_steps: int = 300
    """Steps recorded per track after the zoom animation (6 s at 50 fps)."""
    n_test_tracks: int = 2
    """The last tracks, held out whole in the held-out-tracks protocol."""
    holdout_every: int = 6
    """1 frame in this many is held out in the dissertation's protocol."""
    noise_std: float = 0.3
    """The teacher's steering noise while recording."""
    seed: int = 0
    """Seeds the tracks, the noise, the agents and the CNN."""
    recordings: str | None = None
    """A folder of ``track_NNN.npz`` from ``navigation collect`` to use instead of recording (first n_tracks)."""
    n_types: int = BOUNDARY_TYPES
    """Boundary types of the agent's windows (the dissertation: 5); the teacher's come from the recorded edges."""
    n_neighbors: int = 5
    """k of the agent's prototype updating queues."""
    covert_epochs: int = COVERT_EPOCHS
    """Passes of the covert level over the training tracks (1: each frame once)."""
    heading_tolerance: float = 0.01
    """Radians: the teacher imposes the heading when the retrieved one is further off (step 10)."""
    heading_neighbors: int = HEADING_NEIGHBORS
    """Nearest prototypes the heading tree averages (1: the dissertation's nearest one)."""
    attend_neighbors: int = ATTEND_NEIGHBORS
    """Nearest states whose boundary types the heading tree reads, averaged (1: the nearest state's)."""
    short_leaf: str = WINDOW_SHORT_LEAF
    """The window trees' search of a leaf too young for attend_neighbors states (ancestor or tree)."""
    heading_merge_threshold: float = 0.0
    """epsilon of step 8: a heading-tree input closer than this to a prototype is merged into it."""
    literal: bool = True
    """Also fill Table 2.1 with, and drive, the dissertation's agent on the same frames: five boundary types,
    one covert epoch, the nearest state's type, the nearest prototype's heading, every frame a prototype."""
    ridge_alpha: float = 10.0
    """Penalty of the linear baseline."""
    cnn: bool = True
    """Train the CNN baseline (needs torch; skipped with a note without it)."""
    cnn_epochs: int = 15
    """Epochs of the CNN baseline."""
    n_timed: int = 100
    """Test frames timed one at a time per model."""
    n_drive_tracks: int = 0
    """Unseen tracks driven in closed loop (0: none)."""
    drive_steps: int = 1000
    """Step limit of a closed-loop drive."""
    teach_rounds: int = 0
    """DAgger rounds of teaching in the closed loop before the drives (0: the agent learns the recording alone)."""
    teach_tracks: int = 2
    """Training tracks the agent drives in each teaching round, new ones each round (:func:`teaching_tracks`)."""
    teach_steps: int = 1000
    """Step limit of a teaching drive."""
    teach_beta: float = 0.5
    """In teaching round i = 1, 2, ... the teacher's heading steers a step with probability ``teach_beta ** i``,
    the agent's otherwise (the recording is round 0, the teacher alone); 0: the agent always steers."""
    teach_take_over: float = 1.5
    """In a teaching drive the teacher also steers every step where the car is more than this many road
    half-widths (CarRacing's ``TRACK_WIDTH``) from the centreline, or points more than 90 degrees from its
    heading: off the road the agent cannot find the road again (a seed-10 round was lost there: 854 agent
    steps, 31 % of the tiles). Whether those steps stay in the round's frames is :attr:`teach_off_road`;
    ``inf``: the agent steers wherever the draw says (as before 18 December 2026)."""
    teach_off_road: str = "drop"
    """What becomes of a teaching drive's off-road steps (those :attr:`teach_take_over` calls off the road,
    whoever steered them): ``"drop"``, left out of the round's frames, so no learner (the agent, ridge, the
    CNN) is taught them; ``"keep"``, labelled and learned like the others (as before 18 December 2026). Off
    the road the view holds little road and the teacher's heading can pass 90 degrees and wrap round 180
    (a seed-10 round: 95 labels beyond 90 degrees, up to 177.7; the recording none), labels that every
    learner fitted at the cost of the rest (docs/benchmarks.md)."""
    teach_heading: str = "aggregate"
    """How the heading tree learns a teaching round: ``"incremental"``, the round's frames after the others
    (``partial_fit``); ``"aggregate"``, a new heading tree on every frame so far (recording and rounds), read
    through the covert level as the round left it, as the peers are refitted on the aggregate. The default was
    chosen on seed 5 (docs/benchmarks.md): incrementally, the covert level's learning moves the road vectors
    under the heading tree's older prototypes, and three rounds took the agent from 844 to 678."""
    steer_gain: float = 2.0
    """Steering per radian of heading, the teacher's and the agent's."""
    target_speed: float = 50.0
    """The recording teacher's speed (m/s; see ``navigation.collect.Config``), and the closed loop's with
    ``speed_control="constant"``."""
    speed_control: str = "cornering"
    """The speed control of every closed-loop and teaching drive, the same for every driver (only the heading
    differs): ``"cornering"``, ``navigation.collect.CORNERING`` (up to 100, slowed for the path's bends ahead,
    gas and brake only with the wheels nearly straight); ``"constant"``, the recording's (``target_speed``).
    Chosen on training tracks of another seed (docs/benchmarks.md): at the constant 50 the teacher finishes few
    laps within 1 000 steps, so its reward stays under 900."""
    table: bool = True
    """Compute Table 2.1 and the peers (False: only train on all tracks and drive)."""


@dataclass
class Result:
    """What :func:`run` returns."""

    config: Config
    metrics: dict
    """The content of metrics.json."""
    agent: NavigationAgent | None
    """The LBIHDR agent trained on every recorded frame."""
    held_out: dict = field(default_factory=dict)
    """Held-out-track headings: ``truth`` and each model's prediction (radians), for the trace plot."""
    convergence: convergence.Result | None = None
    """The Q-learning convergence runs of Figs. 2.9-2.11, with the table."""


def _load(config: Config, stage: Callable[[str], None]) -> list[dict]:
    from cortexdev.navigation.collect import Config as CollectConfig
    from cortexdev.navigation.collect import collect, load_recording

    if config.recordings is not None:
        files = sorted(Path(config.recordings).glob("track_*.npz"))[:config.n_tracks]
        if len(files) < config.n_tracks:
            raise ValueError(f"{config.recordings} holds {len(files)} tracks, but n_tracks={config.n_tracks}")
        return [load_recording(f) for f in files]
    with tempfile.TemporaryDirectory() as folder:
        stage(f"recording {config.n_tracks} tracks x {config.n_steps} steps")
        collect(CollectConfig(n_tracks=config.n_tracks, n_steps=config.n_steps, seed=config.seed,
                              noise_std=config.noise_std, steer_gain=config.steer_gain,
                              target_speed=config.target_speed), Path(folder))
        return [load_recording(Path(folder) / f"track_{i:03d}.npz") for i in range(config.n_tracks)]


def _select(tracks: list[dict], masks: list[np.ndarray]) -> list[dict]:
    keys = ("view", "path", "boundary_type", "heading", "edge_x")
    return [{key: track[key][mask] for key in keys} for track, mask in zip(tracks, masks) if mask.any()]


def _split(tracks: list[dict], protocol: str, config: Config) -> tuple[list[dict], list[dict]]:
    every = [np.ones(len(t["heading"]), dtype=bool) for t in tracks]
    if protocol == "resubstitution":
        return _select(tracks, every), _select(tracks, every)
    if protocol == "one_in_six":
        held = [np.arange(len(m)) % config.holdout_every == config.holdout_every - 1 for m in every]
        return _select(tracks, [~h for h in held]), _select(tracks, held)
    n_train = len(tracks) - config.n_test_tracks
    return _select(tracks[:n_train], every[:n_train]), _select(tracks[n_train:], every[n_train:])


def _stack(tracks: list[dict], key: str) -> np.ndarray:
    return np.concatenate([t[key] for t in tracks])


def _rms_deg(predicted, truth) -> float:
    return float(np.degrees(np.sqrt(np.mean((np.asarray(predicted) - np.asarray(truth)) ** 2))))


def _agent_params(config: Config) -> dict:
    return {"n_types": config.n_types, "n_neighbors": config.n_neighbors, "covert_epochs": config.covert_epochs,
            "heading_tolerance": config.heading_tolerance, "heading_neighbors": config.heading_neighbors,
            "attend_neighbors": config.attend_neighbors, "heading_merge_threshold": config.heading_merge_threshold,
            "short_leaf": config.short_leaf, "random_state": config.seed}


def _train(train: list[dict], params: dict, suffix: str = "") -> dict[str, NavigationAgent]:
    covert = NavigationAgent(**params)
    types = [boundary_types(track["edge_x"], covert.n_types) for track in train]
    for _ in range(covert.covert_epochs):
        for track, truth in zip(train, types):
            covert.learn_covert(track["view"], truth)
    attended = [covert.locate(track["view"]) for track in train]
    agents = {}
    for name, kind in HEADING_TREES.items():
        agent = copy.deepcopy(covert).set_params(heading_tree=kind)
        for track, actions in zip(train, attended):
            agent.learn_overt(actions, track["path"], track["heading"])
        agents[name + suffix] = agent
    return agents


def train_agents(train: list[dict], config: Config) -> dict[str, NavigationAgent]:
    """One covert level trained track by track, then an LBIHDR and an IHDR heading tree on its outputs.

    With ``config.literal`` (and defaults other than the dissertation's), the
    dissertation's agent is trained the same way beside them, under the names
    ``"LBIHDR, literal"`` and ``"IHDR, literal"``.
    """
    params = _agent_params(config)
    agents = _train(train, params)
    if config.literal and any(params[key] != value for key, value in LITERAL.items()):
        agents.update(_train(train, {**params, **LITERAL}, LITERAL_SUFFIX))
    return agents


def _protocol(tracks, protocol: str, config: Config, stage: Callable[[str], None]) -> tuple[dict, dict, dict[str, NavigationAgent]]:
    train, test = _split(tracks, protocol, config)
    views, paths, headings = (_stack(test, key) for key in ("view", "path", "heading"))
    edges = _stack(test, "edge_x")
    stage(f"{protocol}: agent on {sum(len(t['heading']) for t in train)} frames")
    start = time.perf_counter()
    agents = train_agents(train, config)
    train_seconds = time.perf_counter() - start
    attended = agents["LBIHDR"].attend(views)
    types = boundary_types(edges, agents["LBIHDR"].n_types)
    rows, predictions = {}, {}
    for name, agent in agents.items():
        predictions[name] = agent.predict(views, paths)
        rows[name] = {
            "rms_deg": _rms_deg(predictions[name], headings),
            "test_ms_per_frame": 1e3 * seconds_per_sample(agent.predict, views, paths, n=config.n_timed),
            "heading_prototypes": int(agent.heading_.n_prototypes_),
            "heading_depth": int(agent.heading_.depth_),
            "imposed_fraction": agent.imposed_ / max(len(_stack(train, "heading")), 1),
        }
    rows["LBIHDR"]["covert_train_seconds"] = train_seconds
    train_views, train_paths, train_headings = (_stack(train, key) for key in ("view", "path", "heading"))
    peers, skipped = _peers(config)
    rows.update(skipped)
    peers.update(_road_vector_peers(agents, config))
    for name, peer in peers.items():
        stage(f"{protocol}: {name}")
        start = time.perf_counter()
        peer.fit(train_views, train_paths, train_headings)
        fit_seconds = time.perf_counter() - start
        predictions[name] = peer.predict(views, paths)
        rows[name] = {
            "rms_deg": _rms_deg(predictions[name], headings),
            "test_ms_per_frame": 1e3 * seconds_per_sample(peer.predict, views, paths, n=config.n_timed),
            "train_seconds": fit_seconds,
        }
    covert = {
        "accuracy": float(np.mean(attended == types)),
        "majority_rate": float(max(np.mean(types == k) for k in range(agents["LBIHDR"].n_types))),
        "n_types": int(agents["LBIHDR"].n_types),
        "per_window": np.mean(attended == types, axis=0).tolist(),
    }
    summary = {"methods": rows, "covert": covert, "test_frames": int(len(headings)),
               "train_frames": int(len(train_headings)), "heading_std_deg": float(np.degrees(headings.std()))}
    return summary, {"truth": headings, **predictions}, agents


def closed_loop(agent, track_seeds, config: Config) -> dict:
    """Drive each track with a learned heading (or the teacher's if ``agent`` is None); reward and tiles.

    ``agent`` is anything with ``predict(views, paths)`` giving headings in
    radians: the :class:`NavigationAgent` or a fitted baseline. Steering and
    speed control are the teacher's, so only the heading differs.
    """
    from cortexdev.navigation.env import RoadEnv

    heading = None if agent is None else functools.partial(_predicted_heading, agent)
    env = RoadEnv(max_episode_steps=config.drive_steps)
    try:
        return _drive_summary([_drive(env, seed, heading, config) for seed in track_seeds])
    finally:
        env.close()


def _predicted_heading(model, observation: dict, truth: dict) -> float:
    """``model``'s heading (radians) for one observation of :class:`~cortexdev.navigation.env.RoadEnv`."""
    return float(model.predict(observation["view"][None], observation["path"][None])[0])


SPEED_CONTROLS = ("cornering", "constant")


def drive_teacher(config: Config):
    """The noiseless :class:`~cortexdev.navigation.collect.TeacherDriver` whose steering and speed control every
    closed-loop and teaching drive of ``config`` uses (``config.speed_control``)."""
    from cortexdev.navigation.collect import CORNERING, TeacherDriver

    if config.speed_control == "cornering":
        return TeacherDriver(config.steer_gain, **CORNERING)
    if config.speed_control == "constant":
        return TeacherDriver(config.steer_gain, config.target_speed)
    raise ValueError(f"speed_control must be one of {SPEED_CONTROLS}, got {config.speed_control!r}")


def _drive(env, track_seed: int, heading: Callable[[dict, dict], float] | None, config: Config,
           frames: dict[str, list] | None = None) -> dict:
    """One drive of ``track_seed``: the teacher's steering and speed control (:func:`drive_teacher`) on ``heading(observation, truth)``
    (None: the teacher's own heading); its reward, steps and visited tiles.

    With ``frames`` (lists under ``view``, ``path``, ``edge_x``, ``heading``), each state reached is appended
    to it with the teacher's heading: the labels of a teaching round.
    """
    teacher = drive_teacher(config)
    observation, info = env.reset(seed=int(track_seed))
    total, steps, done = 0.0, 0, False
    while not done:
        truth = dict(info["truth"])
        if frames is not None:
            for key, value in (("view", observation["view"]), ("path", observation["path"]),
                               ("edge_x", truth["edge_x"]), ("heading", truth["heading"])):
                frames[key].append(value)
        if heading is not None:
            truth["heading"] = heading(observation, truth)
        action, _ = teacher.act(truth, observation["path"])
        observation, reward, terminated, truncated, info = env.step(action)
        total, steps, done = total + reward, steps + 1, terminated or truncated
    tiles = len(env.car_racing.track)
    return {"track_seed": int(track_seed), "reward": float(total), "steps": steps,
            "tiles_fraction": float(info["truth"]["tiles_visited"]) / tiles}


def _teaching_children(config: Config) -> list[list[np.random.SeedSequence]]:
    """Each teaching round's ``SeedSequence`` children of ``config.seed``: after the recorded and the unseen tracks'."""
    first = config.n_tracks + config.n_drive_tracks
    children = np.random.SeedSequence(config.seed).spawn(first + config.teach_rounds * config.teach_tracks)[first:]
    return [children[i:i + config.teach_tracks] for i in range(0, len(children), config.teach_tracks)]


def teaching_tracks(config: Config) -> list[list[int]]:
    """The seeds of each teaching round's tracks: children of ``config.seed`` after the recorded and the unseen
    tracks' (:func:`unseen_tracks`), so never a track the agent is tested on."""
    return [[int(child.generate_state(1)[0]) for child in children] for children in _teaching_children(config)]


def _teaching_heading(agent, teacher_steers, take_over: float, off_road: list, observation: dict,
                      truth: dict) -> float:
    """A teaching step's heading: the teacher's where the next of ``teacher_steers`` (an iterator of bools) is
    True or the car is off the road (:attr:`Config.teach_take_over`), the agent's otherwise. Each step appends
    to ``off_road`` whether the car was off the road."""
    from gymnasium.envs.box2d.car_racing import TRACK_WIDTH

    drawn = next(teacher_steers)
    off = abs(float(truth["lateral_offset"])) > take_over * TRACK_WIDTH or abs(float(truth["heading"])) > np.pi / 2
    off_road.append(off)
    if drawn or off:
        return float(truth["heading"])
    return _predicted_heading(agent, observation, truth)


def _runs(keep: np.ndarray) -> list[tuple[int, int]]:
    """The ``(start, stop)`` of each run of True in the 1-D bool array ``keep``, in order."""
    edges = np.diff(np.concatenate([[False], keep, [False]]).astype(np.int8))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _relearn_heading(agent: NavigationAgent, tracks: list[dict]) -> None:
    """Replace ``agent``'s heading tree by a new one taught ``tracks`` in order (steps 7-10), each frame's road
    vector read through the covert level as it is now."""
    agent.reset_overt()
    for track in tracks:
        agent.learn_overt(agent.locate(track["view"]), track["path"], track["heading"])


def teach(agents: dict[str, NavigationAgent], tracks: list[dict], config: Config,
          evaluate: Callable[[NavigationAgent], dict],
          stage: Callable[[str], None] = lambda description: None) -> tuple[list[dict], dict]:
    """DAgger (Ross, Gordon & Bagnell 2011): ``config.teach_rounds`` rounds of driving, labelling and learning.

    Round i = 1..N: the LBIHDR agent drives the round's tracks (:func:`teaching_tracks`,
    ``config.teach_steps`` steps at most); at each step the teacher's heading steers
    with probability beta_i = ``config.teach_beta ** i`` (draws from a generator
    seeded by the track's ``SeedSequence`` child), the agent's otherwise, and the
    teacher's wherever the car is off the road (``config.teach_take_over``). Every
    state reached is labelled with the teacher's heading and the boundary types of
    its edges; with ``config.teach_off_road="drop"`` the off-road states are left
    out, and each run of on-road states is a track of the round. After the round,
    every agent of ``agents`` that drives (the LBIHDR agent and, where trained,
    the literal one) learns the round's frames in place:
    the covert level from the boundary types' rewards (``covert_epochs`` passes),
    the heading tree as ``config.teach_heading`` says, the teacher imposing his
    heading where the retrieved one is off by more than ``heading_tolerance``:
    ``"incremental"``, one :meth:`~NavigationAgent.partial_fit` per track;
    ``"aggregate"``, a new heading tree taught the recorded ``tracks`` and every
    round's frames, on the road vectors of the covert level as it now is (the
    incremental tree keeps the road vectors its prototypes were learned on,
    which the covert level's later learning moves).

    ``evaluate(agent)`` is a :func:`closed_loop` summary of the agent on the unseen
    tracks; it is called before the first round and after each one.

    Returns the teaching frames (one dict a track driven, or a run of its on-road
    states, with the recorded tracks' keys ``view``, ``path``, ``edge_x``,
    ``heading``) and ``{"rounds": [...], "curve": [...]}``: per round its beta, its
    frames, the frames of its heading learning where the teacher imposed the
    heading on the LBIHDR agent (the round's, or with ``"aggregate"`` every frame
    so far), and its drives (with the steps the agent steered, those taken over,
    those off the road and those dropped); per point of the curve the teaching
    frames learned so far and the evaluation's summary.
    """
    from cortexdev.navigation.env import RoadEnv

    agent = agents["LBIHDR"]
    learners = [agents[name] for name in ("LBIHDR", "LBIHDR" + LITERAL_SUFFIX) if name in agents]
    stage("teaching: the agent on the unseen tracks before teaching")
    curve = [{"round": 0, "teaching_frames": 0, **evaluate(agent)}]
    frames, rounds = [], []
    env = RoadEnv(max_episode_steps=config.teach_steps)
    try:
        for i, children in enumerate(_teaching_children(config), start=1):
            beta = config.teach_beta ** i
            stage(f"teaching round {i}/{config.teach_rounds}: beta {beta:.3g}, {len(children)} training tracks")
            drives, driven = [], []
            for child in children:
                teacher_steers = np.random.default_rng(child).random(config.teach_steps) < beta
                off_road: list[bool] = []
                heading = functools.partial(_teaching_heading, agent, iter(teacher_steers), config.teach_take_over,
                                            off_road)
                track = {key: [] for key in ("view", "path", "edge_x", "heading")}
                drive = _drive(env, int(child.generate_state(1)[0]), heading, config, track)
                off, drawn = np.array(off_road, dtype=bool), teacher_steers[:len(off_road)]
                keep = ~off if config.teach_off_road == "drop" else np.ones(len(off), dtype=bool)
                drives.append({**drive, "agent_steps": int(np.count_nonzero(~(off | drawn))),
                               "taken_over": int(np.count_nonzero(off & ~drawn)), "off_road": int(off.sum()),
                               "dropped": int(np.count_nonzero(~keep))})
                arrays = {key: np.asarray(value, dtype=np.uint8 if key == "view" else np.float32)
                          for key, value in track.items()}
                driven += [{key: value[start:stop] for key, value in arrays.items()} for start, stop in _runs(keep)]
            frames += driven
            incremental = config.teach_heading == "incremental"
            imposed = agent.imposed_ if incremental else 0
            for learner in learners:
                if incremental:
                    for track in driven:
                        learner.partial_fit(track["view"], track["path"],
                                            boundary_types(track["edge_x"], learner.n_types), track["heading"])
                    continue
                for _ in range(learner.covert_epochs):
                    for track in driven:
                        learner.learn_covert(track["view"], boundary_types(track["edge_x"], learner.n_types))
                _relearn_heading(learner, tracks + frames)
            n_frames = sum(len(track["heading"]) for track in driven)
            heading_frames = n_frames if incremental else sum(len(track["heading"]) for track in tracks + frames)
            rounds.append({"round": i, "beta": beta, "frames": n_frames, "heading_frames": heading_frames,
                           "imposed": int(agent.imposed_ - imposed), "drives": drives})
            stage(f"teaching round {i}/{config.teach_rounds}: the agent on the unseen tracks")
            curve.append({"round": i, "teaching_frames": curve[-1]["teaching_frames"] + n_frames, **evaluate(agent)})
    finally:
        env.close()
    return frames, {"rounds": rounds, "curve": curve}


def _drive_summary(drives: list[dict]) -> dict:
    """One driver's drives and their mean reward and visited tiles."""
    return {"mean_reward": float(np.mean([d["reward"] for d in drives])),
            "mean_tiles_fraction": float(np.mean([d["tiles_fraction"] for d in drives])), "drives": drives}


def _peers(config: Config) -> tuple[dict, dict]:
    """The baselines to fit, and a status row for each that cannot run (the CNN without torch)."""
    from cortexdev.navigation.baselines import CNNHeading, LinearHeading

    peers, skipped = {"linear (ridge)": LinearHeading(config.ridge_alpha)}, {}
    if config.cnn:
        try:
            from cortexdev.navigation.baselines import require_torch

            require_torch()
            peers["CNN (ALVINN-style)"] = CNNHeading(epochs=config.cnn_epochs, random_state=config.seed)
        except ImportError as error:
            skipped["CNN (ALVINN-style)"] = {"status": f"skipped: {error}"}
    return peers, skipped


def _road_vector_peers(agents: dict, config: Config) -> dict:
    """Ridge on each covert level's road vector: the heading trees' peer on identical input."""
    from cortexdev.navigation.baselines import RoadVectorHeading

    peers = {"linear (ridge) on the agent's road vector": RoadVectorHeading(agents["LBIHDR"], config.ridge_alpha)}
    if "LBIHDR" + LITERAL_SUFFIX in agents:
        peers["linear (ridge) on the literal agent's road vector"] = RoadVectorHeading(
            agents["LBIHDR" + LITERAL_SUFFIX], config.ridge_alpha)
    return peers


def _drive_peers(tracks: list[dict], unseen: list[int], config: Config, stage: Callable[[str], None]) -> dict:
    """Each baseline fitted on every recorded frame, then driven on the agent's unseen tracks."""
    views, paths, headings = (_stack(tracks, key) for key in ("view", "path", "heading"))
    peers, rows = _peers(config)
    for name, peer in peers.items():
        stage(f"closed loop: {name} on {len(unseen)} unseen tracks")
        rows[name] = closed_loop(peer.fit(views, paths, headings), unseen, config)
    return rows


@functools.lru_cache(maxsize=2)
def _drivers(config_json: str) -> dict:
    """Every closed-loop driver of the config (JSON of its fields), trained as :func:`run` trains them, once a process.

    ``{"agent": ..., "teacher": None, "peers": {name: fitted peer or status row}, "frames": recorded frames,
    "agent_literal": ...}`` (the literal agent only where :func:`train_agents` trains one).
    """
    config = Config(**json.loads(config_json))
    tracks = _load(config, lambda description: None)
    agents = train_agents(tracks, config)
    views, paths, headings = (_stack(tracks, key) for key in ("view", "path", "heading"))
    peers, rows = _peers(config)
    rows.update({name: peer.fit(views, paths, headings) for name, peer in peers.items()})
    drivers = {"agent": agents["LBIHDR"], "teacher": None, "peers": rows,
               "frames": int(sum(len(t["heading"]) for t in tracks))}
    if "LBIHDR" + LITERAL_SUFFIX in agents:
        drivers["agent_literal"] = agents["LBIHDR" + LITERAL_SUFFIX]
    return drivers


def drive_track(config: Config, track_seed: int, agent_path: str | None = None) -> dict:
    """One task of a closed-loop sweep: every driver on the unseen track ``track_seed``; each one's drive.

    A pure function of its arguments: the drivers are recorded and trained
    from ``config`` in the process that runs the task (once a process,
    :func:`_drivers`), exactly as :func:`run` trains them in-process. With
    ``agent_path``, the LBIHDR agent is also saved there (:mod:`cortexdev.io`).
    Returns ``{"agent": drive, "teacher": drive, "peers": {name: drive or
    status row}, "agent_literal": drive, "frames": recorded frames}``, a
    drive as in :func:`closed_loop`.
    """
    drivers = _drivers(json.dumps(asdict(config), sort_keys=True))
    if agent_path is not None:
        io.save(drivers["agent"], agent_path)

    def drive(driver) -> dict:
        return closed_loop(driver, [track_seed], config)["drives"][0]

    peers = {name: peer if isinstance(peer, dict) else drive(peer) for name, peer in drivers["peers"].items()}
    return {"agent": drive(drivers["agent"]), "teacher": drive(None), "peers": peers, "frames": drivers["frames"],
            **({"agent_literal": drive(drivers["agent_literal"])} if "agent_literal" in drivers else {})}


def _closed_loop_metrics(per_track: list[dict]) -> dict:
    """The drive tasks' results (one per track, in track order) as :func:`run`'s ``closed_loop`` entry."""
    first = per_track[0]
    peers = {name: row if "status" in row else _drive_summary([track["peers"][name] for track in per_track])
             for name, row in first["peers"].items()}
    metrics = {"agent": _drive_summary([track["agent"] for track in per_track]),
               "teacher": _drive_summary([track["teacher"] for track in per_track]),
               "peers": peers, "target_mean_reward": 700}
    if "agent_literal" in first:
        metrics["agent_literal"] = _drive_summary([track["agent_literal"] for track in per_track])
    return metrics


def _drive_line(drives: dict) -> str:
    """A drive task's line: each driver's reward on the track."""
    rewards = {"agent": drives["agent"], "teacher": drives["teacher"],
               **{name: row for name, row in drives["peers"].items() if "reward" in row}}
    return ", ".join(f"{name} {row['reward']:.0f}" for name, row in rewards.items())


def _check_teaching(config: Config, on_cluster: bool) -> None:
    """ValueError unless the teaching settings are valid and the run drives on this process (:func:`teach`)."""
    for name in ("teach_rounds", "teach_tracks", "teach_steps"):
        value, low = getattr(config, name), 0 if name == "teach_rounds" else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    if isinstance(config.teach_beta, bool) or not isinstance(config.teach_beta, (int, float)) or not 0 <= config.teach_beta <= 1:
        raise ValueError(f"teach_beta must be a number in [0, 1], got {config.teach_beta!r}")
    take_over = config.teach_take_over
    if isinstance(take_over, bool) or not isinstance(take_over, (int, float)) or not take_over > 0:
        raise ValueError(f"teach_take_over must be a number > 0 (road half-widths; inf: never), got {take_over!r}")
    if config.teach_off_road not in ("drop", "keep"):
        raise ValueError(f"teach_off_road must be 'drop' or 'keep', got {config.teach_off_road!r}")
    if config.teach_heading not in ("incremental", "aggregate"):
        raise ValueError(f"teach_heading must be 'incremental' or 'aggregate', got {config.teach_heading!r}")
    if config.speed_control not in SPEED_CONTROLS:
        raise ValueError(f"speed_control must be one of {SPEED_CONTROLS}, got {config.speed_control!r}")
    if config.teach_rounds and not config.n_drive_tracks:
        raise ValueError(f"teach_rounds={config.teach_rounds} teaches the agent for the closed loop: n_drive_tracks must be > 0")
    if config.teach_rounds and on_cluster:
        raise ValueError("teaching rounds run in one process (each round's agent drives the next): drive them without "
                         "workers or a scheduler, or spread seeds over them (run_seeds)")


def unseen_tracks(config: Config) -> list[int]:
    """The seeds of the closed loop's unseen tracks: children of ``config.seed`` after the recorded tracks'."""
    children = np.random.SeedSequence(config.seed).spawn(config.n_tracks + config.n_drive_tracks)
    return [int(child.generate_state(1)[0]) for child in children[config.n_tracks:]]


def run(config: Config = Config(), progress: Progress | None = None, *, workers: int | None = None,
        scheduler: str | None = None, echo: Callable[[str], None] = print, out=None) -> Result:
    """Record (or load) the tracks, fill Table 2.1 with its peers, the convergence runs and the closed loop.

    ``progress(done, None, description)`` is called as each stage starts, ``done`` the stages before it
    (see :mod:`cortexdev.experiments.summary`; the number of stages is not known up front).

    With ``workers`` (a local Dask cluster) or ``scheduler`` (an existing one), each unseen track of
    the closed loop is a task of :func:`cortexdev.experiments.sweep.run_tasks` (:func:`drive_track`:
    each worker trains the drivers itself, once), with the same results (docs/sweeps.md). Where the
    table is not computed (``config.table`` False), the first task also saves the agent to
    ``out/agent.safetensors`` (``out`` must then be a folder the workers can write), which the client
    loads for :attr:`Result.agent`; without ``out`` the result carries no agent.
    """
    progress, started = progress or no_progress, itertools.count()

    def stage(description: str) -> None:
        progress(next(started), None, description)

    if config.table and not 0 < config.n_test_tracks < config.n_tracks:
        raise ValueError(f"n_test_tracks must be in 1..n_tracks-1 = {config.n_tracks - 1}, got {config.n_test_tracks}")
    on_cluster = bool(config.n_drive_tracks) and (workers is not None or scheduler is not None)
    _check_teaching(config, on_cluster)
    start = time.perf_counter()
    # Drive tasks record the tracks themselves: the client records them only for the table.
    tracks = _load(config, stage) if config.table or not on_cluster else None
    metrics: dict = {"config": asdict(config), "frames": None if tracks is None else int(sum(len(t["heading"]) for t in tracks)),
                     "dissertation": DISSERTATION}
    held_out, agents, convergence_result = {}, None, None
    if config.table:
        metrics["table_2_1"] = {}
        for protocol in PROTOCOLS:
            summary, predictions, trained = _protocol(tracks, protocol, config, stage)
            metrics["table_2_1"][protocol] = summary
            if protocol == "held_out_tracks":
                held_out = predictions
            if protocol == "resubstitution":
                agents = trained
        stage("convergence of Q-learning (Figs. 2.9-2.11)")
        convergence_result = convergence.run(convergence.Config(seed=config.seed))
        metrics["convergence"] = convergence_result.metrics
    if on_cluster:
        unseen = unseen_tracks(config)
        agent_path = None if agents is not None or out is None else Path(out) / "agent.safetensors"
        if agent_path is not None:
            agent_path.parent.mkdir(parents=True, exist_ok=True)
        tasks = [{"config": config, "track_seed": seed, "agent_path": str(agent_path) if i == 0 and agent_path else None}
                 for i, seed in enumerate(unseen)]
        per_track = run_tasks(drive_track, tasks, workers=workers, scheduler=scheduler, progress=progress,
                              description="closed loop", label=lambda task: f"track {task['track_seed']}",
                              summarize=_drive_line, echo=echo)
        metrics["closed_loop"] = _closed_loop_metrics(per_track)
        metrics["frames"] = per_track[0]["frames"]
        if agents is None and agent_path is not None:
            agents = {"LBIHDR": io.load(agent_path)}
    elif config.n_drive_tracks:
        if agents is None:
            stage("training the agent on every recorded frame")
            agents = train_agents(tracks, config)
        unseen = unseen_tracks(config)
        learned = tracks
        if config.teach_rounds:
            taught, metrics["teaching"] = teach(agents, tracks, config, lambda agent: closed_loop(agent, unseen, config),
                                                stage)
            learned = tracks + taught
            metrics["teaching"]["tracks"] = teaching_tracks(config)
            agent_drive = _drive_summary(metrics["teaching"]["curve"][-1]["drives"])
        else:
            stage(f"closed loop: agent on {len(unseen)} unseen tracks")
            agent_drive = closed_loop(agents["LBIHDR"], unseen, config)
        stage("closed loop: teacher on the same tracks")
        metrics["closed_loop"] = {"agent": agent_drive, "teacher": closed_loop(None, unseen, config),
                                  "peers": _drive_peers(learned, unseen, config, stage), "target_mean_reward": 700}
        if "LBIHDR" + LITERAL_SUFFIX in agents:
            stage("closed loop: the literal agent")
            metrics["closed_loop"]["agent_literal"] = closed_loop(agents["LBIHDR" + LITERAL_SUFFIX], unseen, config)
    metrics["seconds"] = time.perf_counter() - start
    return Result(config, metrics, None if agents is None else agents["LBIHDR"], held_out, convergence_result)


def run_seeds(config: Config, seeds: list[int], out, progress: Progress | None = None, *, workers: int | None = None,
              scheduler: str | None = None, echo: Callable[[str], None] = print) -> Result:
    """:func:`run` once per seed (in place of ``config.seed``), each a task of
    :func:`~cortexdev.experiments.sweep.run_tasks` (:func:`table_seed`).

    Returns the first seed's run, as :func:`run` with that seed gives it (its
    agent saved by the task to ``out/agent.safetensors`` and loaded; each seed's metrics in
    ``out/seed_<seed>.json`` as it finishes, and the pooled metrics in ``out/seeds.json`` before the agent is read; on an
    existing cluster ``out`` must be a folder the workers can write). With
    ``config.table``, its metrics gain ``"seeds"``: per method and protocol of
    Table 2.1 the RMS heading error of each seed and their mean and std
    (``numpy.std``); with ``config.n_drive_tracks``, ``"closed_loop_seeds"``:
    every seed's unseen tracks pooled per driver (:func:`_drives_over_seeds`).
    """
    seeds = [int(seed) for seed in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct integers, at least one, got {seeds!r}")
    if not config.table and not config.n_drive_tracks:
        raise ValueError("seeds repeat Table 2.1 or the closed loop: config.table must be True or n_drive_tracks > 0")
    _check_teaching(config, on_cluster=False)
    agent_path = Path(out) / "agent.safetensors"
    agent_path.parent.mkdir(parents=True, exist_ok=True)
    tasks = [{"config": config, "seed": seed, "agent_path": str(agent_path) if i == 0 else None,
              "metrics_path": str(agent_path.parent / f"seed_{seed}.json")} for i, seed in enumerate(seeds)]
    runs = run_tasks(table_seed, tasks, workers=workers, scheduler=scheduler, progress=progress,
                     description="Table 2.1 per seed" if config.table else "closed loop per seed",
                     label=lambda task: f"seed {task['seed']}", summarize=_seed_line, echo=echo)
    metrics = dict(runs[0].metrics)
    if config.table:
        metrics["seeds"] = _over_seeds(seeds, [r.metrics["table_2_1"] for r in runs])
    if config.n_drive_tracks:
        metrics["closed_loop_seeds"] = _drives_over_seeds(seeds, [r.metrics for r in runs])
    # The pooled figures are on disk before the (large) agent file is read back.
    (agent_path.parent / "seeds.json").write_text(json.dumps(metrics, indent=2))
    return replace(runs[0], metrics=metrics, agent=io.load(agent_path))


def table_seed(config: Config, seed: int, agent_path: str | None = None, metrics_path: str | None = None) -> Result:
    """One task of :func:`run_seeds`: :func:`run` at ``seed``; its result without the agent, which is saved
    to ``agent_path`` when given. Its metrics are written to ``metrics_path`` (JSON) when given, as soon as the
    seed is done, so that a long sweep keeps every finished seed. A pure function of its arguments."""
    result = run(replace(config, seed=seed))
    if metrics_path is not None:
        Path(metrics_path).write_text(json.dumps(result.metrics, indent=2))
    if agent_path is not None:
        io.save(result.agent, agent_path)
    return replace(result, agent=None)


def closed_loop_drivers(closed: dict) -> dict[str, dict]:
    """The drivers of a ``closed_loop`` entry of the metrics that drove (a peer that could not run left out), each
    one's :func:`closed_loop` summary, under the names ``agent``, ``agent_literal``, ``teacher`` and the peers'."""
    drivers = {"agent": closed["agent"], **({"agent_literal": closed["agent_literal"]} if "agent_literal" in closed else {}),
               "teacher": closed["teacher"]}
    return {**drivers, **{name: row for name, row in closed["peers"].items() if "drives" in row}}


def _drives_over_seeds(seeds: list[int], runs: list[dict]) -> dict:
    """Each seed's unseen tracks pooled, per driver: each track (its seed, track seed, reward, steps and visited
    tiles), the mean and std (``numpy.std``) of the reward over all of them, the mean visited tiles and the worst
    track; with teaching, the learning curve pooled: per round the mean teaching frames of a seed and the mean reward."""
    pooled = {}
    for name in closed_loop_drivers(runs[0]["closed_loop"]):
        tracks = [{"seed": seed, **drive} for seed, run_metrics in zip(seeds, runs)
                  for drive in closed_loop_drivers(run_metrics["closed_loop"])[name]["drives"]]
        rewards = np.array([track["reward"] for track in tracks])
        pooled[name] = {"mean_reward": float(rewards.mean()), "std_reward": float(rewards.std()),
                        "mean_tiles_fraction": float(np.mean([track["tiles_fraction"] for track in tracks])),
                        "worst": tracks[int(np.argmin(rewards))], "tracks": tracks}
    result = {"seeds": list(seeds), "n_tracks": len(pooled["agent"]["tracks"]), "drivers": pooled}
    if "teaching" in runs[0]:
        curves = [run_metrics["teaching"]["curve"] for run_metrics in runs]
        result["teaching_curve"] = [
            {"round": points[0]["round"], "teaching_frames": float(np.mean([p["teaching_frames"] for p in points])),
             "mean_reward": float(np.mean([d["reward"] for p in points for d in p["drives"]]))}
            for points in zip(*curves)]
    return result


def _over_seeds(seeds: list[int], tables: list[dict]) -> dict:
    """Per method and protocol: each seed's RMS heading error (°) and their mean and std over seeds."""
    methods = {}
    for method, row in tables[0]["resubstitution"]["methods"].items():
        if "rms_deg" not in row:
            continue
        methods[method] = {}
        for protocol in PROTOCOLS:
            values = [table[protocol]["methods"][method]["rms_deg"] for table in tables]
            methods[method][protocol] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "seeds": values}
    return {"seeds": list(seeds), "rms_deg": methods}


def _seed_line(result: Result) -> str:
    """A seed task's line: LBIHDR's and IHDR's RMS heading error on the held-out tracks, each driver's mean reward."""
    parts = []
    if "table_2_1" in result.metrics:
        methods = result.metrics["table_2_1"]["held_out_tracks"]["methods"]
        parts.append(", ".join(f"{name} {methods[name]['rms_deg']:.2f}°" for name in HEADING_TREES) + " on held-out tracks")
    if "closed_loop" in result.metrics:
        drivers = closed_loop_drivers(result.metrics["closed_loop"])
        parts.append(", ".join(f"{name} {row['mean_reward']:.0f}" for name, row in drivers.items())
                     + f" on {len(drivers['agent']['drives'])} unseen tracks")
    return "; ".join(parts)

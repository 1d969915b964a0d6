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
from cortexdev.navigation.agent import ATTEND_NEIGHBORS, BOUNDARY_TYPES, COVERT_EPOCHS, NavigationAgent
from cortexdev.navigation.road import boundary_types

__all__ = ["Config", "DISSERTATION", "PROTOCOLS", "LITERAL", "Result", "closed_loop", "drive_track", "run", "run_seeds",
           "table_seed", "train_agents", "unseen_tracks"]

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
    heading_neighbors: int = 1
    """Nearest prototypes the heading tree averages (1: the dissertation's nearest one)."""
    attend_neighbors: int = ATTEND_NEIGHBORS
    """Nearest states whose boundary types the heading tree reads, averaged (1: the nearest state's)."""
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
    steer_gain: float = 2.0
    """Steering per radian of heading, the teacher's and the agent's."""
    target_speed: float = 50.0
    """The teacher's speed control (m/s), used by both drivers (see ``navigation.collect.Config``)."""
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
            "random_state": config.seed}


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
    from cortexdev.navigation.collect import TeacherDriver
    from cortexdev.navigation.env import RoadEnv

    env = RoadEnv(max_episode_steps=config.drive_steps)
    teacher = TeacherDriver(config.steer_gain, config.target_speed)
    drives = []
    try:
        for seed in track_seeds:
            observation, info = env.reset(seed=int(seed))
            total, steps, done = 0.0, 0, False
            while not done:
                truth = dict(info["truth"])
                if agent is not None:
                    truth["heading"] = float(agent.predict(observation["view"][None], observation["path"][None])[0])
                action, _ = teacher.act(truth)
                observation, reward, terminated, truncated, info = env.step(action)
                total, steps, done = total + reward, steps + 1, terminated or truncated
            tiles = len(env.car_racing.track)
            drives.append({"track_seed": int(seed), "reward": float(total), "steps": steps,
                           "tiles_fraction": float(info["truth"]["tiles_visited"]) / tiles})
    finally:
        env.close()
    return _drive_summary(drives)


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
    start = time.perf_counter()
    on_cluster = bool(config.n_drive_tracks) and (workers is not None or scheduler is not None)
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
        stage(f"closed loop: agent on {len(unseen)} unseen tracks")
        agent_drive = closed_loop(agents["LBIHDR"], unseen, config)
        stage("closed loop: teacher on the same tracks")
        metrics["closed_loop"] = {"agent": agent_drive, "teacher": closed_loop(None, unseen, config),
                                  "peers": _drive_peers(tracks, unseen, config, stage), "target_mean_reward": 700}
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
    agent saved by the task to ``out/agent.safetensors`` and loaded; on an
    existing cluster ``out`` must be a folder the workers can write), whose
    metrics gain ``"seeds"``: per method and protocol of Table 2.1 the RMS
    heading error of each seed and their mean and std (``numpy.std``).
    """
    seeds = [int(seed) for seed in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct integers, at least one, got {seeds!r}")
    if not config.table:
        raise ValueError("seeds repeat Table 2.1: config.table must be True")
    agent_path = Path(out) / "agent.safetensors"
    agent_path.parent.mkdir(parents=True, exist_ok=True)
    tasks = [{"config": config, "seed": seed, "agent_path": str(agent_path) if i == 0 else None}
             for i, seed in enumerate(seeds)]
    runs = run_tasks(table_seed, tasks, workers=workers, scheduler=scheduler, progress=progress,
                     description="Table 2.1 per seed", label=lambda task: f"seed {task['seed']}",
                     summarize=_table_line, echo=echo)
    first = runs[0]
    metrics = dict(first.metrics, seeds=_over_seeds(seeds, [r.metrics["table_2_1"] for r in runs]))
    return replace(first, metrics=metrics, agent=io.load(agent_path))


def table_seed(config: Config, seed: int, agent_path: str | None = None) -> Result:
    """One task of :func:`run_seeds`: :func:`run` at ``seed``; its result without the agent, which is saved
    to ``agent_path`` when given. A pure function of its arguments."""
    result = run(replace(config, seed=seed))
    if agent_path is not None:
        io.save(result.agent, agent_path)
    return replace(result, agent=None)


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


def _table_line(result: Result) -> str:
    """A seed task's line: LBIHDR's and IHDR's RMS heading error on the held-out tracks."""
    methods = result.metrics["table_2_1"]["held_out_tracks"]["methods"]
    return ", ".join(f"{name} {methods[name]['rms_deg']:.2f}°" for name in HEADING_TREES) + " on held-out tracks"

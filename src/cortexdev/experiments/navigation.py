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
"""

from __future__ import annotations

import copy
import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from cortexdev.navigation import convergence
from cortexdev.navigation.agent import ATTEND_NEIGHBORS, BOUNDARY_TYPES, COVERT_EPOCHS, NavigationAgent
from cortexdev.navigation.road import boundary_types

__all__ = ["Config", "DISSERTATION", "Result", "closed_loop", "run", "write"]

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
    config: Config
    metrics: dict
    agent: NavigationAgent | None
    """The LBIHDR agent trained on every recorded frame."""
    held_out: dict = field(default_factory=dict)
    """Held-out-track headings: ``truth`` and each model's prediction (radians), for the trace plot."""
    convergence: convergence.Result | None = None


def _load(config: Config, progress) -> list[dict]:
    from cortexdev.navigation.collect import Config as CollectConfig
    from cortexdev.navigation.collect import collect, load_recording

    if config.recordings is not None:
        files = sorted(Path(config.recordings).glob("track_*.npz"))[:config.n_tracks]
        if len(files) < config.n_tracks:
            raise ValueError(f"{config.recordings} holds {len(files)} tracks, but n_tracks={config.n_tracks}")
        return [load_recording(f) for f in files]
    with tempfile.TemporaryDirectory() as folder:
        progress(f"recording {config.n_tracks} tracks x {config.n_steps} steps")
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


def _time_per_frame_ms(predict, views, paths, n: int) -> float:
    n = min(n, len(views))
    start = time.perf_counter()
    for i in range(n):
        predict(views[i:i + 1], paths[i:i + 1])
    return 1e3 * (time.perf_counter() - start) / n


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


def _protocol(tracks, protocol: str, config: Config, progress) -> tuple[dict, dict, dict[str, NavigationAgent]]:
    train, test = _split(tracks, protocol, config)
    views, paths, headings = (_stack(test, key) for key in ("view", "path", "heading"))
    edges = _stack(test, "edge_x")
    progress(f"{protocol}: agent on {sum(len(t['heading']) for t in train)} frames")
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
            "test_ms_per_frame": _time_per_frame_ms(agent.predict, views, paths, config.n_timed),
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
        progress(f"{protocol}: {name}")
        start = time.perf_counter()
        peer.fit(train_views, train_paths, train_headings)
        fit_seconds = time.perf_counter() - start
        predictions[name] = peer.predict(views, paths)
        rows[name] = {
            "rms_deg": _rms_deg(predictions[name], headings),
            "test_ms_per_frame": _time_per_frame_ms(peer.predict, views, paths, config.n_timed),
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


def _drive_peers(tracks: list[dict], unseen: list[int], config: Config, progress) -> dict:
    """Each baseline fitted on every recorded frame, then driven on the agent's unseen tracks."""
    views, paths, headings = (_stack(tracks, key) for key in ("view", "path", "heading"))
    peers, rows = _peers(config)
    for name, peer in peers.items():
        progress(f"closed loop: {name} on {len(unseen)} unseen tracks")
        rows[name] = closed_loop(peer.fit(views, paths, headings), unseen, config)
    return rows


def run(config: Config = Config(), progress: Callable[[str], None] | None = None) -> Result:
    """Record (or load) the tracks, fill Table 2.1 with its peers, the convergence runs and the closed loop."""
    progress = progress or (lambda stage: None)
    if config.table and not 0 < config.n_test_tracks < config.n_tracks:
        raise ValueError(f"n_test_tracks must be in 1..n_tracks-1 = {config.n_tracks - 1}, got {config.n_test_tracks}")
    start = time.perf_counter()
    tracks = _load(config, progress)
    metrics: dict = {"config": asdict(config), "frames": int(sum(len(t["heading"]) for t in tracks)),
                     "dissertation": DISSERTATION}
    held_out, agents, convergence_result = {}, None, None
    if config.table:
        metrics["table_2_1"] = {}
        for protocol in PROTOCOLS:
            summary, predictions, trained = _protocol(tracks, protocol, config, progress)
            metrics["table_2_1"][protocol] = summary
            if protocol == "held_out_tracks":
                held_out = predictions
            if protocol == "resubstitution":
                agents = trained
        progress("convergence of Q-learning (Figs. 2.9-2.11)")
        convergence_result = convergence.run(convergence.Config(seed=config.seed))
        metrics["convergence"] = convergence_result.metrics
    if config.n_drive_tracks:
        if agents is None:
            progress("training the agent on every recorded frame")
            agents = train_agents(tracks, config)
        children = np.random.SeedSequence(config.seed).spawn(config.n_tracks + config.n_drive_tracks)
        unseen = [int(child.generate_state(1)[0]) for child in children[config.n_tracks:]]
        progress(f"closed loop: agent on {len(unseen)} unseen tracks")
        agent_drive = closed_loop(agents["LBIHDR"], unseen, config)
        progress("closed loop: teacher on the same tracks")
        metrics["closed_loop"] = {"agent": agent_drive, "teacher": closed_loop(None, unseen, config),
                                  "peers": _drive_peers(tracks, unseen, config, progress), "target_mean_reward": 700}
        if "LBIHDR" + LITERAL_SUFFIX in agents:
            progress("closed loop: the literal agent")
            metrics["closed_loop"]["agent_literal"] = closed_loop(agents["LBIHDR" + LITERAL_SUFFIX], unseen, config)
    metrics["seconds"] = time.perf_counter() - start
    return Result(config, metrics, None if agents is None else agents["LBIHDR"], held_out, convergence_result)


def write(result: Result, out_dir) -> dict[str, Path]:
    """metrics.json, report.md, figures (PNG) and the trained agent (safetensors) into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cortexdev import io

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m = result.metrics
    paths = {"metrics": out / "metrics.json", "report": out / "report.md"}
    paths["metrics"].write_text(json.dumps(m, indent=2))
    if result.agent is not None:
        paths["agent"] = out / "agent.safetensors"
        io.save(result.agent, paths["agent"])
    if "table_2_1" in m:
        fig, ax = plt.subplots(figsize=(8, 4))
        methods = [k for k, v in m["table_2_1"]["resubstitution"]["methods"].items() if "rms_deg" in v]
        width = 0.8 / len(methods)
        for j, method in enumerate(methods):
            values = [m["table_2_1"][p]["methods"][method]["rms_deg"] for p in PROTOCOLS]
            ax.bar(np.arange(len(PROTOCOLS)) + j * width, values, width, label=method)
        ax.set_xticks(np.arange(len(PROTOCOLS)) + 0.4 - width / 2, ["resubstitution", "1 in 6", "held-out tracks"])
        ax.set_ylabel("heading RMS error (°)")
        ax.set_title("Table 2.1 on CarRacing")
        ax.legend()
        paths["table"] = out / "table_2_1.png"
        fig.savefig(paths["table"], dpi=100, bbox_inches="tight")
        plt.close(fig)
    if result.held_out:
        fig, ax = plt.subplots(figsize=(10, 3.5))
        for name, values in result.held_out.items():
            ax.plot(np.degrees(values), lw=2 if name == "truth" else 0.8, label=name, color="k" if name == "truth" else None)
        ax.set_xlabel("held-out frame")
        ax.set_ylabel("heading (°)")
        ax.legend(fontsize=7)
        paths["held_out"] = out / "held_out_headings.png"
        fig.savefig(paths["held_out"], dpi=100, bbox_inches="tight")
        plt.close(fig)
    if result.convergence is not None:
        c = result.convergence
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.5))
        axes[0].plot(np.arange(len(c.top1_trace.q_values)), c.top1_trace.q_values)
        axes[0].set(title="Fig. 2.9: top-1, one image", xlabel="visit", ylabel="Q")
        axes[1].plot(c.topk_trace.q_values)
        axes[1].set(title="Fig. 2.10: top-5, 50 images x 20", xlabel="update", ylabel="Q")
        cumulative = np.cumsum(c.topk_trace.probabilities[:12], axis=1)
        for a in range(cumulative.shape[1]):
            axes[2].plot(np.arange(1, len(cumulative) + 1), cumulative[:, a])
        axes[2].plot(np.arange(1, len(cumulative) + 1), c.topk_trace.draws[:12], "+k")
        axes[2].set(title="Fig. 2.11a: Boltzmann ranges", xlabel="visit", ylabel="cumulative p")
        axes[0].legend([f"a{i + 1}" for i in range(c.top1_trace.q_values.shape[1])], fontsize=7)
        paths["convergence"] = out / "convergence.png"
        fig.savefig(paths["convergence"], dpi=100, bbox_inches="tight")
        plt.close(fig)
    paths["report"].write_text(report(m))
    return paths


def report(m: dict) -> str:
    c, d = m["config"], m["dissertation"]["table_2_1"]
    lines = ["# Vision-based navigation on CarRacing (chapter 2)\n",
             f"{m['frames']} recorded frames: {c['n_tracks']} seeded tracks x {c['n_steps']} steps, the teacher "
             f"with steering noise {c['noise_std']}, seed {c['seed']}; run time {m['seconds']:.0f} s.\n"]
    if "table_2_1" in m:
        t = m["table_2_1"]
        lines += ["## Table 2.1: heading RMS error (°, Eq. 2.14) and test time per frame\n",
                  "| method | resubstitution | 1 in 6 held out | held-out tracks | test ms/frame | dissertation (resub. / disjoint / ms) |",
                  "|---|---|---|---|---|---|"]
        for method, row in t["resubstitution"]["methods"].items():
            if "rms_deg" not in row:
                lines.append(f"| {method} | {row['status']} | | | | |")
                continue
            ref = d.get(method)
            ref_text = f"{ref['resubstitution_deg']}° / {ref['disjoint_deg']}° / {ref['test_ms']}" if ref else "—"
            values = " | ".join(f"{t[p]['methods'][method]['rms_deg']:.2f}" for p in PROTOCOLS)
            lines.append(f"| {method} | {values} | {row['test_ms_per_frame']:.2f} | {ref_text} |")
        lines += ["", "Heading spread (std of the teacher's heading over the test frames): " + ", ".join(
            f"{p} {t[p]['heading_std_deg']:.1f}°" for p in PROTOCOLS) + ".", "",
            f"Covert behaviour (largest-Q boundary type of the nearest state vs ground truth, "
            f"{c.get('n_types', 5)} types per window, test frames): " + ", ".join(
            f"{p} {t[p]['covert']['accuracy']:.1%} (majority type {t[p]['covert']['majority_rate']:.1%})"
            for p in PROTOCOLS) + ".", "",
            f"The agent's covert level learns {c.get('n_types', 5)} boundary types per window, the training "
            f"tracks {c['covert_epochs']} time(s) over; it reads "
            f"each window as the mean boundary type of its {c['attend_neighbors']} nearest state(s), merges "
            f"heading-tree inputs closer than {c['heading_merge_threshold']} (step 8), and answers with the mean heading of the heading tree's {c['heading_neighbors']} nearest prototype(s). "
            "The rows \"..., literal\" are the dissertation's agent on the same frames: five types, one covert epoch, the middle "
            "of the nearest state's range, every frame a heading prototype, the nearest prototype's heading. "
            "The defaults were chosen on other recordings (seed 1, two folds of six tracks with no turn-round, "
            "four trained and two held out, and 1 frame in 6), by LBIHDR's mean disjoint error: see "
            "`docs/benchmarks.md`.",
            "",
            "The rows \"linear (ridge) on ... road vector\" fit a ridge regression to exactly what the heading "
            "trees read (a covert level's six attended locations and the path): set beside the tree rows of the same "
            "covert level, they separate what the tree loses from what reading each window through boundary types "
            "loses; the ridge and CNN on the view see the edges unquantised.",
            "",
            "The agent's test time covers the six window queries and the heading tree, one frame at a time.",
            "The dissertation's disjoint test is the 1-in-6 protocol. Its 4000 frames at 4 Hz from one "
            "vehicle and its heading labels are not comparable one to one with CarRacing's teacher heading; "
            "the held-out-tracks column is the honest generalisation test.", ""]
    if "convergence" in m:
        v = m["convergence"]
        lines += ["## Figs. 2.9-2.11: visits to converge\n",
                  f"top-1: {v['top1_visits_mean']:.1f} visits (dissertation about 17); top-5: {v['topk_visits_mean']:.1f} "
                  f"(about 5); speed-up {v['speedup']:.1f}x. Figure: `convergence.png`.", ""]
    if "closed_loop" in m:
        cl = m["closed_loop"]
        lines += ["## Closed loop on unseen tracks\n",
                  f"{len(cl['agent']['drives'])} tracks, {c['drive_steps']}-step limit, the teacher's speed control.\n",
                  "| driver | mean reward | tiles visited |", "|---|---|---|",
                  f"| agent (LBIHDR) | {cl['agent']['mean_reward']:.0f} | {cl['agent']['mean_tiles_fraction']:.1%} |"]
        if "agent_literal" in cl:
            lit = cl["agent_literal"]
            lines.append(f"| agent (LBIHDR, literal) | {lit['mean_reward']:.0f} | {lit['mean_tiles_fraction']:.1%} |")
        lines.append(f"| teacher (no noise) | {cl['teacher']['mean_reward']:.0f} | {cl['teacher']['mean_tiles_fraction']:.1%} |")
        for name, row in cl.get("peers", {}).items():
            lines.append(f"| {name}, trained on the same frames | {row['status']} | |" if "status" in row else
                         f"| {name}, trained on the same frames | {row['mean_reward']:.0f} | {row['mean_tiles_fraction']:.1%} |")
        lines += ["", "Every driver steers with the teacher's gain and speed control; only the heading differs.",
                  "", f"Target of the issue: mean reward >= {cl['target_mean_reward']}.", ""]
    return "\n".join(lines)

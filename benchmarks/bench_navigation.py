"""The navigation agent's decision per frame beside ridge and the CNN, on the same frames in one run.

The teacher (``cortexdev.navigation.collect``, exploration noise as the
navigation experiment records) drives ``n_tracks + 1`` seeded tracks; the
agent (``experiments.navigation.train_agents``: the default covert level,
then the LBIHDR heading tree), ridge on the view and the path
(``LinearHeading``) and the ALVINN-style CNN (``CNNHeading``, needs
``.[torch]``) learn the first ``n_tracks``. Each then decides the frames of
the last, unseen track one at a time, as the closed loop calls it
(``predict(view[None], path[None])``); the runs are interleaved
(``_harness.interleaved_medians``) and the median per frame is printed with
the ratios. The agent's two parts are timed beside it: the six window trees
(``locate``) and the heading tree on the road vector.

``--agent PATH`` times a saved agent instead (``cortexdev.io.save``; the
``agent.safetensors`` that ``cortexdev navigation drive`` writes, taught in
the loop and so larger than the one trained here) on the same unseen frames,
beside ridge and the CNN trained here: their decision does not depend on how
many frames they learned, the agent's grows with its states.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 SDL_VIDEODRIVER=dummy PYTHONPATH=src python benchmarks/bench_navigation.py [--quick] [--agent PATH] [--json PATH]
"""

import os

# Before numpy is imported: BLAS reads its thread count once, when it loads.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from _harness import blas_summary, interleaved_medians, machine, print_table  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from cortexdev.experiments.navigation import Config as NavigationConfig  # noqa: E402
from cortexdev.experiments.navigation import train_agents  # noqa: E402
from cortexdev.navigation.agent import road_vector  # noqa: E402
from cortexdev.navigation.baselines import CNNHeading, LinearHeading  # noqa: E402
from cortexdev.navigation.collect import Config as CollectConfig  # noqa: E402
from cortexdev.navigation.collect import collect, load_recording  # noqa: E402


@dataclass(frozen=True)
class Setting:
    n_tracks: int
    """Tracks the models learn (the navigation experiment records 6 x 300)."""
    n_steps: int
    """Steps recorded per track."""
    n_timed: int
    """Frames of the unseen track decided one at a time per round."""
    repeats: int
    """Timed rounds (one untimed round goes first)."""


FULL = Setting(n_tracks=6, n_steps=300, n_timed=200, repeats=5)
QUICK = replace(FULL, n_tracks=2, n_steps=100, n_timed=50, repeats=3)


def _record(setting: Setting, seed: int) -> list[dict]:
    with tempfile.TemporaryDirectory() as folder:
        collect(CollectConfig(n_tracks=setting.n_tracks + 1, n_steps=setting.n_steps, seed=seed), Path(folder))
        return [load_recording(Path(folder) / f"track_{i:03d}.npz") for i in range(setting.n_tracks + 1)]


def _per_frame(predict, views, paths):
    def work(_):
        return np.array([predict(views[i:i + 1], paths[i:i + 1])[0] for i in range(len(views))])
    return lambda: None, work


def _load_agent(path: str):
    from cortexdev import io
    from cortexdev.navigation.agent import NavigationAgent

    agent = io.load(path)
    if not isinstance(agent, NavigationAgent) or not hasattr(agent, "heading_"):
        raise SystemExit(f"--agent must be a saved NavigationAgent that has learned its heading, got {type(agent).__name__}")
    return agent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 tracks x 100 steps, 50 timed frames (about 1 minute)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the tracks, the agent and the CNN")
    parser.add_argument("--no-cnn", action="store_true", help="leave the CNN out (it needs torch)")
    parser.add_argument("--agent", metavar="PATH", help="time this saved NavigationAgent instead of training one")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = parser.parse_args()
    setting = QUICK if args.quick else FULL
    config = NavigationConfig(n_tracks=setting.n_tracks, n_steps=setting.n_steps, seed=args.seed, literal=False)
    with threadpool_limits(limits=1):
        about = machine()
        print(", ".join(f"{key} {value}" for key, value in about.items()))
        for line in blas_summary():
            print(line)
        print("setting:", asdict(setting), f"seed {args.seed}\n")

        start = time.perf_counter()
        tracks = _record(setting, args.seed)
        train, unseen = tracks[:-1], tracks[-1]
        print(f"recorded {sum(len(t['heading']) for t in tracks)} frames in {time.perf_counter() - start:.1f} s")
        views, paths = unseen["view"][:setting.n_timed], unseen["path"][:setting.n_timed]
        train_views, train_paths, train_headings = (np.concatenate([t[key] for t in train])
                                                    for key in ("view", "path", "heading"))

        start = time.perf_counter()
        if args.agent:
            agent = _load_agent(args.agent)
            trained = {}
            print(f"loaded the agent from {args.agent} in {time.perf_counter() - start:.1f} s")
        else:
            agent = train_agents(train, config)["LBIHDR"]
            trained = {"agent": time.perf_counter() - start}
        peers = {"ridge": LinearHeading(config.ridge_alpha)}
        notes = {}
        if not args.no_cnn:
            try:
                from cortexdev.navigation.baselines import require_torch

                require_torch().set_num_threads(1)
                peers["CNN"] = CNNHeading(epochs=config.cnn_epochs, random_state=config.seed)
            except ImportError as error:
                notes["CNN"] = f"skipped: {error}"
        for name, peer in peers.items():
            start = time.perf_counter()
            peer.fit(train_views, train_paths, train_headings)
            trained[name] = time.perf_counter() - start
        print("trained in", ", ".join(f"{name} {seconds:.1f} s" for name, seconds in trained.items()),
              f"({len(train_headings)} frames; the agent's window trees hold "
              f"{[tree.n_prototypes_ for tree in agent.windows_]} states, its heading tree "
              f"{agent.heading_.n_prototypes_} prototypes)")
        for name, note in notes.items():
            print(f"{name}: {note}")

        inputs = road_vector(agent.locate(views), paths, agent.n_types)
        jobs = {
            "agent": _per_frame(agent.predict, views, paths),
            "  six window trees (locate)": _per_frame(lambda v, p: agent.locate(v), views, paths),
            "  heading tree (predict on e)": (lambda: None, lambda _: np.array(
                [agent.heading_.predict(inputs[i:i + 1])[0] for i in range(len(inputs))])),
            **{name: _per_frame(peer.predict, views, paths) for name, peer in peers.items()},
        }
        load_before = os.getloadavg()
        medians, _ = interleaved_medians(jobs, setting.repeats)
        load_after = os.getloadavg()
    ms = {name: 1e3 * seconds / len(views) for name, seconds in medians.items()}
    print(f"\n{len(views)} unseen frames, one at a time, median of {setting.repeats} interleaved rounds; "
          f"load average {load_before[0]:.2f} before, {load_after[0]:.2f} after\n")
    rows = [[name, f"{value:.3f}", f"{value / ms['ridge']:.1f}",
             f"{value / ms['CNN']:.1f}" if "CNN" in ms else ""] for name, value in ms.items()]
    print_table(["decision", "ms/frame", "/ ridge", "/ CNN"], rows)
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"machine": about, "setting": asdict(setting), "seed": args.seed, "agent": args.agent, "ms_per_frame": ms,
                       "train_seconds": trained, "notes": notes, "load_average": [load_before, load_after],
                       "states": [tree.n_prototypes_ for tree in agent.windows_],
                       "heading_prototypes": agent.heading_.n_prototypes_}, file, indent=2)


if __name__ == "__main__":
    main()

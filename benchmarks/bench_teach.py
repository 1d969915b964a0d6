"""The teaching interface's teach step: server time to label one window and learn it (issue 18: at most 50 ms).

A teach step is ``POST /api/pathway/label``: the window is cut from its frame,
the network answers it (the accuracy before learning), learns it
(``partial_fit``), and the labels and the log of what was learned are written
atomically; the network itself is checkpointed in the background (timed
apart here). Timed by the server's own ``Server-Timing`` header, through
FastAPI's test client, on the scene simulator's frames, for the default
pathway and the dissertation's (``LITERAL``: 15×15 layer, sparse coding of
56×56 windows). Peers on the same windows: scikit-learn's ``SGDClassifier.partial_fit``
and appending to a 1-NN memory (learning alone, no server around them).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_teach.py [--steps 60] [--quick]
"""

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
from _harness import machine, print_table  # noqa: E402

warnings.filterwarnings("ignore", category=DeprecationWarning)


def server_ms(response) -> float:
    timing = response.headers["server-timing"]
    return float(timing.split("dur=")[1])


def teach_steps(network, steps: int):
    from fastapi.testclient import TestClient

    from cortexdev.teach import create_app
    from cortexdev.teach.pathway import SceneChoice

    with tempfile.TemporaryDirectory() as folder:
        options = {"pathway": {"scenes": SceneChoice(n_environments=2, sequences_per_environment=4), "network": network}}
        client = TestClient(create_app(folder, workspaces=("pathway",), options=options))
        workspace = client.app.state.workspaces["pathway"]
        n_frames = client.get("/api/pathway/state").json()["n_frames"]
        frames = [(i * 7) % n_frames for i in range(steps + 1)]
        labels = [workspace.frame(i)["truth"][0] or "clutter" for i in frames]
        times = []
        for index, label in zip(frames, labels):
            response = client.post("/api/pathway/label", json={"frame": index, "window": 0, "label": label})
            response.raise_for_status()
            times.append(server_ms(response))
        start = time.perf_counter()
        workspace.checkpoint()
        checkpoint = 1000 * (time.perf_counter() - start)
        windows = np.array([workspace.window(i, 0).ravel() for i in frames])
        workspace.close()
    return times[1:], checkpoint, windows, np.array(labels)  # the first step compiles and builds the network


def peer_steps(windows, labels) -> dict:
    from sklearn.linear_model import SGDClassifier

    classes = np.unique(labels)
    sgd, memory = SGDClassifier(random_state=0), []
    sgd_times, nn_times = [], []
    for x, y in zip(windows, labels):
        start = time.perf_counter()
        sgd.partial_fit(x[None, :], [y], classes=classes)
        sgd_times.append(1000 * (time.perf_counter() - start))
        start = time.perf_counter()
        memory.append(x)
        nn_times.append(1000 * (time.perf_counter() - start))
    return {"SGDClassifier.partial_fit (learning only)": sgd_times[1:], "1-NN append (learning only)": nn_times[1:]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--quick", action="store_true", help="20 steps, default pathway only")
    args = parser.parse_args()
    from cortexdev.pathway import LITERAL

    steps = 20 if args.quick else args.steps
    print(machine())
    configs = {"default pathway (up to 2 000 neurons)": None}
    if not args.quick:
        configs["dissertation's pathway (LITERAL: 15x15, sparse coding)"] = dict(LITERAL)
    rows, peers = [], None
    for name, network in configs.items():
        times, checkpoint, windows, labels = teach_steps(network, steps)
        rows.append([name, f"{statistics.median(times):.2f}", f"{np.percentile(times, 95):.2f}", f"{max(times):.2f}",
                     f"{checkpoint:.0f}"])
        if peers is None:
            peers = peer_steps(windows, labels)
            default_median = statistics.median(times)
    print_table(["teach step (server time, ms)", "median", "p95", "max", "checkpoint ms (background)"], rows)
    peer_rows = [[name, f"{statistics.median(t):.3f}", f"{default_median / statistics.median(t):.0f}x"]
                 for name, t in peers.items()]
    print_table(["peer on the same windows", "median ms", "default teach step / peer"], peer_rows)
    print(f"goal: a teach step in at most 50 ms of server time; {steps} steps, first left out")


if __name__ == "__main__":
    main()

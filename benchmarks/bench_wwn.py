"""Where-What Network speed on the paper task (§5.8), against the matmul limit and a two-head CNN.

Measured on one core (every BLAS / OpenMP pool pinned to one thread, torch
too) on the stimuli of ``cortexdev.experiments.wwn`` (paper objects,
training / held-out test backgrounds, 5 x 20 x 20 = 2 000 images per epoch):

1. Training throughput: ``WhereWhatNetwork.partial_fit`` on one epoch of
   2 000 stimuli, in network iterations per second (a presentation is 3
   iterations), on a fresh network (epoch 1: V2 neighbourhood updates) and
   on the network after it (epoch 2: winner only). A warm-up call on a few
   stimuli compiles the numba kernels first. Ratio to the "matmul limit":
   WWN µs per iteration / µs of one NumPy ``W @ x`` with W (1200, 441), the
   layer benchmark's limit (``benchmarks/bench_layer.py``), looped in Python.
2. Batched test images/s: ``predict`` (free viewing) on the 2 000 test images,
   with the defaults and, on the same network, without IT's search
   (``it_search=1``: V2's winner alone places the window).
3. The experiment: ``cortexdev.experiments.wwn.run`` for 30 epochs with a
   test after each (3 modes, 2 000 test images each), wall time and accuracy.
4. The peer: the two-head CNN of ``cortexdev.experiments.wwn_baseline``
   (PyTorch, one thread) on the same stimuli for the same presentations:
   training time of one epoch and of the whole run, test images/s,
   parameters, accuracy after the same epochs; ratios WWN / CNN.

Steps 1, 2 and the CNN's per-epoch timings are repeated (``--repeats``),
interleaved (every measurement once per round, after one untimed round) and
the median is reported. Steps 3 and 4's full runs are timed once.

Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_wwn.py [--quick] [--epochs N] [--json PATH]

Targets (issue 3): >= 2 000 training iterations/s, >= 5 000 test images/s,
30 epochs with per-epoch tests in under 2 minutes.
"""

import os

# Before numpy is imported: BLAS reads its thread count once, when it loads.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import statistics
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _harness import blas_summary, machine, print_table  # noqa: E402

from cortexdev.experiments import wwn as wwn_experiment  # noqa: E402
from cortexdev.experiments import wwn_baseline  # noqa: E402
from cortexdev.wwn import WhereWhatNetwork  # noqa: E402

try:  # optional peer: loaded before the thread pools are limited, so threadpoolctl sees its OpenMP
    import torch
except ImportError:  # pragma: no cover
    torch = None

TARGETS = {"train_iterations_per_s": 2000.0, "test_images_per_s": 5000.0, "epochs_seconds": 120.0}


@dataclass(frozen=True)
class Config:
    epochs: int = 30
    """Epochs of the full experiment runs (WWN and CNN)."""
    n_epoch: int | None = None
    """Stimuli per timed partial_fit call; None: one full epoch (2 000)."""
    repeats: int = 3
    """Timed rounds of the micro-measurements (median reported), after one untimed round."""
    seed: int = 0
    """Seed of the stimuli, the network and the CNN."""


QUICK = Config(epochs=2, n_epoch=400, repeats=1)


def wwn_parameters(net: WhereWhatNetwork) -> int:
    layers = (net.v2_, net.pp_, net.it_, net.pm_, net.tm_)
    return int(sum(layer.bottom_up_.size + (0 if layer.top_down_ is None else layer.top_down_.size) for layer in layers))


def matvec_loop(W, X):
    for x in X:
        W @ x


def micro(config: Config) -> dict:
    """Median seconds of partial_fit (epochs 1 and 2), predict, W @ x, and the CNN's epoch and predict."""
    cnn_config = wwn_baseline.Config(seed=config.seed)
    _, names, test, epoch_stimuli = wwn_baseline.stimuli(cnn_config)
    epoch_a, epoch_b = epoch_stimuli(), epoch_stimuli()
    if config.n_epoch is not None:
        epoch_a = tuple(a[: config.n_epoch] for a in epoch_a)
        epoch_b = tuple(a[: config.n_epoch] for a in epoch_b)
    n_train = len(epoch_a[0])
    test_images = test[0]
    rng = np.random.default_rng(config.seed)
    W = rng.standard_normal((1200, 441))
    X = rng.standard_normal((2000, 441))

    # Warm-up: compile the numba kernels on a throw-away network.
    warm = WhereWhatNetwork(n_types=len(names), random_state=config.seed)
    warm.partial_fit(*(a[:20] for a in epoch_a))
    warm.predict(test_images[:20])

    times = {name: [] for name in ("wwn epoch 1", "wwn epoch 2", "wwn predict", "wwn predict, no search", "W @ x",
                                   "cnn epoch 1", "cnn epoch 2", "cnn predict")}

    def timed(name, round_, fn):
        start = time.perf_counter()
        out = fn()
        if round_:
            times[name].append(time.perf_counter() - start)
        return out

    n_params = {}
    for round_ in range(config.repeats + 1):
        net = WhereWhatNetwork(n_types=len(names), random_state=config.seed)
        timed("wwn epoch 1", round_, lambda: net.partial_fit(*epoch_a))
        timed("wwn epoch 2", round_, lambda: net.partial_fit(*epoch_b))
        timed("wwn predict", round_, lambda: net.predict(test_images))
        search = net.it_search
        timed("wwn predict, no search", round_, lambda: net.set_params(it_search=1).predict(test_images))
        net.set_params(it_search=search)
        timed("W @ x", round_, lambda: matvec_loop(W, X))
        n_params["wwn"] = wwn_parameters(net)
        if torch is not None:
            torch.manual_seed(config.seed)
            model = wwn_baseline.build_model(cnn_config, n_types=len(names))
            optimizer = torch.optim.Adam(model.parameters(), lr=cnn_config.lr)
            timed("cnn epoch 1", round_, lambda: wwn_baseline.train_epoch(cnn_config, model, optimizer, *epoch_a))
            timed("cnn epoch 2", round_, lambda: wwn_baseline.train_epoch(cnn_config, model, optimizer, *epoch_b))
            timed("cnn predict", round_, lambda: wwn_baseline.predict(cnn_config, model, test_images))
            n_params["cnn"] = wwn_baseline.n_parameters(model)
    med = {name: statistics.median(v) for name, v in times.items() if v}
    return {"seconds": med, "n_train": n_train, "n_test": len(test_images), "n_matvec": len(X),
            "n_parameters": n_params, "repeats": config.repeats}


def full_runs(config: Config) -> dict:
    out = {}
    start = time.perf_counter()
    result = wwn_experiment.run(wwn_experiment.Config(epochs=config.epochs, seed=config.seed))
    m = result.metrics
    out["wwn"] = {
        "wall_seconds": time.perf_counter() - start,
        "train_seconds": sum(e["train_seconds"] for e in m["epochs"]),
        "test_seconds": sum(e["test_seconds"] for e in m["epochs"]),
        "last": m["epochs"][-1],
        "epoch_3": m["epochs"][min(2, len(m["epochs"]) - 1)],
        "presentations": len(m["epochs"]) * 2000,
    }
    if torch is not None:
        start = time.perf_counter()
        r = wwn_baseline.run(wwn_baseline.Config(epochs=config.epochs, seed=config.seed))
        out["cnn"] = {
            "wall_seconds": time.perf_counter() - start,
            "train_seconds": r["train_seconds"],
            "test_seconds": sum(e["test_seconds"] for e in r["epochs"]),
            "last": r["epochs"][-1],
            "epoch_3": r["epochs"][min(2, len(r["epochs"]) - 1)],
            "presentations": r["presentations"],
            "n_parameters": r["n_parameters"],
        }
    return out


def report(config: Config, mic: dict, full: dict) -> dict:
    s, n, n_test = mic["seconds"], mic["n_train"], mic["n_test"]
    matvec_us = s["W @ x"] / mic["n_matvec"] * 1e6
    rows, summary = [], {"matvec_us": matvec_us}
    print(f"Micro-measurements, median of {mic['repeats']} interleaved rounds; "
          f"{n} training stimuli per epoch call, {n_test} test images")
    for epoch in (1, 2):
        t = s[f"wwn epoch {epoch}"]
        its = 3 * n / t
        us_it = t / (3 * n) * 1e6
        summary[f"wwn_epoch{epoch}_iterations_per_s"] = its
        summary[f"wwn_epoch{epoch}_ratio_to_matvec"] = us_it / matvec_us
        rows.append([f"WWN partial_fit, epoch {epoch}", f"{t:.2f}", f"{n / t:.0f}", f"{its:.0f}",
                     f"{us_it:.1f}", f"{us_it / matvec_us:.2f}"])
    rows.append(["NumPy W @ x, W (1200, 441) (the limit)", f"{s['W @ x']:.3f}", "", f"{1e6 / matvec_us:.0f}",
                 f"{matvec_us:.1f}", "1.00"])
    print_table(["training", "s / call", "presentations/s", "iterations/s", "us/iteration", "ratio to W @ x"], rows)
    if "cnn epoch 1" in s:
        print()
        print_table(
            ["training", "s / call", "presentations/s", "WWN / CNN time"],
            [[f"CNN train_epoch, epoch {e}", f"{s[f'cnn epoch {e}']:.2f}", f"{n / s[f'cnn epoch {e}']:.0f}",
              f"{s[f'wwn epoch {e}'] / s[f'cnn epoch {e}']:.2f}"] for e in (1, 2)],
        )
    print()
    rows = [["WWN predict (free viewing)", f"{s['wwn predict']:.3f}", f"{n_test / s['wwn predict']:.0f}", ""],
            ["WWN predict, it_search=1", f"{s['wwn predict, no search']:.3f}",
             f"{n_test / s['wwn predict, no search']:.0f}", ""]]
    summary["wwn_test_images_per_s"] = n_test / s["wwn predict"]
    summary["wwn_test_images_per_s_no_search"] = n_test / s["wwn predict, no search"]
    if "cnn predict" in s:
        summary["cnn_test_images_per_s"] = n_test / s["cnn predict"]
        rows.append(["CNN predict", f"{s['cnn predict']:.3f}", f"{n_test / s['cnn predict']:.0f}",
                     f"{s['wwn predict'] / s['cnn predict']:.2f}"])
    print_table(["batched test", "s / 2000 images" if n_test == 2000 else f"s / {n_test} images",
                 "images/s", "WWN / CNN time"], rows)

    print(f"\nFull runs: {config.epochs} epochs of 2 000 stimuli, each followed by a test on 2 000 held-out images "
          "(WWN: 3 modes, CNN: free viewing); same stimuli for both")
    w = full["wwn"]
    header = ["", "WWN", "CNN", "WWN / CNN"]
    c = full.get("cnn")

    def row(label, wv, cv, fmt, ratio=True):
        return [label, fmt.format(wv), "" if c is None else fmt.format(cv),
                "" if c is None or not ratio or cv == 0 else f"{wv / cv:.2f}"]

    early = []
    if w["epoch_3"]["epoch"] != w["last"]["epoch"]:
        early = [
            row(f"free recognition, epoch {w['epoch_3']['epoch']}", w["epoch_3"]["free"]["recognition"],
                c and c["epoch_3"]["free"]["recognition"], "{:.4f}"),
            row(f"free position error px, epoch {w['epoch_3']['epoch']}", w["epoch_3"]["free"]["position_error_px"],
                c and c["epoch_3"]["free"]["position_error_px"], "{:.3f}"),
        ]
    rows = [
        row("wall seconds (train + tests + stimuli)", w["wall_seconds"], c and c["wall_seconds"], "{:.1f}"),
        row("training seconds", w["train_seconds"], c and c["train_seconds"], "{:.1f}"),
        row("test seconds", w["test_seconds"], c and c["test_seconds"], "{:.1f}"),
        row("parameters", mic["n_parameters"]["wwn"], c and c["n_parameters"], "{:d}"),
        *early,
        row(f"free recognition, epoch {w['last']['epoch']}", w["last"]["free"]["recognition"],
            c and c["last"]["free"]["recognition"], "{:.4f}"),
        row(f"free position error px, epoch {w['last']['epoch']}", w["last"]["free"]["position_error_px"],
            c and c["last"]["free"]["position_error_px"], "{:.3f}"),
        [f"position given recognition, epoch {w['last']['epoch']}", f"{w['last']['position_given']['recognition']:.4f}", "", ""],
        [f"type given position error px, epoch {w['last']['epoch']}",
         f"{w['last']['type_given']['position_error_px']:.3f}", "", ""],
    ]
    print_table(header, rows)
    if c is None:
        print("(CNN skipped: torch is not installed; pip install -e \".[torch]\")")

    its = summary["wwn_epoch2_iterations_per_s"]
    print("\nTargets (issue 3)")
    checks = [
        ["training iterations/s (epoch 1 / epoch 2)", f">= {TARGETS['train_iterations_per_s']:.0f}",
         f"{summary['wwn_epoch1_iterations_per_s']:.0f} / {its:.0f}",
         "yes" if min(its, summary["wwn_epoch1_iterations_per_s"]) >= TARGETS["train_iterations_per_s"] else "NO"],
        ["batched test images/s", f">= {TARGETS['test_images_per_s']:.0f}", f"{summary['wwn_test_images_per_s']:.0f}",
         "yes" if summary["wwn_test_images_per_s"] >= TARGETS["test_images_per_s"] else "NO"],
        [f"{config.epochs} epochs with per-epoch tests, s", "< 120 (30 epochs)", f"{w['wall_seconds']:.1f}",
         ("yes" if w["wall_seconds"] < TARGETS["epochs_seconds"] else "NO") if config.epochs == 30 else "n/a"],
    ]
    print_table(["target", "wanted", "measured", "met"], checks)
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke run: 2 epochs, 400-stimulus calls)")
    parser.add_argument("--epochs", type=int, help="epochs of the full runs (default 30, --quick 2)")
    parser.add_argument("--repeats", type=int, help="timed rounds of the micro-measurements (default 3)")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = parser.parse_args()
    config = QUICK if args.quick else Config()
    if args.epochs is not None:
        config = replace(config, epochs=args.epochs)
    if args.repeats is not None:
        config = replace(config, repeats=args.repeats)
    if torch is not None:
        torch.set_num_threads(1)

    with threadpool_limits(limits=1):
        info = machine()
        if torch is not None:
            info["torch"] = f"{torch.__version__} ({torch.get_num_threads()} thread)"
        try:
            info["load average"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
        except OSError:  # pragma: no cover
            pass
        print("machine:", ", ".join(f"{key} {value}" for key, value in info.items()))
        print("BLAS (threadpoolctl):")
        blas = blas_summary()
        for line in blas:
            print("  " + line)
        print("config:", asdict(config), "\n")
        start = time.perf_counter()
        mic = micro(config)
        full = full_runs(config)
        summary = report(config, mic, full)
        print(f"\nbenchmark wall time {time.perf_counter() - start:.0f} s; load average at the end: "
              + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"machine": info, "blas": blas, "config": asdict(config), "micro": mic, "full": full,
                       "summary": summary}, file, indent=2, default=float)


if __name__ == "__main__":
    main()

"""InPlaceLayer throughput at Where-What-Network scale, against NumPy's own products.

A layer of 1200 neurons (grid 20 x 20 x 3) with 441 inputs (a 21 x 21 image)
learns online with ``layer.update(X)``: per sample, pre-response, top-k
competition, Hebbian update of the firing neurons. Its practical limit is
the one matrix-vector product every sample needs, ``W @ x`` with W
(1200, 441), timed in a Python loop over the same samples. Cases:

(a) shared input (N, 441), k = 1, no neighbourhood;
(b) as (a) with the neighbourhood (3, 3, 1);
(c) as (a) with a top-down input (n_top = 25, alpha = 0.25);
(d) local receptive fields (N, 1200, 441): each neuron its own window.
    The product of the same size is then a row-wise dot,
    ``einsum("nd,nd->n", W, x)``, reported next to ``W @ x``.

Batched responses without learning, ``layer.respond(X)``, are compared with
one matmul ``X @ W.T`` (for (d), ``einsum("snd,nd->sn", X, W)``).

Inputs are 21 x 21 natural-image patches (``cortexdev.data.sample_patches``);
the top-down input is a one-hot 5 x 5 "where" motor.

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_layer.py [--quick] [--json PATH]
"""

import os

# Before numpy is imported: BLAS reads its thread count once, when it loads.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
from dataclasses import asdict, dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from _harness import blas_summary, interleaved_medians, machine, print_table
from cortexdev.data import natural_images, sample_patches
from cortexdev.layers import InPlaceLayer


@dataclass(frozen=True)
class Config:
    """Sizes of one benchmark run."""

    grid: tuple[int, int, int] = (20, 20, 3)
    """Neuron grid (1200 neurons, as the Where-What Network's V2)."""
    patch_size: int = 21
    """Side of the input image; n_inputs = patch_size**2 = 441."""
    n_top: int = 25
    """Length of the top-down input of case (c)."""
    alpha: float = 0.25
    """Top-down weight of case (c)."""
    n_shared: int = 5_000
    """Samples of the shared-input cases (a)-(c)."""
    n_local: int = 200
    """Samples of the local-input case (d); each holds 1200 x 441 values."""
    repeats: int = 5
    """Timed rounds (every measurement once each); the median is reported. One untimed round comes first."""
    seed: int = 0
    """Seed of the patch positions, the motor and the layers' initial weights."""


QUICK = Config(n_shared=500, n_local=20, repeats=3)


def matvec_loop(W, X):
    """One ``W @ x`` per sample: the product an online layer cannot avoid, looped as the layer loops."""
    for x in X:
        W @ x


def rowwise_dot_loop(W, X):
    """One row-wise dot per sample, neuron i with its own window x[i]: the product of local inputs."""
    for x in X:
        np.einsum("nd,nd->n", W, x)


def cases(config: Config, rng: np.random.Generator):
    """(name, layer parameters, X, Z) of cases (a)-(d)."""
    images = natural_images("train")
    n_neurons = int(np.prod(config.grid))
    n_inputs = config.patch_size**2
    shared = sample_patches(images, config.n_shared, config.patch_size, rng=rng)
    local = sample_patches(images, config.n_local * n_neurons, config.patch_size, rng=rng)
    local = local.reshape(config.n_local, n_neurons, n_inputs)
    motor = np.eye(config.n_top)[rng.integers(config.n_top, size=config.n_shared)]
    base = {"grid": config.grid, "n_inputs": n_inputs, "k": 1, "random_state": config.seed}
    return [
        ("(a) shared, k=1", base, shared, None),
        ("(b) shared, neighbourhood (3,3,1)", {**base, "neighbourhood": (3, 3, 1)}, shared, None),
        (
            f"(c) shared, top-down n_top={config.n_top} alpha={config.alpha}",
            {**base, "n_top": config.n_top, "alpha": config.alpha},
            shared,
            motor,
        ),
        ("(d) local receptive fields", base, local, None),
    ]


def run(config: Config) -> tuple[list[dict], list[dict]]:
    rng = np.random.default_rng(config.seed)
    learning, responding = [], []
    for name, params, X, Z in cases(config, rng):
        n = len(X)
        W = InPlaceLayer(**params).initialize().bottom_up_

        def fresh_layer():
            return InPlaceLayer(**params).initialize()

        def nothing():
            return None

        jobs = {
            "update": (fresh_layer, lambda layer: layer.update(X, Z)),
            "respond": (fresh_layer, lambda layer: layer.respond(X, Z)),
        }
        if X.ndim == 2:
            online, batched = ["W @ x"], "X @ W.T"
            jobs["W @ x"] = (nothing, lambda _: matvec_loop(W, X))
            jobs["X @ W.T"] = (nothing, lambda _: X @ W.T)
        else:
            online, batched = ["einsum nd,nd->n", "W @ x"], "einsum snd,nd->sn"
            jobs["einsum nd,nd->n"] = (nothing, lambda _: rowwise_dot_loop(W, X))
            jobs["W @ x"] = (nothing, lambda _: matvec_loop(W, X[:, 0]))
            jobs["einsum snd,nd->sn"] = (nothing, lambda _: np.einsum("snd,nd->sn", X, W))
        seconds, _ = interleaved_medians(jobs, config.repeats)
        for baseline in online:
            learning.append(
                {
                    "case": name, "n_samples": n, "update_us_per_sample": seconds["update"] / n * 1e6,
                    "samples_per_s": n / seconds["update"], "baseline": baseline,
                    "baseline_us_per_sample": seconds[baseline] / n * 1e6,
                    "ratio": seconds["update"] / seconds[baseline],
                }
            )
        responding.append(
            {
                "case": name, "n_samples": n, "respond_us_per_sample": seconds["respond"] / n * 1e6,
                "baseline": batched, "baseline_us_per_sample": seconds[batched] / n * 1e6,
                "ratio": seconds["respond"] / seconds[batched],
            }
        )
    return learning, responding


def report(learning: list[dict], responding: list[dict]) -> None:
    print("Online learning, layer.update(X[, Z]), one sample at a time; ratio = update / baseline (1 = the limit)")
    print_table(
        ["case", "N", "update us/sample", "samples/s", "baseline", "baseline us/sample", "ratio"],
        [
            [r["case"], r["n_samples"], f"{r['update_us_per_sample']:.1f}", f"{r['samples_per_s']:.0f}",
             r["baseline"], f"{r['baseline_us_per_sample']:.1f}", f"{r['ratio']:.2f}"]
            for r in learning
        ],
    )
    print("\nBatched response, layer.respond(X[, Z]), no learning; ratio = respond / baseline")
    print_table(
        ["case", "N", "respond us/sample", "baseline", "baseline us/sample", "ratio"],
        [
            [r["case"], r["n_samples"], f"{r['respond_us_per_sample']:.2f}", r["baseline"],
             f"{r['baseline_us_per_sample']:.2f}", f"{r['ratio']:.2f}"]
            for r in responding
        ],
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke run, < 30 s)")
    parser.add_argument("--json", metavar="PATH", help="also write the numbers to this JSON file")
    args = parser.parse_args()
    config = QUICK if args.quick else Config()

    with threadpool_limits(limits=1):
        info = machine()
        print("machine:", ", ".join(f"{key} {value}" for key, value in info.items()))
        print("BLAS (threadpoolctl):")
        blas = blas_summary()
        for line in blas:
            print("  " + line)
        print("config:", asdict(config), "\n")
        learning, responding = run(config)
    report(learning, responding)
    if args.json:
        with open(args.json, "w") as file:
            json.dump(
                {"machine": info, "blas": blas, "config": asdict(config), "update": learning, "respond": responding},
                file, indent=2,
            )


if __name__ == "__main__":
    main()

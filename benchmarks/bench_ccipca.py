"""CCIPCA against scikit-learn's IncrementalPCA on the same sample stream.

Both learn the top-k principal subspace from a stream of n samples. CCIPCA
(``cortexdev.decomposition.CCIPCA``) updates once per sample inside one
compiled loop; IncrementalPCA updates once per batch with an SVD of
(k + batch) x d. For each data set and k the script reports the time per
sample, the ratio to ``CCIPCA.fit``, and the accuracy of each method against
``numpy.linalg.eigh`` of the stream's sample covariance: the mean |cosine|
of component i with eigenvector i, and the largest principal angle between
the two k-dimensional subspaces (``scipy.linalg.subspace_angles``).
IncrementalPCA runs with batches of 2k (the per-sample regime) and of 500,
and once more with 3k components of which the first k are scored.

Data: a known spectrum (random orthogonal basis, eigenvalues 40 * 0.7**i, a
mean offset) at d = 256 and d = 64, and 16x16 natural-image patches
(``cortexdev.data.sample_patches``, d = 256).

Run from the repository root::

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_ccipca.py [--quick] [--json PATH]
"""

import os

# Before numpy is imported: BLAS reads its thread count once, when it loads.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
from dataclasses import asdict, dataclass

import numpy as np
import scipy
import scipy.linalg
from sklearn.decomposition import IncrementalPCA
from threadpoolctl import threadpool_limits

from _harness import blas_summary, interleaved_medians, machine, print_table
from cortexdev.data import natural_images, sample_patches
from cortexdev.decomposition import CCIPCA


@dataclass(frozen=True)
class Config:
    """Sizes of one benchmark run."""

    n_samples: int = 20_000
    """Length of the stream every method sees, per data set."""
    dims: tuple[int, ...] = (256, 64)
    """Input dimensions of the known-spectrum data sets."""
    ks: tuple[int, ...] = (5, 10)
    """Numbers of components learned."""
    large_batch: int = 500
    """IncrementalPCA batch of the batched regime; the per-sample regime uses 2 * k."""
    patch_size: int = 16
    """Side of the natural-image patches (d = patch_size**2)."""
    repeats: int = 5
    """Timed rounds (every method once each); the median is reported. One untimed round comes first."""
    seed: int = 0
    """Seed of the synthetic data and of the patch positions."""


QUICK = Config(n_samples=3_000, repeats=3)


def known_spectrum(n_samples: int, d: int, rng: np.random.Generator) -> np.ndarray:
    """Gaussian samples with covariance Q diag(40 * 0.7**i) Q^T around a non-zero mean."""
    basis, _ = np.linalg.qr(rng.standard_normal((d, d)))
    eigenvalues = 40.0 * 0.7 ** np.arange(d)
    mean = 10.0 + rng.standard_normal(d)
    return mean + (rng.standard_normal((n_samples, d)) * np.sqrt(eigenvalues)) @ basis.T


def top_eigenvectors(X: np.ndarray, k: int) -> tuple[np.ndarray, float]:
    """The k leading eigenvectors (d, k) of the sample covariance, and the eigen-gap lambda_k / lambda_k+1.

    A gap near 1 means the k-th and (k+1)-th directions are nearly
    interchangeable, so any estimate of the top-k subspace is ill-conditioned.
    """
    values, vectors = np.linalg.eigh(np.cov(X, rowvar=False))
    values, vectors = values[::-1], vectors[:, ::-1]
    return vectors[:, :k], float(values[k - 1] / values[k])


def accuracy(components: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(mean |cos(component i, eigenvector i)|, largest principal angle in degrees)."""
    unit = components / np.linalg.norm(components, axis=1, keepdims=True)
    cosines = np.abs(np.sum(unit * reference.T, axis=1))
    angles = scipy.linalg.subspace_angles(unit.T, reference)
    return float(cosines.mean()), float(np.degrees(angles.max()))


def stream(model, X: np.ndarray, chunk: int):
    """``model.partial_fit`` on consecutive chunks of X, in order."""
    for start in range(0, len(X), chunk):
        model.partial_fit(X[start : start + chunk])
    return model


def methods(X: np.ndarray, k: int, large_batch: int) -> dict:
    """label -> (new estimator, learn(estimator) from X) of every method; the first is the reference time.

    Every method is scored on its first k components.
    """
    small = 2 * k
    return {
        "CCIPCA fit(X)": (lambda: CCIPCA(n_components=k), lambda model: model.fit(X)),
        f"CCIPCA partial_fit, chunks of {small}": (
            lambda: CCIPCA(n_components=k),
            lambda model: stream(model, X, small),
        ),
        f"IncrementalPCA batch_size={small}": (
            lambda: IncrementalPCA(k, batch_size=small),
            lambda model: stream(model, X, small),
        ),
        f"IncrementalPCA batch_size={large_batch}": (
            lambda: IncrementalPCA(k, batch_size=large_batch),
            lambda model: stream(model, X, large_batch),
        ),
        # IncrementalPCA truncates to n_components after every batch; spare
        # components keep what the truncation would drop when lambda_k ~ lambda_k+1.
        f"IncrementalPCA batch_size={large_batch} n_components={3 * k}": (
            lambda: IncrementalPCA(3 * k, batch_size=large_batch),
            lambda model: stream(model, X, large_batch),
        ),
    }


def run(config: Config) -> list[dict]:
    rng = np.random.default_rng(config.seed)
    datasets = [(f"spectrum 40*0.7^i, d={d}", known_spectrum(config.n_samples, d, rng)) for d in config.dims]
    patches = sample_patches(natural_images("train"), config.n_samples, config.patch_size, rng=config.seed)
    datasets.append((f"natural patches {config.patch_size}x{config.patch_size}", patches))

    results = []
    for name, X in datasets:
        for k in config.ks:
            reference, gap = top_eigenvectors(X, k)
            jobs = methods(X, k, config.large_batch)
            seconds, models = interleaved_medians(jobs, config.repeats)
            base = seconds[next(iter(jobs))]
            for label in jobs:
                mean_cos, max_angle = accuracy(models[label].components_[:k], reference)
                results.append(
                    {
                        "data": name, "d": X.shape[1], "k": k, "eigengap": gap, "method": label,
                        "us_per_sample": seconds[label] / len(X) * 1e6, "ratio_to_ccipca_fit": seconds[label] / base,
                        "mean_abs_cos": mean_cos, "max_angle_deg": max_angle,
                    }
                )
    return results


def report(results: list[dict]) -> None:
    header = ["data", "k", "l_k/l_k+1", "method", "us/sample", "t / t(CCIPCA fit)", "mean|cos|", "max angle (deg)"]
    rows = [
        [r["data"], r["k"], f"{r['eigengap']:.3f}", r["method"], f"{r['us_per_sample']:.2f}",
         f"{r['ratio_to_ccipca_fit']:.2f}", f"{r['mean_abs_cos']:.4f}", f"{r['max_angle_deg']:.2f}"]
        for r in results
    ]
    print_table(header, rows)
    print("\nEvery method is scored on its first k components (n_components=3k: the spare ones are dropped).")
    print("Ratio IncrementalPCA time / CCIPCA fit time (> 1: CCIPCA is faster):")
    for r in results:
        if r["method"].startswith("IncrementalPCA"):
            print(f"  {r['data']}, k={r['k']}, {r['method']}: {r['ratio_to_ccipca_fit']:.2f}")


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
        results = run(config)
    report(results)
    if args.json:
        with open(args.json, "w") as file:
            json.dump({"machine": info, "blas": blas, "config": asdict(config), "results": results}, file, indent=2)


if __name__ == "__main__":
    main()

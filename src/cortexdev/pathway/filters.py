"""V1 filter development: whitening plus one in-place layer on natural patches (§4.5.1, Fig. 4.5).

Square patches are drawn from random places in natural photographs and
whitened with the PCA whitening matrix ``M = V D`` (Eq. 4.1-4.2: V the
principal components, D = diag(1/sqrt(lambda))). An :class:`InPlaceLayer`
of 512 neurons, top-1 and no top-down, then develops on the whitened stream:
each sample updates only the neuron with the largest cosine (Eq. 4.3), with
the neuron's own amnesic rate (Eq. 4.11). Neurons that won too rarely are
dropped as immature (the dissertation kept 431 of 512). The filters, de-
whitened for display with ``V D^-1`` (Eq. 4.4), are localised and oriented;
:func:`filter_statistics` measures that against a null of random filters.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from cortexdev._checks import MAX_COUNT, check_array, check_finite_scale, check_int, is_int
from cortexdev.data import sample_patches
from cortexdev.io import register
from cortexdev.layers import InPlaceLayer

__all__ = ["FilterBank", "develop_filters", "filter_statistics"]


@register
class FilterBank:
    """Developed V1 filters with the whitening they live in.

    Parameters
    ----------
    patch_size : int
        Side of the square receptive field (16 in the dissertation).
    remove_dc : bool
        Subtract each patch's own mean before whitening.

    Patches must be finite with every |value| <= 1e75 (``cortexdev._checks.MAX_MAGNITUDE``);
    a rejected :meth:`fit_whitening` changes nothing.

    Attributes
    ----------
    weights_ : ndarray (n_filters, n_components)
        Filters in whitened coordinates, oldest first (Fig. 4.5's order).
    ages_ : ndarray of int64 (n_filters,)
        Updates each filter received.
    mean_ : ndarray (patch_size**2,)
        Mean patch of the whitening sample.
    whitening_ : ndarray (n_components, patch_size**2)
        ``D V^T``: a centred patch p maps to ``whitening_ @ p``.
    dewhitening_ : ndarray (patch_size**2, n_components)
        ``V D^-1`` (Eq. 4.4): back to pixel space.
    """

    def __init__(self, patch_size: int = 16, remove_dc: bool = True):
        self.patch_size = patch_size
        self.remove_dc = remove_dc

    def get_params(self, deep: bool = False) -> dict:
        return {"patch_size": self.patch_size, "remove_dc": self.remove_dc}

    def _check_state(self) -> None:
        """ValueError unless the whitening and the filters fit ``patch_size`` and each other (:func:`cortexdev.io.load`).

        Checks: ``patch_size`` a positive int, ``remove_dc`` a bool; once
        whitened, ``mean_`` (p²,), ``whitening_`` (c, p²) with c >= 1 and
        ``dewhitening_`` (p², c); once developed, ``weights_`` (n_filters, c)
        with no zero row (a filter's cosine needs its norm) and ``ages_`` int64
        (n_filters,) >= 0. Every array is finite float64 but the ages.
        """
        d = check_int("patch_size", self.patch_size, low=1) ** 2
        if not isinstance(self.remove_dc, (bool, np.bool_)):
            raise ValueError(f"remove_dc must be a bool, got {self.remove_dc!r}")
        state = vars(self)
        whitening = [name for name in ("mean_", "whitening_", "dewhitening_") if name in state]
        filters = [name for name in ("weights_", "ages_") if name in state]
        if whitening and len(whitening) < 3 or filters and (len(filters) < 2 or not whitening):
            raise ValueError(f"the bank holds {', '.join(whitening + filters)}: the whitening needs mean_, whitening_ and "
                             "dewhitening_, the filters weights_ and ages_ beside them")
        if not whitening:
            return
        check_array("mean_", self.mean_, np.float64, (d,))
        c = len(check_array("whitening_", self.whitening_, np.float64, (None, d)))
        if c < 1:
            raise ValueError("whitening_ must keep at least one component, got 0")
        check_array("dewhitening_", self.dewhitening_, np.float64, (d, c))
        if filters:
            n = len(check_array("weights_", self.weights_, np.float64, (None, c)))
            if not np.all(np.any(self.weights_ != 0, axis=1)):
                raise ValueError("weights_ must have no all-zero filter (a cosine needs the filter's norm)")
            check_array("ages_", self.ages_, np.int64, (n,), low=0, high=MAX_COUNT)

    def _centre(self, patches) -> np.ndarray:
        patches = np.asarray(patches, dtype=np.float64)
        d = self.patch_size**2
        if patches.ndim != 2 or patches.shape[1] != d:
            raise ValueError(f"patches must have shape (n, {d}), got {patches.shape}")
        if not len(patches):
            raise ValueError("patches is an empty batch (0 patches)")
        if not np.all(np.isfinite(patches)):
            raise ValueError("patches contain NaN or infinity")
        check_finite_scale("patches", patches)
        if self.remove_dc:
            patches = patches - patches.mean(axis=1, keepdims=True)
        return patches

    def fit_whitening(self, patches, n_components=None, eps: float = 1e-10) -> "FilterBank":
        """PCA whitening from a sample of patches (Eq. 4.1).

        Keeps the ``n_components`` leading components (all whose eigenvalue
        exceeds ``eps`` times the largest when None; removing the DC leaves one
        eigenvalue at zero, which is dropped).
        """
        P = self._centre(patches)
        if len(P) < 2:
            raise ValueError(f"whitening needs at least 2 patches, got {len(P)}")
        mean = P.mean(axis=0)
        eigenvalues, V = np.linalg.eigh(np.cov(P - mean, rowvar=False))
        order = np.argsort(eigenvalues)[::-1]
        eigenvalues, V = eigenvalues[order], V[:, order]
        keep = int(np.sum(eigenvalues > eps * eigenvalues[0]))
        if n_components is not None:
            if not is_int(n_components) or not 1 <= n_components <= keep:
                raise ValueError(f"n_components must be an integer in [1, {keep}], got {n_components!r}")
            keep = int(n_components)
        scale = np.sqrt(eigenvalues[:keep])
        self.mean_ = mean
        self.whitening_ = (V[:, :keep] / scale).T
        self.dewhitening_ = V[:, :keep] * scale
        return self

    def whiten(self, patches) -> np.ndarray:
        """Whitened patches (n, n_components): ``whitening_ @ (p - mean_)`` (Eq. 4.2)."""
        return (self._centre(patches) - self.mean_) @ self.whitening_.T

    def pixel_filters(self) -> np.ndarray:
        """De-whitened filters, (n_filters, patch_size, patch_size) (Eq. 4.4)."""
        s = self.patch_size
        return (self.weights_ @ self.dewhitening_.T).reshape(-1, s, s)

    def receptive_fields(self) -> np.ndarray:
        """Pixel-space weights, (n_filters, patch_size, patch_size): ``w . whiten(p) = rf . (p - mean)``."""
        s = self.patch_size
        return (self.weights_ @ self.whitening_).reshape(-1, s, s)


def develop_filters(
    images: Sequence[np.ndarray],
    *,
    n_neurons: int = 512,
    patch_size: int = 16,
    n_samples: int = 200_000,
    n_whitening_samples: int = 50_000,
    n_components: int | None = None,
    min_updates: int = 20,
    n_keep: int | None = None,
    chunk: int = 10_000,
    random_state=0,
    progress: Callable[[int], None] | None = None,
) -> tuple[FilterBank, InPlaceLayer]:
    """Develop orientation-selective filters from natural images (§4.5.1).

    Parameters
    ----------
    images : sequence of 2-D arrays
        Grey natural photographs (e.g. ``cortexdev.data.natural_images("train")``).
    n_neurons : int
        Neurons developed (512 in the dissertation), as a 1 x n_neurons grid.
    patch_size : int
    n_samples : int
        Whitened patches presented, one at a time (the dissertation: 1 500 000).
    n_whitening_samples : int
        Patches used to estimate the whitening matrix.
    n_components : int or None
        Whitened dimensions kept (None: all but the DC).
    min_updates : int
        Neurons with at most this many updates are immature and dropped; the
        default is t1 = 20, the end of the amnesic schedule's first section,
        where §3.3.3 calls a neuron "immature".
    n_keep : int or None
        Keep at most this many mature neurons, the oldest (the dissertation
        kept 431 of 512); None keeps every mature neuron.
    chunk : int
        Patches drawn at a time (memory bound).
    random_state : int or Generator
        Seeds patch sampling and the layer's initial weights.
    progress : callable, optional
        Called with the number of samples presented after each chunk.

    Returns
    -------
    bank : FilterBank
        The mature filters, oldest first.
    layer : InPlaceLayer
        The whole developed layer, immature neurons included.
    """
    if not is_int(n_samples) or n_samples < 1:
        raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
    if not is_int(chunk) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    if n_keep is not None and (not is_int(n_keep) or n_keep < 1):
        raise ValueError(f"n_keep must be a positive integer or None, got {n_keep!r}")
    rng = np.random.default_rng(random_state)
    bank = FilterBank(patch_size=patch_size)
    bank.fit_whitening(sample_patches(images, n_whitening_samples, patch_size, rng=rng), n_components)
    layer = InPlaceLayer(
        grid=(1, n_neurons, 1),
        n_inputs=bank.whitening_.shape[0],
        k=1,
        random_state=rng.integers(2**63),
    )
    done = 0
    while done < n_samples:
        n = min(chunk, n_samples - done)
        layer.update(bank.whiten(sample_patches(images, n, patch_size, rng=rng)))
        done += n
        if progress is not None:
            progress(done)
    updates = layer.ages_ - 1
    mature = np.flatnonzero(updates > min_updates)
    mature = mature[np.argsort(-updates[mature], kind="stable")][:n_keep]
    bank.weights_ = layer.bottom_up_[mature].copy()
    bank.ages_ = updates[mature].copy()
    return bank, layer


def _orientation_energy(filters: np.ndarray):
    """Orientation selectivity index and preferred orientation from each filter's power spectrum."""
    n, h, w = filters.shape
    power = np.abs(np.fft.fft2(filters - filters.mean(axis=(1, 2), keepdims=True))) ** 2
    ky, kx = np.meshgrid(np.fft.fftfreq(h), np.fft.fftfreq(w), indexing="ij")
    theta = np.arctan2(ky, kx)
    phase = np.exp(2j * theta)  # orientation is defined modulo pi
    phase[0, 0] = 0.0
    resultant = np.tensordot(power, phase, axes=([1, 2], [0, 1]))
    total = power.reshape(n, -1).sum(axis=1)
    osi = np.abs(resultant) / np.where(total > 0, total, 1.0)
    # The wave vector's angle; the filter's bars run perpendicular to it.
    preferred = (np.degrees(np.angle(resultant) / 2.0) + 90.0) % 180.0
    return osi, preferred


def _spatial_spread(filters: np.ndarray) -> np.ndarray:
    """RMS radius (pixels) of each filter's energy around its energy centroid."""
    n, h, w = filters.shape
    energy = filters**2
    energy = energy / energy.reshape(n, -1).sum(axis=1)[:, None, None]
    rows, cols = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    r0 = np.tensordot(energy, rows, axes=([1, 2], [0, 1]))
    c0 = np.tensordot(energy, cols, axes=([1, 2], [0, 1]))
    d2 = (rows[None] - r0[:, None, None]) ** 2 + (cols[None] - c0[:, None, None]) ** 2
    return np.sqrt(np.sum(energy * d2, axis=(1, 2)))


def filter_statistics(bank: FilterBank, *, n_null: int = 2000, percentile: float = 95.0, random_state=0) -> dict:
    """Measure how oriented and how localised the filters are, against a null of random filters.

    Two views of each filter are measured: the de-whitened feature
    ``V D^-1 w`` (Eq. 4.4, what Fig. 4.5 shows) and the pixel-space receptive
    field ``(D V^T)^T w``, the weights the neuron applies to a raw patch.
    In each view a filter's orientation selectivity index is
    ``|sum P e^{2i theta}| / sum P`` over its Fourier power P (0: no preferred
    orientation; 1: a pure grating) and its spread is the RMS radius (pixels)
    of its energy around its centroid. The null is ``n_null`` standard normal
    vectors in the same whitened space, mapped the same way: they share the
    natural-image spectrum and nothing else. A filter has a clear preferred
    orientation when its index exceeds the null's ``percentile``-th
    percentile, and is localised when its spread is below the null's
    ``(100 - percentile)``-th percentile.
    """
    if len(getattr(bank, "weights_", ())) == 0:
        raise ValueError("the filter bank holds no mature filters")
    rng = np.random.default_rng(random_state)
    s = bank.patch_size
    null = rng.standard_normal((n_null, bank.whitening_.shape[0]))
    views = {"dewhitened": bank.dewhitening_.T, "receptive_field": bank.whitening_}
    result = {"n_filters": int(len(bank.weights_)), "null_percentile": percentile}
    for view, to_pixels in views.items():
        filters = (bank.weights_ @ to_pixels).reshape(-1, s, s)
        random_filters = (null @ to_pixels).reshape(-1, s, s)
        osi, preferred = _orientation_energy(filters)
        osi_null, _ = _orientation_energy(random_filters)
        spread, spread_null = _spatial_spread(filters), _spatial_spread(random_filters)
        osi_threshold = float(np.percentile(osi_null, percentile))
        spread_threshold = float(np.percentile(spread_null, 100.0 - percentile))
        oriented, localised = osi > osi_threshold, spread < spread_threshold
        histogram, _ = np.histogram(preferred[oriented], bins=6, range=(0.0, 180.0))
        result[view] = {
            "orientation_index_median": float(np.median(osi)),
            "orientation_index_null_median": float(np.median(osi_null)),
            "orientation_index_threshold": osi_threshold,
            "fraction_oriented": float(oriented.mean()),
            "spread_px_median": float(np.median(spread)),
            "spread_px_null_median": float(np.median(spread_null)),
            "spread_px_threshold": spread_threshold,
            "fraction_localised": float(localised.mean()),
            "fraction_oriented_and_localised": float((oriented & localised).mean()),
            "preferred_orientation_histogram_deg": {
                f"{a}-{a + 30}": int(c) for a, c in zip(range(0, 180, 30), histogram)
            },
        }
    return result

"""Layer 1 at the input's own scale: small V1 filters (simple cells) and their pooled responses (complex cells).

The dissertation's layer 1 (:class:`cortexdev.pathway.sparse.SparseCoder`)
codes a 56×56 window with 16×16 receptive fields staggered by 8 pixels: a
9-pixel stroke or a shirt's collar falls inside one field, and a shift of
two pixels moves it within the field, so the code of a 28×28 digit is barely
better than its pixels (docs/design-notes.md). This coder keeps §4.5.1's
development and changes the scale and the read-out:

1. **Simple cells.** ``n_filters`` filters of ``patch_size``² pixels
   (5×5: a stroke's width at 28×28) developed by :func:`develop_filters` from
   the bundled natural photographs, exactly as the 16×16 bank is (whitening,
   one top-1 in-place layer, Eq. 4.1-4.3, 4.11). Each responds at every
   position of the image with the cosine between its receptive field
   (``FilterBank.receptive_fields``, so ``w . whiten(p) = rf . (p - mean)``)
   and the patch, with the patch's DC removed (contrast normalisation; a
   uniform patch gives 0).
2. **Competition among the filters at a position** ("triangle" code, Coates,
   Lee & Ng, AISTATS 2011): a filter fires by how much its response exceeds
   the mean response of all filters there, ``max(0, r_f - mean_g r_g)``;
   about half the filters are silent at each position.
3. **Complex cells.** The firing is summed over a ``grid`` × ``grid`` array
   of equal cells tiling the image (cells scale with the image: 4×4 pixels of
   the 24×24 response map of a 28×28 image), so that a small shift of a
   stroke keeps most of its code: ``grid² × n_filters`` features, all >= 0.

The code is a fixed function of the window: nothing here is learned from the
data, so a stream is coded sample by sample, and ``fit`` only checks the
parameters.

    S[c, f] = sum over positions q in cell c of max(0, cos(rf_f, p_q) - mean_g cos(rf_g, p_q))

with ``p_q`` the DC-removed patch at q. A window with no contrast (blank or
uniform) codes to zero, which the pathway treats as silence.
"""

from __future__ import annotations

import copy
import functools

import numpy as np
from numba import njit
from sklearn.base import BaseEstimator, TransformerMixin

from cortexdev._checks import check_square_images, is_int
from cortexdev.io import register
from cortexdev.pathway.filters import FilterBank, develop_filters

__all__ = ["CONTRAST_FLOOR", "PooledCoder", "code_from_map", "gather_patches", "pooled_code", "small_filter_bank", "v1_map"]

CONTRAST_FLOOR = 0.01
"""A patch's squared contrast is floored at this fraction of the window's mean patch contrast: patches
much flatter than the window's typical one respond weakly, instead of having their noise blown up to unit
length; relative, so that the code does not depend on the images' brightness scale."""


_FLAT = 1e-20
"""A patch's contrast energy below this (the image scaled to peak 1) is rounding: the patch is flat."""


@functools.lru_cache(maxsize=4)
def small_filter_bank(patch_size: int = 5, n_filters: int = 32, n_samples: int = 200_000,
                      random_state: int = 0) -> FilterBank:
    """``n_filters`` filters of ``patch_size``² pixels developed from the training photographs (§4.5.1).

    Developed on first use (about 3 s for 5×5 on one core) and kept for the
    rest of the process; every filter is kept (each wins thousands of the
    200 000 patches).
    """
    from cortexdev.data import natural_images

    bank, _ = develop_filters(natural_images("train"), n_neurons=n_filters, patch_size=patch_size,
                              n_samples=n_samples, min_updates=0, random_state=random_state)
    return bank


@register
class PooledCoder(TransformerMixin, BaseEstimator):
    """Pooled responses of small V1 filters (module docstring): ``grid² × n_filters`` features of a square image.

    Parameters
    ----------
    filter_bank : FilterBank or None
        Developed filters (:func:`develop_filters`); None uses
        :func:`small_filter_bank` (32 filters of 5×5).
    grid : int, default 6
        Pooling cells per side; the image's response map is cut into
        ``grid`` × ``grid`` near-equal cells (fewer where the map is smaller).
    window_size : int, default 28
        Side of the square image; at least the filters' patch size.

    Images must be finite with every |value| <= 1e75
    (``cortexdev._checks.MAX_MAGNITUDE``).

    Examples
    --------
    >>> import numpy as np
    >>> coder = PooledCoder(window_size=28)
    >>> coder.transform(np.zeros((2, 784))).shape
    (2, 1152)
    """

    def __init__(self, filter_bank=None, grid=6, window_size=28):
        self.filter_bank = filter_bank
        self.grid = grid
        self.window_size = window_size

    def __sklearn_clone__(self):
        # The bank's learned filters are a parameter here (as in SparseCoder).
        return copy.deepcopy(self)

    @property
    def bank(self) -> FilterBank:
        return small_filter_bank() if self.filter_bank is None else self.filter_bank

    def _check_integers(self) -> None:
        for name in ("grid", "window_size"):
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")

    def _check_params(self) -> FilterBank:
        self._check_integers()
        bank = self.bank
        if not isinstance(bank, FilterBank) or not hasattr(bank, "weights_"):
            raise TypeError(f"filter_bank must be a developed FilterBank (see develop_filters), got {type(bank).__name__}")
        if bank.patch_size > self.window_size:
            raise ValueError(f"the filters' patch ({bank.patch_size}) is larger than the image ({self.window_size})")
        return bank

    @property
    def cells_per_side(self) -> int:
        """Pooling cells per side: ``grid``, or the response map's side where that is smaller."""
        return min(int(self.grid), self.window_size - self.bank.patch_size + 1)

    @property
    def n_features_out(self) -> int:
        """Length of an image's code: cells_per_side² × n_filters."""
        return self.cells_per_side ** 2 * len(self.bank.weights_)

    def fit(self, X=None, y=None):
        """Check the parameters; the filters were developed beforehand."""
        self._check_params()
        return self

    def kernel_arguments(self) -> tuple[np.ndarray, int, np.ndarray, int, float]:
        """What :func:`pooled_code` codes this coder's images with, after ``X``: (fields, patch, cell_of, cells
        per side, contrast floor); fields are the filters' receptive fields, DC-free and of unit length,
        (patch_size², n_filters) C-contiguous, and ``cell_of`` maps a response-map row to its pooling cell."""
        bank = self._check_params()
        fields = bank.receptive_fields().reshape(len(bank.weights_), -1)
        fields = fields - fields.mean(axis=1, keepdims=True)
        fields = np.ascontiguousarray((fields / np.linalg.norm(fields, axis=1, keepdims=True)).T)
        side = self.window_size - bank.patch_size + 1
        cell_of = np.zeros(side, dtype=np.int64)
        for cell, part in enumerate(np.array_split(np.arange(side), self.cells_per_side)):
            cell_of[part] = cell
        return fields, int(bank.patch_size), cell_of, int(self.cells_per_side), float(CONTRAST_FLOOR)

    def transform(self, X) -> np.ndarray:
        """Codes (n, cells_per_side² × n_filters) of images (n, side, side) or (n, side²), in chunks."""
        self._check_params()
        X = check_square_images("images", X, self.window_size)
        fields, p, cell_of, cells, contrast = self.kernel_arguments()
        peak = np.max(np.abs(X), axis=(1, 2), keepdims=True)
        X = np.divide(X, peak, out=np.zeros_like(X), where=peak > 0)  # scale-free; keeps the squares in range
        out = np.zeros((len(X), cells ** 2 * fields.shape[1]))
        pooled_code(np.ascontiguousarray(X), fields, p, cell_of, cells, contrast, out)
        return out

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid (:func:`cortexdev.io.load`; the coder learns nothing).

        With a filter bank: :meth:`_check_params`; with None, the integers
        alone, so that loading does not develop the default bank.
        """
        if self.filter_bank is not None:
            self._check_params()
            return
        self._check_integers()

    def get_feature_names_out(self, input_features=None):
        n_filters = len(self.bank.weights_)
        cells = self.cells_per_side ** 2
        return np.array([f"cell{c}_filter{f}" for c in range(cells) for f in range(n_filters)], dtype=object)


@njit(cache=True)
def gather_patches(image, p, patches, energy):
    """Every ``p`` x ``p`` patch of a 2-D image, row by row: its pixels into ``patches`` (in that array's
    precision) and its contrast energy ``|patch - mean|²`` into ``energy`` (float64, two passes)."""
    cols = image.shape[1] - p + 1
    d = p * p
    for i in range(image.shape[0] - p + 1):
        for j in range(cols):
            q = i * cols + j
            mean = 0.0
            for a in range(p):
                for b in range(p):
                    v = image[i + a, j + b]
                    patches[q, a * p + b] = v
                    mean += v
            mean /= d
            e = 0.0
            for a in range(p):
                for b in range(p):
                    v = image[i + a, j + b] - mean
                    e += v * v
            energy[q] = e


@njit(cache=True)
def pooled_code(X, fields, p, cell_of, n_cells, contrast, out):
    """The module docstring's code of each image X[t] (scaled to peak 1) into out[t] (zero on entry).

    ``fields`` (p², n_filters) are DC-free unit receptive fields; ``cell_of``
    maps a response-map row (or column) to its pooling cell. Per position:
    the patch's contrast energy ``|p|² - (sum p)² / p²``, floored at
    ``contrast`` times the image's mean energy, normalises the responses.
    The filters' dot products with every patch of an image are one matrix
    product (BLAS), on the patches gathered row by row, in the precision of
    ``fields`` (float32 fields: float32 products, about 1e-7 relative; the
    contrast energies and the code are float64 either way).
    Compiled without bounds checks: the caller validates the shapes
    (:meth:`PooledCoder.transform` and the WWN's ``_v1_constants`` build them).
    """
    n, s = X.shape[0], X.shape[1]
    side = s - p + 1
    d, n_filters = p * p, fields.shape[1]
    m = side * side
    energy = np.empty(m)
    patches = np.empty((m, d), dtype=fields.dtype)
    dots = np.empty((m, n_filters), dtype=fields.dtype)
    for t in range(n):
        gather_patches(X[t], p, patches, energy)
        total = 0.0
        for q in range(m):
            if not energy[q] > _FLAT:  # rounding leaves a flat patch a trace of contrast (and an overflowed one NaN)
                energy[q] = 0.0
            total += energy[q]
        floor = contrast * total / m
        np.dot(patches, fields, dots)
        for i in range(side):
            for j in range(side):
                q = i * side + j
                if energy[q] == 0.0:
                    continue  # no contrast, no response
                inv = 1.0 / np.sqrt(energy[q] + floor)
                mean = 0.0
                for f in range(n_filters):
                    mean += dots[q, f]
                mean *= inv / n_filters
                cell = out[t, (cell_of[i] * n_cells + cell_of[j]) * n_filters :]
                for f in range(n_filters):  # branch-free, so that it vectorises
                    cell[f] += max(dots[q, f] * inv - mean, 0.0)


@njit(cache=True)
def v1_map(image, fields, p, patches, dots, energy):
    """V1 at every patch of a whole image, for the codes of many of its windows (:func:`code_from_map`).

    ``fields`` is (p * p, F + 1): the DC-free V1 fields and, last, their
    mean, so that one matrix product (in their precision) gives each patch's
    dot products ``d`` and their mean. ``dots`` (patches, F + 1) receives the
    triangle responses ``max(0, d_f - mean_g d_g)`` in its first F columns,
    ``energy`` each patch's contrast energy ``|p - mean p|^2``, both of the
    image as it is: a window's code (:func:`code_from_map`) normalises them
    as :func:`cortexdev.wwn.kernels.attended_code` does the window scaled to
    peak 1, and the scale cancels. ``patches`` is the (patches, p * p) gather
    buffer (:func:`gather_patches`).
    """
    gather_patches(image, p, patches, energy)
    np.dot(patches, fields, dots)
    n_filters = dots.shape[1] - 1
    for q in range(dots.shape[0]):
        m = dots[q, n_filters]
        for f in range(n_filters):  # branch-free, so that it vectorises
            dots[q, f] = max(dots[q, f] - m, 0.0)


@njit(cache=True)
def code_from_map(image, dots, energy, r, c, size, v1, out):
    """:func:`cortexdev.wwn.kernels.attended_code` of the window at (r, c), from the image's :func:`v1_map`.

    ``dots`` and ``energy`` are the map's (the last column of ``dots`` is
    unused here); ``v1`` the constants of :meth:`PooledCoder.kernel_arguments`.

    The same code to the rounding of the products: a patch flat in the window
    scaled to peak 1 (energy below ``_FLAT``) is silent, the contrast floor is
    the window's own, and each patch's triangle responses are divided by the
    square root of its energy plus the floor, then summed over the cells.
    """
    fields, p, cell_of, n_cells, contrast = v1
    out[:] = 0.0
    peak = 0.0
    for a in range(size):
        for b in range(size):
            peak = max(peak, abs(image[r + a, c + b]))
    if peak == 0.0:
        return
    flat = _FLAT * peak * peak
    side, cols = size - p + 1, image.shape[1] - p + 1
    total = 0.0
    for i in range(side):
        for j in range(side):
            e = energy[(r + i) * cols + c + j]
            if e > flat:
                total += e
    floor = contrast * total / (side * side)
    n_filters = dots.shape[1] - 1
    for i in range(side):
        for j in range(side):
            q = (r + i) * cols + c + j
            e = energy[q]
            if not e > flat:  # as pooled_code: flat (or not a number) is silent
                continue
            inv = 1.0 / np.sqrt(e + floor)
            base = (cell_of[i] * n_cells + cell_of[j]) * n_filters
            for f in range(n_filters):
                out[0, base + f] += inv * dots[q, f]
    norm = np.sqrt(np.dot(out[0], out[0]))
    if norm > 0.0:
        out[0] /= norm

"""Layer 1: sparse coding of a window over staggered receptive fields (§4.5.2, Fig. 4.6).

The developed V1 filters w_i (i = 1..431) are copied to 36 neural columns.
Column j sees the 16×16 receptive field r_j of a 56×56 window; the fields are
staggered by 8 pixels in both directions (6 × 6 = 36 fields). Each column
codes its field by the cosine of every filter with it (Eq. 4.5),

    s_ij = w_i . r_j / (|w_i| |r_j|),

and keeps only its top-k responses (Eq. 4.6; k = 91 of 431 in the
dissertation), setting the rest to zero. The code of a window is the 36
columns side by side, 36 × 431 = 15 516 values (column j's filter i at index
``j * n_filters + i``).

The filters live in the whitened space they developed in (§4.5.1), so r_j is
whitened first: DC removed, the bank's mean subtracted, multiplied by the
whitening matrix. A receptive field with no contrast (the uniform grey that
pads a small window, §4.4) has no direction, and its column stays silent.
"""

from __future__ import annotations

import copy
import functools

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from sklearn.base import BaseEstimator, TransformerMixin

from cortexdev._checks import check_int, check_square_images, is_int
from cortexdev.io import register
from cortexdev.pathway.filters import FilterBank, develop_filters

__all__ = ["SparseCoder", "default_filter_bank"]

_CONTRAST_EPS = 1e-6
_FLOAT32_SAFE = 1e6
"""Largest window value coded in float32: squared whitened values stay in range for whitening gains up to 1e12."""


@functools.lru_cache(maxsize=4)
def default_filter_bank(n_samples: int = 1_500_000, random_state: int = 0) -> FilterBank:
    """The dissertation's bank: 512 neurons on 16×16 whitened patches of the training photographs, 431 kept.

    Developed on first use (about 45 s for 1.5 M samples on one core) and kept
    for the rest of the process.
    """
    from cortexdev.data import natural_images

    bank, _ = develop_filters(natural_images("train"), n_keep=431, n_samples=n_samples, random_state=random_state)
    return bank


@register
class SparseCoder(TransformerMixin, BaseEstimator):
    """Sparse code of 56×56 windows by staggered columns of V1 filters (Eq. 4.5-4.6).

    Parameters
    ----------
    filter_bank : FilterBank or None
        Developed filters with their whitening (:func:`develop_filters`);
        None uses :func:`default_filter_bank`.
    k : int, default 91
        Responses kept per column (top-k); must not exceed the number of filters.
    window_size : int, default 56
        Side of the square window image.
    stagger : int, default 8
        Distance between neighbouring receptive fields (pixels).

    The receptive field side is the bank's ``patch_size``. The coder learns
    nothing; ``fit`` only checks its parameters. Windows must be finite with
    every |value| <= 1e75 (``cortexdev._checks.MAX_MAGNITUDE``).

    Examples
    --------
    >>> coder = SparseCoder(bank, k=91)  # doctest: +SKIP
    >>> coder.transform(windows).shape  # doctest: +SKIP
    (10, 15516)
    """

    def __init__(self, filter_bank=None, k=91, window_size=56, stagger=8):
        self.filter_bank = filter_bank
        self.k = k
        self.window_size = window_size
        self.stagger = stagger

    def __sklearn_clone__(self):
        # The bank's learned filters are a parameter here; sklearn's clone would
        # rebuild the bank from its hyperparameters and lose them.
        return copy.deepcopy(self)

    @property
    def bank(self) -> FilterBank:
        return default_filter_bank() if self.filter_bank is None else self.filter_bank

    @property
    def n_columns(self) -> int:
        """Number of receptive fields (neural columns): 36 for 56, 16 and 8."""
        return self._fields_per_side() ** 2

    @property
    def n_features_out(self) -> int:
        """Length of a window's code: n_columns × n_filters."""
        return self.n_columns * len(self.bank.weights_)

    def _fields_per_side(self) -> int:
        return (self.window_size - self.bank.patch_size) // self.stagger + 1

    def _check_params(self) -> FilterBank:
        bank = self.bank
        if not isinstance(bank, FilterBank) or not hasattr(bank, "weights_"):
            raise TypeError(f"filter_bank must be a developed FilterBank (see develop_filters), got {type(bank).__name__}")
        for name in ("window_size", "stagger", "k"):
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.k > len(bank.weights_):
            raise ValueError(f"k={self.k} exceeds the number of filters ({len(bank.weights_)})")
        if bank.patch_size > self.window_size:
            raise ValueError(f"receptive field {bank.patch_size} is larger than the window {self.window_size}")
        return bank

    def fit(self, X=None, y=None):
        """Check the parameters; the filters were developed beforehand."""
        self._check_params()
        return self

    def receptive_fields(self, X) -> np.ndarray:
        """The receptive fields of each window, (n, n_columns, patch_size**2), row-major over the 6×6 columns."""
        bank = self._check_params()
        X = check_square_images("windows", X, self.window_size)
        p, s = bank.patch_size, self.stagger
        fields = sliding_window_view(X, (p, p), axis=(1, 2))[:, ::s, ::s]
        return fields.reshape(len(X), -1, p * p)

    def transform(self, X) -> np.ndarray:
        """Sparse codes (n, n_columns × n_filters) of windows (n, 56, 56) or (n, 3136), batched."""
        bank = self._check_params()
        fields = self.receptive_fields(X)
        n, n_columns, d = fields.shape
        # float32 halves the cost of the two products, which dominate testing time;
        # cosines need no more precision than that. Windows whose whitened squares
        # could pass float32's range (3.4e38) are coded in float64.
        P = fields.reshape(-1, d)
        dtype = np.float32 if np.max(np.abs(P)) <= _FLOAT32_SAFE else np.float64
        P = P.astype(dtype)
        if bank.remove_dc:
            P -= P.mean(axis=1, keepdims=True)
        contrast = np.einsum("ij,ij->i", P, P) > _CONTRAST_EPS
        white = (P - bank.mean_.astype(dtype)) @ bank.whitening_.T.astype(dtype)
        norms = np.linalg.norm(white, axis=1, keepdims=True)
        filters = bank.weights_ / np.linalg.norm(bank.weights_, axis=1, keepdims=True)
        S = (white / np.maximum(norms, np.finfo(dtype).tiny)) @ filters.T.astype(dtype)
        S[~contrast] = 0.0
        n_filters = S.shape[1]
        kth = np.partition(S, n_filters - self.k, axis=1)[:, n_filters - self.k, None]
        S = np.where(S >= kth, S, 0.0)
        return S.reshape(n, n_columns * n_filters).astype(np.float64)

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid (:func:`cortexdev.io.load`; the coder learns nothing).

        With a filter bank: :meth:`_check_params` (a developed bank, ``k`` at
        most its filters, its patch within the window); with None, the
        integers alone, so that loading does not develop the default bank.
        """
        if self.filter_bank is not None:
            self._check_params()
            return
        for name in ("window_size", "stagger", "k"):
            check_int(name, getattr(self, name), low=1)

    def get_feature_names_out(self, input_features=None):
        n_filters = len(self.bank.weights_)
        return np.array([f"column{j}_filter{i}" for j in range(self.n_columns) for i in range(n_filters)], dtype=object)

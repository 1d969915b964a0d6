"""A sliding-window 1-NN peer of the Where-What Network: where and what by the nearest stored instance.

Every training instance is kept (its pixels and, with masks, its mask) and
matched against the window at every position of a test image by masked
zero-normalised cross-correlation (NCC): over the instance's mask ``m`` (the
whole square without masks),

    score(i, q) = sum_m t_i * w_q / (|t_i| * sqrt(sum_m w_q² - (sum_m w_q)² / |m|))

with ``t_i`` the instance centred over its mask (zero outside it) and ``w_q``
the window at position q (top-left corner, as the WWN's positions). The best
(instance, position) pair over the image names the type (the instance's) and
the position (free viewing); given the position, the best instance there
names the type; given the type, the best position of that type's instances
is the answer. Nothing is learned beyond storing: this is template matching
with every training instance as a template, the nearest-neighbour reading of
the task the WWN develops for.

Storage: ``n_instances`` templates of ``object_size``² values (twice that
with masks). Cost: three products of (windows, s²) by (s², instances) per
image, in float32.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from cortexdev.data.stimuli import object_stacks

__all__ = ["SlidingWindowNearest"]

_FLAT = 1e-8
"""A window whose variance under a mask is below this is flat there (float32 rounding of values near 1)."""

_SCORES_PER_BLOCK = 16 * 400 * 2000
"""Scores computed at a time (51 MB of float32): 16 test images of 400 windows against 2 000 instances, 1 against 60 000."""


class SlidingWindowNearest:
    """Where and what by the nearest training instance, slid over the image (module docstring).

    Parameters
    ----------
    object_size : int
        Side of the instances (21).
    """

    def __init__(self, object_size: int = 21):
        self.object_size = object_size

    def fit(self, objects, masks=None) -> "SlidingWindowNearest":
        """Store every instance of every type: ``objects`` one (s, s) image or (n, s, s) stack per type."""
        stacks = object_stacks(objects, "objects")
        s = self.object_size
        if stacks[0].shape[1] != s:
            raise ValueError(f"objects must be {s}×{s}, got {stacks[0].shape[1:]}")
        mask_stacks = object_stacks(masks, "masks") if masks is not None else [np.ones_like(a) for a in stacks]
        if len(mask_stacks) != len(stacks) or any(m.shape != o.shape for m, o in zip(mask_stacks, stacks)):
            raise ValueError("masks must match objects entry by entry, shape for shape")
        T = np.concatenate(stacks).reshape(-1, s * s)
        M = (np.concatenate(mask_stacks).reshape(-1, s * s) > 0.5).astype(np.float64)
        area = M.sum(axis=1)
        if np.any(area < 2):
            raise ValueError("every instance's mask must cover at least two pixels")
        centred = (T - (T * M).sum(axis=1, keepdims=True) / area[:, None]) * M
        norms = np.linalg.norm(centred, axis=1)
        self.templates_ = np.divide(centred, norms[:, None], out=np.zeros_like(centred), where=norms[:, None] > 0)
        self.masks_ = M
        self.area_ = area
        self.types_ = np.concatenate([np.full(len(a), t) for t, a in enumerate(stacks)]).astype(np.int64)
        self.n_types_ = len(stacks)
        self.masked_ = masks is not None
        return self

    @property
    def storage_elements(self) -> int:
        """Instances stored."""
        return int(len(self.templates_))

    @property
    def n_parameters(self) -> int:
        """Values stored: the templates, and the masks when there are masks."""
        return int(self.templates_.size * (2 if self.masked_ else 1))

    def scores(self, images) -> np.ndarray:
        """NCC of every instance at every position, (n_images, n_positions², n_instances), float32."""
        images = np.asarray(images, dtype=np.float64)
        s = self.object_size
        if images.ndim != 3 or images.shape[1] != images.shape[2] or images.shape[1] < s:
            raise ValueError(f"images must have shape (n, side, side) with side >= {s}, got {images.shape}")
        windows = sliding_window_view(images, (s, s), axis=(1, 2))
        W = windows.reshape(len(images), -1, s * s)
        # NCC ignores a constant added to the window: removing each window's mean keeps float32's sums exact enough.
        W = (W - W.mean(axis=2, keepdims=True)).astype(np.float32)
        T, M = self.templates_.T.astype(np.float32), self.masks_.T.astype(np.float32)
        dot = W @ T
        if self.masked_:
            total, squares = W @ M, (W * W) @ M
        else:  # one mask for all: the window statistics are the instances'
            total = W.sum(axis=2, keepdims=True)
            squares = (W * W).sum(axis=2, keepdims=True)
        energy = np.maximum(squares - total * total / self.area_.astype(np.float32), 0.0)
        flat = energy <= _FLAT * self.area_.astype(np.float32)  # no contrast under the mask: no match
        return np.divide(dot, np.sqrt(energy), out=np.zeros_like(dot), where=~flat)

    def predict(self, images, positions=None, types=None) -> tuple[np.ndarray, np.ndarray]:
        """(positions (n, 2), types (n,)): free viewing, or with the position or the type given."""
        answers = self._answers(images, positions, types)
        if positions is not None:
            return np.asarray(positions, dtype=np.int64), answers["position_given"]
        if types is not None:
            return answers["type_given"], np.asarray(types, dtype=np.int64)
        return answers["free"]

    def _answers(self, images, positions=None, types=None) -> dict:
        """Each mode's answers from one scoring of the images: "free" (positions, types); with ``positions``,
        "position_given" (types); with ``types``, "type_given" (positions)."""
        images = np.asarray(images, dtype=np.float64)
        n, n_pos = len(images), images.shape[1] - self.object_size + 1
        free = (np.zeros((n, 2), dtype=np.int64), np.zeros(n, dtype=np.int64))
        given_types, typed_positions = np.zeros(n, dtype=np.int64), np.zeros((n, 2), dtype=np.int64)
        per_block = max(1, _SCORES_PER_BLOCK // (n_pos * n_pos * len(self.templates_)))
        for first in range(0, n, per_block):
            block = slice(first, first + per_block)
            S = self.scores(images[block])
            rows = np.arange(len(S))
            best = np.argmax(S.reshape(len(S), -1), axis=1)
            where, which = np.divmod(best, S.shape[2])
            free[0][block] = np.column_stack(np.divmod(where, n_pos))
            free[1][block] = self.types_[which]
            if positions is not None:
                P = np.asarray(positions)[block]
                given_types[block] = self.types_[np.argmax(S[rows, P[:, 0] * n_pos + P[:, 1]], axis=1)]
            if types is not None:
                S = np.where(self.types_[None, None, :] == np.asarray(types)[block, None, None], S, -np.inf)
                where = np.argmax(S.reshape(len(S), -1), axis=1) // S.shape[2]
                typed_positions[block] = np.column_stack(np.divmod(where, n_pos))
        return {"free": free, "position_given": given_types, "type_given": typed_positions}

    def evaluate(self, images, positions, types) -> dict:
        """Recognition and position error (px) in the WWN's three attention modes (its ``evaluate``'s keys)."""
        positions, types = np.asarray(positions), np.asarray(types)
        answers = self._answers(images, positions, types)
        (free_positions, free_types), given_types = answers["free"], answers["position_given"]

        def error(predicted):
            return float(np.mean(np.linalg.norm(predicted - positions, axis=1)))

        return {
            "free": {"recognition": float(np.mean(free_types == types)), "position_error_px": error(free_positions)},
            "position_given": {"recognition": float(np.mean(given_types == types))},
            "type_given": {"position_error_px": error(answers["type_given"])},
        }

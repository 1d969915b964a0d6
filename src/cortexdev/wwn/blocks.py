"""V2's bottom-up pre-responses (Eq. 5.2) of a batch of images as matrix products: the prediction path.

For a row r of positions, the windows of every column c lie in image rows
r .. r + s - 1, which are contiguous: with each neuron's weights zero-padded
to the full image width, all neurons of the row are one matrix product
``image_rows @ W_row`` for the whole batch, so each weight is read once per
batch rather than once per image. The products run in float32 (float64 when
pixels or weights pass 1e15, whose products float32 cannot hold), the norms
and means in float64; the cosines are within about 1e-6 of those of
:func:`cortexdev.wwn.kernels.v2_bottom_up`, which training computes one image
at a time (the weights change between images).
"""

from __future__ import annotations

import numpy as np

from cortexdev.wwn.kernels import window_stats

__all__ = ["batched_bottom_up"]


def batched_bottom_up(images, W, object_size: int, depth: int, center: bool, chunk: int, surround):
    """Yield (start, V2-L4 pre-responses (n, n_v2) of ``images[start : start + chunk]``); one buffer, reused.

    ``W`` is V2's bottom-up weights (n_v2, object_size**2); ``surround`` maps
    a block of raw images to what V2 sees (the centre-surround stage).
    """
    side, s = images.shape[1], object_size
    n_pos = side - s + 1
    W = W.reshape(n_pos, n_pos, depth, s, s)
    dtype = np.float32 if max(np.max(np.abs(W)), np.max(np.abs(images))) <= 1e15 else np.float64
    W_pad = np.zeros((n_pos, s, side, n_pos, depth), dtype=dtype)
    for c in range(n_pos):
        W_pad[:, :, c : c + s, c, :] = W[:, c].transpose(0, 2, 3, 1)
    W_pad = W_pad.reshape(n_pos, s * side, n_pos * depth)
    w_norm = np.linalg.norm(W, axis=(3, 4)).reshape(n_pos, n_pos * depth)
    w_sum = W.sum(axis=(3, 4)).reshape(n_pos, n_pos * depth)
    size = min(chunk, len(images))
    mean, x_norm = np.empty((size, n_pos, n_pos)), np.empty((size, n_pos, n_pos))
    buffer = np.empty((size, n_pos, n_pos * depth))
    for start in range(0, len(images), chunk):
        block = surround(images[start : start + chunk])
        n = len(block)
        flat = block.reshape(n, side * side).astype(dtype)
        # Window means and centred norms, from one integral image per image.
        window_stats(block, s, center, mean[:n], x_norm[:n])
        out = buffer[:n]
        for r in range(n_pos):
            dots = flat[:, r * side : (r + s) * side] @ W_pad[r]  # (n, n_pos * depth)
            m = np.repeat(mean[:n, r], depth, axis=1)
            denom = np.repeat(x_norm[:n, r], depth, axis=1) * w_norm[r]
            np.divide(dots - m * w_sum[r], denom, out=out[:, r], where=denom > 0)
            out[:, r][denom <= 0] = 0.0
        yield start, out.reshape(n, -1)

"""Where-What stimuli (§5.8): an object pasted at a position on a natural background."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cortexdev._checks import is_int

__all__ = ["where_what_stimuli", "fashion_objects", "object_stacks"]


def object_stacks(items, name: str) -> list[np.ndarray]:
    """Each type as a stack (n_instances, s, s) of float images."""
    if isinstance(items, np.ndarray) and items.ndim in (3, 4):
        items = list(items)
    if not isinstance(items, Sequence) or len(items) == 0:
        raise ValueError(f"{name} must be a non-empty sequence with one entry per type, got {type(items).__name__}")
    stacks = []
    for t, item in enumerate(items):
        a = np.asarray(item, dtype=np.float64)
        if a.ndim == 2:
            a = a[None]
        if a.ndim != 3 or a.shape[1] != a.shape[2] or len(a) == 0:
            raise ValueError(f"{name}[{t}] must be a square image (s, s) or a stack (n, s, s), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}[{t}] contains NaN or infinity")
        stacks.append(a)
    sizes = {a.shape[1] for a in stacks}
    if len(sizes) != 1:
        raise ValueError(f"all {name} must have the same size, got sizes {sorted(sizes)}")
    return stacks


def where_what_stimuli(
    objects,
    backgrounds: Sequence[np.ndarray],
    *,
    masks=None,
    input_size: int = 40,
    n: int | None = None,
    rng=None,
    return_backgrounds: bool = False,
):
    """Images of one object at one position on a natural background (§5.8, Fig. 5.9).

    Parameters
    ----------
    objects : sequence of (s, s) arrays, or of (n_instances, s, s) stacks
        One entry per type. With stacks, each presentation draws a random
        instance of its type (within-class variation, chapter 6's future work).
    backgrounds : sequence of 2-D arrays
        Background photographs, each at least ``input_size`` on both sides; each
        presentation crops a random ``input_size`` square from a random one.
    masks : like ``objects`` (bool), optional
        Where the object is; the background shows through elsewhere. None
        pastes the whole square.
    input_size : int
        Side of the square image (40 in the dissertation).
    n : int or None
        Number of stimuli. None gives every (type, position) pair once, in a
        random order: one epoch of §5.8 (5 x 20 x 20 = 2 000 with defaults).
    rng : numpy Generator or int seed
    return_backgrounds : bool
        Also return which photograph each background was cut from. The
        random draws are the same either way.

    Returns
    -------
    images : (N, input_size, input_size) float64
    positions : (N, 2) int64
        (row, col) of the object's top-left corner, 0 .. input_size - s.
    types : (N,) int64
    backgrounds : (N,) int64
        Only with ``return_backgrounds``: the index into ``backgrounds`` of each image's photograph.
    """
    stacks = object_stacks(objects, "objects")
    mask_stacks = None
    if masks is not None:
        mask_stacks = object_stacks(masks, "masks")
        if len(mask_stacks) != len(stacks) or any(m.shape != o.shape for m, o in zip(mask_stacks, stacks)):
            raise ValueError("masks must match objects entry by entry, shape for shape")
    s = stacks[0].shape[1]
    if not is_int(input_size) or input_size < s:
        raise ValueError(f"input_size must be an integer >= the object size {s}, got {input_size!r}")
    if len(backgrounds) == 0:
        raise ValueError("backgrounds must hold at least one image")
    for k, b in enumerate(backgrounds):
        if np.ndim(b) != 2 or min(np.shape(b)) < input_size:
            raise ValueError(f"backgrounds[{k}] must be 2-D and at least {input_size} on each side, got shape {np.shape(b)}")
    rng = np.random.default_rng(rng)
    n_pos = input_size - s + 1
    n_types = len(stacks)
    if n is None:
        pairs = np.stack(np.meshgrid(np.arange(n_types), np.arange(n_pos * n_pos), indexing="ij"), -1).reshape(-1, 2)
        pairs = pairs[rng.permutation(len(pairs))]
    else:
        if not is_int(n) or n < 1:
            raise ValueError(f"n must be a positive integer or None, got {n!r}")
        pairs = np.column_stack([rng.integers(n_types, size=n), rng.integers(n_pos * n_pos, size=n)])
    types = pairs[:, 0].astype(np.int64)
    positions = np.column_stack(np.divmod(pairs[:, 1], n_pos)).astype(np.int64)
    N = len(types)

    # Backgrounds: a random crop of a random photograph, grouped by photograph.
    images = np.empty((N, input_size, input_size))
    which = rng.integers(len(backgrounds), size=N)
    for k, photo in enumerate(backgrounds):
        idx = np.flatnonzero(which == k)
        if len(idx) == 0:
            continue
        photo = np.asarray(photo, dtype=np.float64)
        windows = np.lib.stride_tricks.sliding_window_view(photo, (input_size, input_size))
        r = rng.integers(windows.shape[0], size=len(idx))
        c = rng.integers(windows.shape[1], size=len(idx))
        images[idx] = windows[r, c]

    # Objects: a random instance of each stimulus's type, pasted at its position.
    instance = np.array([rng.integers(len(stacks[t])) for t in types], dtype=np.int64)
    patches = np.empty((N, s, s))
    cover = np.ones((N, s, s), dtype=bool)
    for t in range(n_types):
        idx = np.flatnonzero(types == t)
        patches[idx] = stacks[t][instance[idx]]
        if mask_stacks is not None:
            cover[idx] = mask_stacks[t][instance[idx]] > 0.5
    rows = positions[:, 0, None, None] + np.arange(s)[None, :, None]
    cols = positions[:, 1, None, None] + np.arange(s)[None, None, :]
    samples = np.arange(N)[:, None, None]
    region = images[samples, rows, cols]
    images[samples, rows, cols] = np.where(cover, patches, region)
    if return_backgrounds:
        return images, positions, types, which.astype(np.int64)
    return images, positions, types


def fashion_objects(n_per_class: int = 100, *, size: int = 21, split: str = "train", path=None, rng=None):
    """Fashion-MNIST items as Where-What objects: per class, a stack of instances and masks.

    Items are resized from 28x28 to ``size`` (anti-aliased), scaled to [0, 1];
    the mask is where the item is brighter than 5 % (the item's silhouette, so
    the background shows around it).

    Returns
    -------
    objects : list of (n_per_class, size, size) arrays, one per class
    masks : list of bool arrays, same shapes
    names : list of class names
    """
    from skimage.transform import resize

    from cortexdev.data.fashion import FASHION_MNIST_CLASSES, fashion_mnist

    images, labels = fashion_mnist(path, split=split)
    rng = np.random.default_rng(rng)
    objects, masks = [], []
    for c in range(len(FASHION_MNIST_CLASSES)):
        pick = rng.choice(np.flatnonzero(labels == c), size=n_per_class, replace=False)
        items = resize(images[pick].astype(np.float64) / 255.0, (n_per_class, size, size), anti_aliasing=True)
        objects.append(np.clip(items, 0.0, 1.0))
        masks.append(items > 0.05)
    return objects, masks, list(FASHION_MNIST_CLASSES)

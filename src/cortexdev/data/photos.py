"""Natural photographs bundled with scikit-image and scikit-learn, objects cut from them, patches."""

from __future__ import annotations

import functools
import types
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from cortexdev._checks import is_int

# Fixed split of the background photographs. Each side mixes scenes (camera,
# china | flower, coins) with textures (grass, brick | gravel) and astronomy
# or microscopy (moon, retina, immunohistochemistry | hubble_deep_field).
_NATURAL_SPLITS = types.MappingProxyType(
    {
        "train": ("camera", "china", "grass", "brick", "moon", "retina", "immunohistochemistry"),
        "test": ("flower", "coins", "gravel", "hubble_deep_field"),
    }
)


@functools.lru_cache(maxsize=None)
def _photo_uint8(name: str) -> np.ndarray:
    """The photograph as shipped (uint8), cached and therefore read-only."""
    import skimage.data
    from sklearn.datasets import load_sample_image

    if name == "motorcycle_left":
        raw = skimage.data.stereo_motorcycle()[0]
    elif name in ("china", "flower"):
        raw = load_sample_image(f"{name}.jpg")
    else:
        raw = getattr(skimage.data, name)()
    raw.setflags(write=False)
    return raw


def _photo(name: str, grey: bool) -> np.ndarray:
    """A new float64 array in [0, 1]: grey (H, W) or colour (H, W, 3)."""
    from skimage.color import gray2rgb, rgb2gray
    from skimage.util import img_as_float64

    raw = _photo_uint8(name)
    if grey:
        image = rgb2gray(raw) if raw.ndim == 3 else img_as_float64(raw)
    else:
        image = img_as_float64(raw) if raw.ndim == 3 else gray2rgb(img_as_float64(raw))
    return np.clip(image, 0.0, 1.0)


def natural_image_names(split: str = "train") -> list[str]:
    """Names of the background photographs of one split, in order.

    Parameters
    ----------
    split : {"train", "test", "all"}
        ``"train"`` (7 photographs): camera, china, grass, brick, moon, retina,
        immunohistochemistry. ``"test"`` (4): flower, coins, gravel,
        hubble_deep_field. ``"all"``: train then test. The split is fixed and
        the two sides are disjoint.

    Returns
    -------
    list of str
        The names, as ``skimage.data`` (or ``sklearn.datasets``, for
        china and flower) spells them.

    Examples
    --------
    >>> natural_image_names("test")
    ['flower', 'coins', 'gravel', 'hubble_deep_field']
    """
    if not isinstance(split, str):
        raise TypeError(f"split must be a str ('train', 'test' or 'all'), got {type(split).__name__}")
    if split == "all":
        return [*_NATURAL_SPLITS["train"], *_NATURAL_SPLITS["test"]]
    if split not in _NATURAL_SPLITS:
        raise ValueError(f"split must be 'train', 'test' or 'all', got {split!r}")
    return list(_NATURAL_SPLITS[split])


def natural_images(split: str = "train", *, grey: bool = True, dtype=np.float64) -> list[np.ndarray]:
    """Natural background photographs bundled with scikit-image and scikit-learn.

    They stand in for the dissertation's 13 natural images (§4.5.1, the source
    of 16×16 patches for V1 filter development) and for the natural
    backgrounds of the Where-What Network (§5.8). None of them is a photograph
    that :func:`paper_objects` cuts its objects from.

    Parameters
    ----------
    split : {"train", "test", "all"}
        Which photographs; see :func:`natural_image_names` for the fixed list.
    grey : bool
        True: 2-D grey images from ``skimage.color.rgb2gray``. False: colour
        images of shape (H, W, 3); the photographs that are grey at source
        (camera, grass, gravel, brick, coins, moon) are repeated on the three
        channels.
    dtype : floating dtype
        Dtype of the returned arrays.

    Returns
    -------
    list of ndarray
        One array per photograph, in the order of
        :func:`natural_image_names`, values in [0, 1]. The shapes differ
        (from 300×451 to 1411×1411). Each array is a fresh copy.

    Examples
    --------
    >>> images = natural_images("test")
    >>> [image.shape for image in images][:2]
    [(427, 640), (303, 384)]
    """
    names = natural_image_names(split)
    if not isinstance(grey, (bool, np.bool_)):
        raise TypeError(f"grey must be a bool, got {type(grey).__name__}")
    try:
        dtype = np.dtype(dtype)
    except TypeError as error:
        raise TypeError(f"dtype must be a floating dtype such as np.float32, got {dtype!r}") from error
    if dtype.kind != "f":
        raise TypeError(f"dtype must be a floating dtype such as np.float32, got {dtype}")
    return [_photo(name, bool(grey)).astype(dtype, copy=False) for name in names]


@dataclass(frozen=True)
class _ObjectSpec:
    """Where an object is cut from, and the outline of the object in it.

    ``box`` is (row_start, row_stop, col_start, col_stop) in source pixels.
    Ellipses are (centre_row, centre_col, radius_rows, radius_cols) and
    polygons are sequences of (row, col) vertices, in source pixels too; the
    mask is their union.
    """

    photo: str
    box: tuple[int, int, int, int]
    ellipses: tuple[tuple[float, float, float, float], ...] = ()
    polygons: tuple[tuple[tuple[float, float], ...], ...] = ()


# Boxes and outlines were chosen by looking at the photographs; they are
# square except the motorcycle's, which spans the photo's full height and is
# 1.2 times wider than high, so that neither wheel is cut.
_OBJECTS = types.MappingProxyType(
    {
        # the astronaut's head: hair to chin, face centred
        "person": _ObjectSpec("astronaut", (12, 222, 123, 333), ellipses=((110, 228, 88, 82),)),
        # the cat's face: both eyes, nose and muzzle
        "cat": _ObjectSpec("chelsea", (0, 300, 65, 365), ellipses=((150, 215, 150, 150),)),
        # the cup on its saucer, seen from above
        "cup": _ObjectSpec(
            "coffee", (10, 400, 98, 488), ellipses=((125, 300, 102, 132), (250, 293, 148, 190))
        ),
        # the whole motorcycle: two wheels and a body from seat to headlight
        "motorcycle": _ObjectSpec(
            "motorcycle_left",
            (0, 500, 105, 705),
            ellipses=((332, 200, 85, 82), (372, 615, 78, 85)),
            polygons=(
                (
                    (170, 140), (160, 165), (175, 230), (185, 300), (190, 340), (170, 380),
                    (150, 350), (140, 370), (125, 440), (95, 495), (65, 525), (80, 540),
                    (110, 545), (110, 590), (125, 612), (150, 600), (185, 590), (240, 600),
                    (280, 620), (300, 660), (380, 600), (400, 500), (395, 440), (400, 360),
                    (410, 290), (330, 200), (245, 115), (220, 105), (195, 115),
                ),
            ),
        ),  # fmt: skip
        # the upper rocket on its launch pad: nose cone and upper body, on dark sky
        "rocket": _ObjectSpec(
            "rocket",
            (118, 218, 272, 372),
            polygons=(
                (
                    (124, 322), (130, 316), (140, 311), (150, 309), (218, 308),
                    (218, 337), (150, 335), (140, 333), (130, 328),
                ),
            ),
        ),  # fmt: skip
    }
)

PAPER_OBJECT_SOURCES = types.MappingProxyType({name: spec.photo for name, spec in _OBJECTS.items()})
"""Object name → the photograph it is cut from (never a natural background)."""


def _object_mask(spec: _ObjectSpec, shape: tuple[int, int]) -> np.ndarray:
    from skimage.draw import ellipse, polygon

    row0, _, col0, _ = spec.box
    mask = np.zeros(shape, dtype=bool)
    for centre_row, centre_col, radius_rows, radius_cols in spec.ellipses:
        rows, cols = ellipse(centre_row - row0, centre_col - col0, radius_rows, radius_cols, shape=shape)
        mask[rows, cols] = True
    for vertices in spec.polygons:
        vertex_rows, vertex_cols = np.asarray(vertices, dtype=float).T
        rows, cols = polygon(vertex_rows - row0, vertex_cols - col0, shape=shape)
        mask[rows, cols] = True
    return mask


def paper_objects(size: int = 21, *, with_masks: bool = False):
    """Five grey foreground objects for the Where-What Network task (§5.8).

    The dissertation placed five 21×21 objects ("penguin", "horse", "car",
    "person", "table", Fig. 5.9) on natural backgrounds. These stand in, cut
    from bundled photographs that are not among :func:`natural_images`:

    ============  ===================  ======================================
    name          photograph           box (rows, cols) in source pixels
    ============  ===================  ======================================
    person        astronaut            12:222, 123:333 (head)
    cat           chelsea              0:300, 65:365 (face)
    cup           coffee               10:400, 98:488 (cup on saucer)
    motorcycle    motorcycle_left      0:500, 105:705 (whole bike)
    rocket        rocket               118:218, 272:372 (nose and upper body)
    ============  ===================  ======================================

    Each crop is converted with ``skimage.color.rgb2gray`` and resized with
    ``skimage.transform.resize(..., anti_aliasing=True)``.

    Parameters
    ----------
    size : int
        Side of the returned objects in pixels (21 in the dissertation).
    with_masks : bool
        Also return the masks.

    Returns
    -------
    objects : ndarray of float64, shape (5, size, size)
        Values in [0, 1].
    masks : ndarray of bool, shape (5, size, size)
        Only with ``with_masks=True``. True on the object, False on its
        surroundings. Each mask is the union of a few ellipses and polygons
        drawn once by hand on the source photograph (head and cat face: one
        ellipse; cup: rim ellipse and saucer ellipse; motorcycle: two wheel
        ellipses and a body polygon; rocket: a polygon), rasterised with
        ``skimage.draw`` at source resolution, resized like the object and
        thresholded at 1/2.
    names : list of str
        ``["person", "cat", "cup", "motorcycle", "rocket"]``.

    Examples
    --------
    >>> objects, masks, names = paper_objects(with_masks=True)
    >>> objects.shape, masks.dtype, names[0]
    ((5, 21, 21), dtype('bool'), 'person')
    """
    from skimage.transform import resize

    if not is_int(size):
        raise TypeError(f"size must be an int, got {type(size).__name__}")
    if size < 1:
        raise ValueError(f"size must be a positive number of pixels, got {size}")
    if not isinstance(with_masks, (bool, np.bool_)):
        raise TypeError(f"with_masks must be a bool, got {type(with_masks).__name__}")
    shape = (int(size), int(size))
    objects = np.empty((len(_OBJECTS), *shape))
    masks = np.empty((len(_OBJECTS), *shape), dtype=bool)
    for i, spec in enumerate(_OBJECTS.values()):
        row0, row1, col0, col1 = spec.box
        crop = _photo(spec.photo, True)[row0:row1, col0:col1]
        objects[i] = np.clip(resize(crop, shape, anti_aliasing=True), 0.0, 1.0)
        if with_masks:
            outline = _object_mask(spec, crop.shape).astype(float)
            masks[i] = resize(outline, shape, anti_aliasing=True) >= 0.5
    names = list(_OBJECTS)
    if with_masks:
        return objects, masks, names
    return objects, names


def sample_patches(images: Sequence[np.ndarray], n: int, size: int, *, rng) -> np.ndarray:
    """Draw square patches from random places in a set of images.

    For each patch an image is chosen uniformly, then a top-left corner
    uniformly among the positions where the patch fits, as the dissertation
    draws 16×16 patches "from random locations in 13 natural images"
    (§4.5.1). Patches are cut with fancy indexing into a
    ``sliding_window_view`` of each image, one group per image.

    Parameters
    ----------
    images : sequence of 2-D ndarray
        Real, finite images; their shapes may differ.
    n : int
        Number of patches, at least 1.
    size : int
        Side of a patch in pixels; at most the smaller side of every image.
    rng : numpy.random.Generator or int
        Source of randomness, or the seed of one (``np.random.default_rng``).
        Equal seeds give equal patches.

    Returns
    -------
    ndarray of float64, shape (n, size * size)
        Patch ``i`` is ``images[k][r:r + size, c:c + size].ravel()`` for its
        image ``k`` and corner ``(r, c)``.

    Examples
    --------
    >>> patches = sample_patches(natural_images("train"), 1000, 16, rng=0)
    >>> patches.shape
    (1000, 256)
    """
    if isinstance(images, np.ndarray) and images.ndim == 2:
        raise TypeError("images must be a sequence of 2-D arrays, got one 2-D array; wrap it in a list")
    if not isinstance(images, (Sequence, np.ndarray)):
        raise TypeError(f"images must be a sequence of 2-D arrays, got {type(images).__name__}")
    if len(images) == 0:
        raise ValueError("images must hold at least one image, got an empty sequence")
    for name, value in (("n", n), ("size", size)):
        if not is_int(value):
            raise TypeError(f"{name} must be an int, got {type(value).__name__}")
        if value < 1:
            raise ValueError(f"{name} must be at least 1, got {value}")
    if not (isinstance(rng, np.random.Generator) or is_int(rng)):
        raise TypeError(f"rng must be a numpy.random.Generator or an int seed, got {type(rng).__name__}")
    arrays = []
    for k, image in enumerate(images):
        image = np.asarray(image)
        if image.ndim != 2:
            raise ValueError(f"images[{k}] must be 2-D, got shape {image.shape}")
        if image.dtype.kind not in "biuf":
            raise TypeError(f"images[{k}] must hold real numbers, got dtype {image.dtype}")
        if size > min(image.shape):
            raise ValueError(f"patch size {size} exceeds images[{k}], whose shape is {image.shape}")
        if image.dtype.kind == "f" and not np.isfinite(image).all():
            raise ValueError(f"images[{k}] holds NaN or infinite values")
        arrays.append(image)
    generator = np.random.default_rng(rng)
    heights = np.array([a.shape[0] for a in arrays]) - size + 1
    widths = np.array([a.shape[1] for a in arrays]) - size + 1
    which = generator.integers(len(arrays), size=n)
    rows = generator.integers(0, heights[which])
    cols = generator.integers(0, widths[which])
    patches = np.empty((n, size * size), dtype=np.float64)
    for k in np.unique(which):
        chosen = which == k
        windows = sliding_window_view(arrays[k], (size, size))
        patches[chosen] = windows[rows[chosen], cols[chosen]].reshape(-1, size * size)
    return patches

"""A camera-and-radar scene simulator that stands in for the dissertation's driving recordings (§4.7).

The dissertation's radar and camera sequences are not public. Here a scene is
a natural photograph (:func:`cortexdev.data.natural_images`, one photograph
per "environment") seen by the 240×320 camera of :mod:`attention`, with one
object standing on the ground ahead. The object is a real image, a
Fashion-MNIST item, drawn at its perspective size (f × size / Z_c pixels)
over the photograph. It approaches over a sequence of frames; from frame to
frame the view shifts by a few pixels and the illumination drifts (a global
gain and a left-right shading gradient, both random walks), plus sensor noise.

Each frame also carries radar returns: the object's, with the noise of
Table 4.1 (distance ± max(5 %, 1 m), angle ± 0.3°, uniform within those
bounds), and clutter returns beyond 80 m or more than 8 m to the side, which
the attention stage must discard. The object's return is turned into a
56×56 window by :func:`attention.attention_windows`, so every object yields a
sequence of similar-but-not-identical windows with leaked-in background,
off-centre by the radar's error.

The default two-class set mirrors the dissertation's (927 vehicle and 404
other-object windows in 10 environments): about 1 330 windows, 70 : 30, of
"vehicles" (Fashion-MNIST footwear: sandal, sneaker, ankle boot) and "other
objects" (trousers and dresses: tall, narrow items, as pedestrians and posts are). :data:`TEN_CLASSES` is the
ten Fashion-MNIST classes, for adding classes.

The default "other object" set was chosen after a pilot on the seven garment
and bag classes; both sets are named options in :data:`CLASS_SETS` ("narrow",
the default; "garments", the pilot's; "ten"), so that a result can be checked
on the set it was not chosen on (docs/design-notes.md, "Sensorimotor pathway:
the class set and the pilot").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cortexdev._checks import is_int
from cortexdev.data import FASHION_MNIST_CLASSES, fashion_mnist, natural_images
from cortexdev.pathway.attention import PinholeCamera, attention_windows, radar_to_vehicle, window_box

__all__ = ["TWO_CLASSES", "GARMENT_CLASSES", "TEN_CLASSES", "CLASS_SETS", "class_set_scene", "RadarNoise", "SceneConfig", "WindowSet", "scene_frames", "simulate"]

TWO_CLASSES = (("vehicle", (5, 7, 9)), ("other object", (1, 3)))
"""(name, Fashion-MNIST labels) of the default two classes."""
GARMENT_CLASSES = (("vehicle", (5, 7, 9)), ("other object", (0, 1, 2, 3, 4, 6, 8)))
"""The pilot's two classes: footwear against all seven garment and bag classes (T-shirt, trouser,
pullover, dress, coat, shirt, bag)."""
TEN_CLASSES = tuple((name, (label,)) for label, name in enumerate(FASHION_MNIST_CLASSES))
"""The ten Fashion-MNIST classes, one each."""
CLASS_SETS = {
    "narrow": (TWO_CLASSES, (0.7, 0.3)),
    "garments": (GARMENT_CLASSES, (0.7, 0.3)),
    "ten": (TEN_CLASSES, None),
}
"""Named class sets: (classes, class_fractions). "narrow" is the default (footwear against trousers
and dresses), "garments" the pilot's, "ten" the ten Fashion-MNIST classes, uniform."""


@dataclass(frozen=True)
class RadarNoise:
    """Radar accuracy of Table 4.1: distance ± max(fraction × d, floor), angle ± angle_deg."""

    distance_fraction: float = 0.05
    distance_floor: float = 1.0
    angle_deg: float = 0.3

    def perturb(self, distance, angle_deg, rng: np.random.Generator):
        """Distances and angles with uniform errors within the accuracy bounds."""
        distance = np.asarray(distance, dtype=np.float64)
        bound = np.maximum(self.distance_fraction * distance, self.distance_floor)
        noisy_distance = distance + rng.uniform(-1.0, 1.0, distance.shape) * bound
        noisy_angle = np.asarray(angle_deg, dtype=np.float64) + rng.uniform(-1.0, 1.0, distance.shape) * self.angle_deg
        return noisy_distance, noisy_angle


@dataclass(frozen=True)
class SceneConfig:
    """What the simulator draws; defaults mirror the dissertation's data set (§4.7)."""

    classes: tuple = TWO_CLASSES
    """(name, Fashion-MNIST labels) per class."""
    class_fractions: tuple | None = (0.7, 0.3)
    """Probability of each class per sequence; None is uniform (927 : 404 is 70 : 30)."""
    n_environments: int = 10
    """Background photographs, one per environment (at most 11 are bundled)."""
    sequences_per_environment: int = 11
    """Object sequences per environment."""
    frames_per_sequence: tuple[int, int] = (8, 16)
    """Smallest and largest number of windows per sequence (uniform; fewer if the object gets to min_distance)."""
    start_distance: tuple[float, float] = (30.0, 75.0)
    """Distance (m) at the first frame, uniform."""
    closing_speed: tuple[float, float] = (2.0, 6.0)
    """Approach speed (m/s), uniform."""
    frame_interval: float = 0.5
    """Seconds between the frames of a sequence."""
    min_distance: float = 8.0
    """Nearest the object gets (m)."""
    lateral: tuple[float, float] = (-5.0, 5.0)
    """Lateral position (m) of the object, uniform; it drifts at up to 0.3 m/s."""
    object_size: tuple[float, float] = (1.4, 2.6)
    """Height = width (m) of the object, uniform and the same for every class."""
    illumination_drift: float = 0.04
    """Standard deviation per frame of the random walks of log-gain and shading."""
    view_shift: float = 1.5
    """Standard deviation (pixels) per frame of the camera's view shift random walk."""
    sensor_noise: float = 0.01
    """Standard deviation of the additive pixel noise."""
    clutter_returns: int = 3
    """Largest number of clutter returns per frame (outside the attention gates)."""
    radar_height: float = 0.5
    """Height (m) of the radar returns above the ground."""
    radar_noise: RadarNoise = field(default_factory=RadarNoise)
    seed: int = 0


@dataclass
class WindowSet:
    """Windows in time order (environment by environment, sequence by sequence)."""

    windows: np.ndarray
    """(n, 56, 56) float64 in [0, 1]."""
    labels: np.ndarray
    """(n,) int class index into ``class_names``."""
    class_names: list
    sequence: np.ndarray
    """(n,) int sequence id; a sequence is one object approaching."""
    environment: np.ndarray
    """(n,) int environment (background photograph) index."""
    distance: np.ndarray
    """(n,) true distance (m) of the object."""
    item: np.ndarray
    """(n,) Fashion-MNIST training-set index of the object's image."""
    examples: list = field(default_factory=list)
    """First frame of each environment: dicts with ``frame``, ``box`` and ``window``."""

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def X(self) -> np.ndarray:
        """Windows flattened to (n, 3136)."""
        return self.windows.reshape(len(self.windows), -1)


def class_set_scene(name: str, base: "SceneConfig | None" = None) -> "SceneConfig":
    """``base`` (default SceneConfig()) with the classes and class fractions of the named set in :data:`CLASS_SETS`."""
    from dataclasses import replace

    if name not in CLASS_SETS:
        raise ValueError(f"unknown class set {name!r}; choose one of {sorted(CLASS_SETS)}")
    classes, fractions = CLASS_SETS[name]
    return replace(SceneConfig() if base is None else base, classes=classes, class_fractions=fractions)


def _check_config(config: SceneConfig, n_photographs: int) -> None:
    if not isinstance(config, SceneConfig):
        raise TypeError(f"config must be a SceneConfig, got {type(config).__name__}")
    if not 1 <= config.n_environments <= n_photographs:
        raise ValueError(f"n_environments must be in [1, {n_photographs}] (bundled photographs), got {config.n_environments}")
    for name in ("sequences_per_environment",):
        value = getattr(config, name)
        if not is_int(value) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    low, high = config.frames_per_sequence
    if not 1 <= low <= high:
        raise ValueError(f"frames_per_sequence must be (low, high) with 1 <= low <= high, got {config.frames_per_sequence}")
    if config.class_fractions is not None and (
        len(config.class_fractions) != len(config.classes) or not np.isclose(sum(config.class_fractions), 1.0)
    ):
        raise ValueError(f"class_fractions must give one probability per class, summing to 1, got {config.class_fractions}")
    if config.start_distance[0] < config.min_distance or config.start_distance[1] > 80.0:
        raise ValueError(f"start_distance must lie between min_distance and 80 m, got {config.start_distance}")


def _background(photo: np.ndarray, shape, margin: int, rng) -> np.ndarray:
    """A random crop of the photograph with the camera's aspect, resized to shape + margins."""
    from skimage.transform import resize

    rows, cols = shape
    H, W = photo.shape
    crop_h = int(min(H, W * rows / cols) * rng.uniform(0.6, 1.0))
    crop_w = int(crop_h * cols / rows)
    top, left = rng.integers(0, H - crop_h + 1), rng.integers(0, W - crop_w + 1)
    crop = photo[top : top + crop_h, left : left + crop_w]
    return resize(crop, (rows + 2 * margin, cols + 2 * margin), anti_aliasing=True)


def _draw_object(frame, item, camera: PinholeCamera, x, z, size) -> None:
    """Alpha-composite the item (28×28 in [0, 1]) standing on the ground at (x, z), size metres high and wide."""
    from skimage.transform import resize

    (u, v_bottom), (_, v_top) = camera.project([[x, 0.0, z], [x, size, z]])
    h = max(2, int(round(v_bottom - v_top)))
    fx, fy = camera.focal_length
    w = max(2, int(round(h * fx / fy)))
    image = np.clip(resize(item, (h, w), anti_aliasing=h < item.shape[0]), 0.0, 1.0)
    alpha = np.clip(image * 8.0, 0.0, 1.0)  # Fashion-MNIST items lie on an exact-zero background
    top, left = int(round(v_top)), int(round(u - w / 2))
    rows, cols = frame.shape
    r0, r1, c0, c1 = max(top, 0), min(top + h, rows), max(left, 0), min(left + w, cols)
    if r1 <= r0 or c1 <= c0:
        return
    a = alpha[r0 - top : r1 - top, c0 - left : c1 - left]
    frame[r0:r1, c0:c1] = a * image[r0 - top : r1 - top, c0 - left : c1 - left] + (1 - a) * frame[r0:r1, c0:c1]


def _clutter(rng, n: int, height: float) -> np.ndarray:
    """Returns the attention stage must discard: beyond 80 m, or 9-20 m to the side."""
    far = rng.random(n) < 0.5
    z = np.where(far, rng.uniform(85.0, 150.0, n), rng.uniform(5.0, 79.0, n))
    x = np.where(far, rng.uniform(-20.0, 20.0, n), rng.choice([-1.0, 1.0], n) * rng.uniform(9.0, 20.0, n))
    return np.stack([x, np.full(n, height), z], axis=1)


def scene_frames(config: SceneConfig = SceneConfig(), camera: PinholeCamera | None = None, *, fashion=None):
    """Draw the scenes frame by frame, in time order: what :func:`simulate` cuts its windows from.

    Yields one dict per frame: ``frame`` (240×320 grey, [0, 1]), ``windows``
    (m, 56, 56) and ``boxes`` (m, 4; top, bottom, left, right) of the effective
    radar returns ``kept`` (indices into the frame's returns; the object's
    return is 0, the others clutter), ``label`` (class index of the object),
    ``sequence``, ``environment``, ``t`` (frame within the sequence),
    ``distance``, ``item`` (Fashion-MNIST index) and ``dropped``: True where
    :func:`simulate` leaves the frame out (the object's window is not among
    the windows, or it is uniform). Arguments as for :func:`simulate`.
    """
    photographs = natural_images("all")
    _check_config(config, len(photographs))
    camera = PinholeCamera.from_field_of_view() if camera is None else camera
    images, fm_labels = fashion_mnist(split="train") if fashion is None else fashion
    rng = np.random.default_rng(config.seed)
    pools = [rng.permutation(np.flatnonzero(np.isin(fm_labels, labels))) for _, labels in config.classes]
    used = [0] * len(pools)
    n_classes = len(config.classes)
    fractions = np.full(n_classes, 1.0 / n_classes) if config.class_fractions is None else np.asarray(config.class_fractions)
    margin = int(np.ceil(6 * config.view_shift)) + 2
    sequence_id = 0
    for environment in range(config.n_environments):
        base = _background(photographs[environment], camera.image_shape, margin, rng)
        for _ in range(config.sequences_per_environment):
            label = int(rng.choice(n_classes, p=fractions))
            item = int(pools[label][used[label] % len(pools[label])])
            used[label] += 1
            n_frames = int(rng.integers(config.frames_per_sequence[0], config.frames_per_sequence[1] + 1))
            speed = rng.uniform(*config.closing_speed)
            z0 = rng.uniform(*config.start_distance)
            x0, drift = rng.uniform(*config.lateral), rng.uniform(-0.3, 0.3) * config.frame_interval
            size = rng.uniform(*config.object_size)
            log_gain, shading = rng.normal(0.0, 0.15), rng.normal(0.0, 0.1)
            shift = rng.normal(0.0, config.view_shift, 2)
            obj = images[item].astype(np.float64) / 255.0
            for t in range(n_frames):
                z = z0 - speed * config.frame_interval * t
                if z < config.min_distance:
                    break
                x = x0 + drift * t
                dr, dc = (np.clip(np.round(shift), -margin, margin) + margin).astype(int)
                rows, cols = camera.image_shape
                frame = base[dr : dr + rows, dc : dc + cols].copy()
                _draw_object(frame, obj, camera, x, z, size)
                ramp = np.linspace(-1.0, 1.0, cols)[None, :]
                frame = np.exp(log_gain) * frame * (1.0 + shading * ramp)
                frame = np.clip(frame + rng.normal(0.0, config.sensor_noise, frame.shape), 0.0, 1.0)
                distance, angle = np.hypot(x, z), np.degrees(np.arctan2(x, z))
                noisy_distance, noisy_angle = config.radar_noise.perturb([distance], [angle], rng)
                target = radar_to_vehicle(noisy_distance, noisy_angle, config.radar_height)
                clutter = _clutter(rng, int(rng.integers(0, config.clutter_returns + 1)), config.radar_height)
                points = np.concatenate([target, clutter])
                windows, kept = attention_windows(frame, points, camera)
                # Dropped by simulate: a near object that has left the field of
                # view, and a saturated, uniform window, which carries nothing to learn.
                dropped = bool(len(kept) == 0 or kept[0] != 0 or np.ptp(windows[0]) == 0)
                yield {
                    "frame": frame, "windows": windows, "kept": kept,
                    "boxes": np.array([window_box(camera, points[i]) for i in kept]).reshape(-1, 4),
                    "target_box": window_box(camera, target[0]), "label": label, "sequence": sequence_id,
                    "environment": environment, "t": t, "distance": distance, "item": item, "dropped": dropped,
                }
                if dropped:
                    continue
                log_gain += rng.normal(0.0, config.illumination_drift)
                shading += rng.normal(0.0, config.illumination_drift)
                shift += rng.normal(0.0, config.view_shift, 2)
            sequence_id += 1


def simulate(config: SceneConfig = SceneConfig(), camera: PinholeCamera | None = None, *, fashion=None) -> WindowSet:
    """Draw the scenes and cut their attention windows, in time order.

    Parameters
    ----------
    config : SceneConfig
    camera : PinholeCamera or None
        None: :meth:`PinholeCamera.from_field_of_view` (45°, 240×320, 1.2 m high).
    fashion : (images, labels) or None
        Fashion-MNIST as :func:`cortexdev.data.fashion_mnist` returns it; None loads the training split.

    Returns
    -------
    WindowSet
        One window per frame: the object's return's window. Frames whose
        window falls outside the image (a near object off to the side) or is
        uniform (saturated) are dropped. The frames come from :func:`scene_frames`.
    """
    out = {key: [] for key in ("windows", "labels", "sequence", "environment", "distance", "item")}
    examples = []
    for shot in scene_frames(config, camera, fashion=fashion):
        if shot["dropped"]:
            continue
        out["windows"].append(shot["windows"][0])
        out["labels"].append(shot["label"])
        out["sequence"].append(shot["sequence"])
        out["environment"].append(shot["environment"])
        out["distance"].append(shot["distance"])
        out["item"].append(shot["item"])
        if shot["t"] == 0 and not any(e["environment"] == shot["environment"] for e in examples):
            examples.append({"environment": shot["environment"], "frame": shot["frame"], "box": shot["target_box"],
                             "window": shot["windows"][0]})
    return WindowSet(
        windows=np.asarray(out["windows"]),
        labels=np.asarray(out["labels"], dtype=np.int64),
        class_names=[name for name, _ in config.classes],
        sequence=np.asarray(out["sequence"], dtype=np.int64),
        environment=np.asarray(out["environment"], dtype=np.int64),
        distance=np.asarray(out["distance"]),
        item=np.asarray(out["item"], dtype=np.int64),
        examples=examples,
    )

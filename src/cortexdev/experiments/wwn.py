"""§5.8: the Where-What Network on objects in natural backgrounds, tested after every epoch.

Training uses every (object, position) pair once per epoch on the training
backgrounds; after each epoch the network is tested, learning frozen, on all
pairs pasted on the held-out test backgrounds, in the three attention modes:
free viewing (bottom-up), position given (PM imposed: what is there?) and
type given (TM imposed: where is it?). Figures, report.md and the
command-line summary are :mod:`cortexdev.experiments.wwn_report`'s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from cortexdev import io
from cortexdev._checks import is_int
from cortexdev.data import fashion_objects, natural_image_names, natural_images, paper_objects, where_what_stimuli
from cortexdev.data.fashion import FASHION_MNIST_PER_CLASS
from cortexdev.experiments.summary import Progress, no_progress
from cortexdev.experiments.sweep import run_tasks
from cortexdev.experiments.wwn_report import report, write  # re-exported: callers of this module use them
from cortexdev.wwn import WhereWhatNetwork

__all__ = [
    "Config", "Result", "run", "run_seeds", "seed_run", "run_variants", "validate", "validation_fold",
    "validation_instances", "error_analysis",
    "load_objects",
    "report", "write", "DISSERTATION", "LITERAL_VARIANTS",
]

# The choices a literal reading of §5.3-5.7 leaves open, and the twelve additions
# (recruitment in V2 and in PP/IT, the centre-surround stage, the type gate,
# PP's feedback gain, IT reading V1's pooled code standardised, an IT of 1 600
# neurons, shared V2 templates, a pulvinar of one position, IT's search among
# V2's places), each flipped alone, and all flipped together (the literal network).
LITERAL_VARIANTS = {
    "neighbourhood in PP/IT too": {"neighbourhood_layers": "all"},
    "unfired neurons may win": {"exclude_unfired": False},
    "raw (uncentred) windows": {"center_windows": False},
    "unnormalised windows": {"normalize_windows": False},
    "global top-1 under the pulvinar": {"pulvinar_winner": "global"},
    "separate L4 / L2-3 top-1 (Eq. 5.4-5.5)": {"competition": "separate"},
    "no recruitment of idle neurons": {"recruit_below": 0.0},
    "no recruitment in PP/IT": {"premotor_recruit_below": 0.0},
    "no centre-surround (LGN) stage": {"surround_sigma": 0.0},
    "no type gate in V2": {"type_gate": 0.0},
    "PP feedback at full gain (Eq. 5.3)": {"pp_feedback_gain": 1.0},
    "IT reads V2's response (Eq. 5.3)": {"it_input": "v2"},
    "a template per V2 neuron": {"v2_shared": False},
    "3 x 3 pulvinar window (Eq. 5.1)": {"pulvinar_radius": 1},
    "V2's winner alone places the window (no IT search)": {"it_search": 1},
    "IT's match alone scores the search's places": {"it_search_v2_weight": 0.0},
    "IT reads the V1 codes as they are (no input adaptation)": {"it_standardize": False},
    "IT of 20 x 20 neurons (the dissertation's)": {"it_grid": (20, 20)},
    "sigmoid g on the pre-responses (Eq. 4.10)": {"g_slope": 5.0},
    "Gaussian-template initialisation (§5.7.1)": {"init": "gaussian"},
}
LITERAL_VARIANTS["all literal"] = {k: v for d in LITERAL_VARIANTS.values() for k, v in d.items()}

FASHION_INSTANCES = FASHION_MNIST_PER_CLASS
"""Fashion-MNIST training instances per class by default (``Config.instances``): the whole training split, so that
30 epochs (120 000 presentations) show each of its 60 000 items about twice."""

FASHION_TEST_INSTANCES = 50
"""Fashion-MNIST test items per class by default (``Config.test_instances``), drawn (seeded) from its 1 000."""
FASHION_TEST_PER_CLASS = 1000
"""Fashion-MNIST's test items per class."""

DISSERTATION = {"epochs": 30, "recognition": 0.95, "position_error_px": 1.1, "n_types": 5, "positions": 400}


@dataclass
class Config:
    """Where-What experiment settings; defaults are the dissertation's."""

    epochs: int = 30
    """Training epochs; one epoch presents every (object, position) pair once."""
    objects: str = "paper"
    """"paper" (five objects cut from bundled photographs), "fashion-mnist"
    (ten classes, a different instance at every presentation) or a folder:
    of images (one object per file) or of class sub-folders (a class's
    instances, a fifth held out for testing); images are resized to
    object_size (:func:`load_objects`)."""
    masks: bool = False
    """Paste objects through their masks (the background shows around them); False pastes the square."""
    instances: int = FASHION_INSTANCES
    """With ``objects="fashion-mnist"``: training instances per class, drawn (seeded) from its 6 000."""
    n_test_instances: int = 1
    """With classes of instances: test images drawn per (class, position)."""
    test_instances: int = FASHION_TEST_INSTANCES
    """With ``objects="fashion-mnist"``: test items per class that the test images draw from, drawn (seeded) from
    its 1 000 (the default 50 keeps the figures comparable with earlier runs; 1 000, the whole test split, gives a
    recognition figure about three times sharper)."""
    seed: int = 0
    """Seeds the network and the stimuli."""
    network: dict = field(default_factory=dict)
    """Extra WhereWhatNetwork parameters (e.g. the literal variants)."""
    baseline: bool = False
    """Also train the two-head CNN peer (``cortexdev.experiments.wwn_baseline``, needs torch) on the same stimuli."""
    nearest: bool = False
    """Also test the sliding-window 1-NN peer (``cortexdev.experiments.wwn_nearest``) on the same test images:
    every training instance matched at every position."""


@dataclass
class Result:
    """What :func:`run` returns."""

    config: Config
    network: WhereWhatNetwork
    """The trained network (saved as network.safetensors)."""
    names: list
    """The object types, in label order."""
    metrics: dict
    """The content of metrics.json."""
    variants: dict | None = None
    """Last-epoch scores of the literal variants (:func:`run_variants`), when they were run."""


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
HELD_OUT_SHARE = 5
"""In a folder of class sub-folders, one instance in this many (at least one, where a class has two or more)
is held out for testing, never trained on."""


def load_objects(spec: str, size: int = 21, seed: int = 0, split: str = "train", instances: int = FASHION_INSTANCES,
                 test_instances: int = FASHION_TEST_INSTANCES):
    """(objects, masks, names) for ``Config.objects``: one entry per type, an image or a stack of instances.

    "paper": five objects from bundled photographs; "fashion-mnist": per
    class a stack of ``instances`` training instances (all 6 000), or with
    ``split="test"`` ``test_instances`` of the test split (50 of its 1 000). A folder: either image files (one object per file) or
    sub-folders (one class per sub-folder, named by it, with any number of
    instance images); every image grey, resized to ``size`` (masks: where the
    object differs from its border colour). In sub-folders a seeded fifth of
    each class's instances (:data:`HELD_OUT_SHARE`; at least one where the
    class has two or more) is the ``"test"`` split and the rest ``"train"``;
    a class of one instance is both, as a single object is.
    """
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    if spec == "paper":
        return paper_objects(size, with_masks=True)
    if spec == "fashion-mnist":
        if not is_int(instances) or not 1 <= instances <= FASHION_MNIST_PER_CLASS:
            raise ValueError(f"instances must be an integer in [1, {FASHION_MNIST_PER_CLASS}] (Fashion-MNIST's training "
                             f"items per class), got {instances!r}")
        if not is_int(test_instances) or not 1 <= test_instances <= FASHION_TEST_PER_CLASS:
            raise ValueError(f"test_instances must be an integer in [1, {FASHION_TEST_PER_CLASS}] (Fashion-MNIST's test "
                             f"items per class), got {test_instances!r}")
        return fashion_objects(int(instances) if split == "train" else int(test_instances), size=size, split=split,
                               rng=seed)
    folder = Path(spec)
    if not folder.is_dir():
        raise ValueError(f"objects must be 'paper', 'fashion-mnist' or a folder of images, got {spec!r}")
    classes = sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not classes:
        files = _image_files(folder)
        if len(files) < 2:
            raise ValueError(f"the folder {folder} must hold at least two images or two class sub-folders, "
                             f"found {len(files)} images")
        objects, masks = zip(*(_read_object(f, size) for f in files))
        return np.array(objects), np.array(masks), [f.stem for f in files]
    if len(classes) < 2:
        raise ValueError(f"the folder {folder} must hold at least two class sub-folders, found {len(classes)}")
    rng = np.random.default_rng(seed)
    objects, masks = [], []
    for sub in classes:
        files = _image_files(sub)
        if not files:
            raise ValueError(f"the class folder {sub} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        order = rng.permutation(len(files))
        n_test = 0 if len(files) == 1 else max(1, len(files) // HELD_OUT_SHARE)
        chosen = order[:n_test] if split == "test" and n_test else order[n_test:] if n_test else order
        pairs = [_read_object(files[i], size) for i in sorted(chosen)]
        objects.append(np.array([image for image, _ in pairs]))
        masks.append(np.array([mask for _, mask in pairs]))
    return objects, masks, [sub.name for sub in classes]


def _image_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


def _read_object(path: Path, size: int) -> tuple[np.ndarray, np.ndarray]:
    """One object image, grey, resized to ``size``, scaled to [0, 1]; its mask: where it differs from its border."""
    from skimage import io as skio
    from skimage.color import rgb2gray, rgba2rgb
    from skimage.transform import resize

    try:
        image = skio.imread(path)
    except Exception as error:  # each image library raises its own types for a file it cannot decode
        raise ValueError(f"cannot read {path} as an image ({type(error).__name__}: {error})") from None
    if image.ndim not in (2, 3) or min(image.shape[:2]) < 2:
        raise ValueError(f"{path} is not a 2-D image (shape {image.shape})")
    if image.ndim == 3 and image.shape[2] == 4:
        image = rgba2rgb(image)
    if image.ndim == 3:
        image = rgb2gray(image)
    image = resize(np.asarray(image, dtype=np.float64), (size, size), anti_aliasing=True)
    image = (image - image.min()) / max(image.max() - image.min(), 1e-12)
    border = np.median(np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]]))
    return image, np.abs(image - border) > 0.05


def run(config: Config = Config(), progress: Progress | None = None) -> Result:
    """Train for ``config.epochs`` epochs, testing in the three modes after each.

    ``progress(done, total, description)`` is called after each epoch (see :mod:`cortexdev.experiments.summary`).
    """
    progress = progress or no_progress
    progress(0, config.epochs, "Where-What Network epochs")
    rng = np.random.default_rng(config.seed)
    objects, masks, names = load_objects(config.objects, seed=config.seed, instances=config.instances)
    use_masks = masks if config.masks else None
    train_bg, test_bg = natural_images("train"), natural_images("test")
    test_objects, test_masks, _ = load_objects(config.objects, seed=config.seed, split="test",
                                               test_instances=config.test_instances)
    n_pos = 40 - 21 + 1
    *test, test_sources = where_what_stimuli(
        test_objects, test_bg, masks=test_masks if config.masks else None,
        n=None if config.n_test_instances == 1 else config.n_test_instances * len(names) * n_pos**2, rng=rng,
        return_backgrounds=True,
    )
    test = tuple(test)
    net = WhereWhatNetwork(n_types=len(names), random_state=config.seed, **config.network)
    epochs = []
    for epoch in range(1, config.epochs + 1):
        images, positions, types = where_what_stimuli(objects, train_bg, masks=use_masks, rng=rng)
        start = time.perf_counter()
        net.partial_fit(images, positions, types)
        train_seconds = time.perf_counter() - start
        start = time.perf_counter()
        scores = net.evaluate(*test)
        row = {"epoch": epoch, **scores, "train_seconds": train_seconds, "test_seconds": time.perf_counter() - start}
        epochs.append(row)
        free = row["free"]
        progress(epoch, config.epochs,
                 f"epoch {epoch}: {free['recognition']:.1%} recognised, {free['position_error_px']:.2f} px")
    metrics = {
        "config": asdict(config),
        "objects": names,
        "errors": error_analysis(net, test, names, test_sources, natural_image_names("test")),
        "backgrounds": {"train": natural_image_names("train"), "test": natural_image_names("test")},
        "n_test": int(len(test[0])),
        "epochs": epochs,
        "train_iterations_per_second": float(
            3 * len(images) * len(epochs) / sum(e["train_seconds"] for e in epochs)
        ),
        "n_parameters": int(sum(layer.bottom_up_.size + (0 if layer.top_down_ is None else layer.top_down_.size)
                                for layer in (net.v2_, net.pp_, net.it_, net.pm_, net.tm_))),
        "dissertation": DISSERTATION,
    }
    if config.baseline:
        from cortexdev.experiments import wwn_baseline

        cnn = wwn_baseline.run(wwn_baseline.Config(epochs=config.epochs, seed=config.seed, objects=config.objects,
                                                   masks=config.masks, n_test_instances=config.n_test_instances,
                                                   instances=config.instances, test_instances=config.test_instances))
        metrics["baseline_cnn"] = {k: v for k, v in cnn.items() if k != "model"}
    if config.nearest:
        from cortexdev.experiments.wwn_nearest import SlidingWindowNearest

        start = time.perf_counter()
        nearest = SlidingWindowNearest().fit(objects, use_masks)
        metrics["baseline_nearest"] = {**nearest.evaluate(*test), "storage_elements": nearest.storage_elements,
                                       "n_parameters": nearest.n_parameters,
                                       "seconds": time.perf_counter() - start}
    return Result(config, net, names, metrics)


def error_analysis(net: WhereWhatNetwork, test, names, sources=None, background_names=None) -> dict:
    """Free viewing after the last epoch: recognition per type, and where the attended V2 neuron of each error was.

    An error whose attended neuron lies more than 2 px (Chebyshev) from the
    object is a false match elsewhere in the image: some neuron's weights fit
    a window of background and part of the object better than any neuron
    near the object fits the object. With ``sources`` (each test image's
    background photograph, an index into ``background_names``), recognition
    per background photograph too.
    """
    images, positions, types = test
    pred = net.predict(images)
    attended = np.column_stack(np.divmod(pred.v2_winners // net.v2_depth, net.n_positions))
    wrong = pred.types != types
    far = np.abs(attended - positions).max(axis=1) > 2
    error = np.linalg.norm(pred.positions - positions, axis=1)
    return {
        "recognition_per_type": {name: float(np.mean(pred.types[types == t] == t)) for t, name in enumerate(names)},
        "n_errors": int(wrong.sum()),
        "errors_attending_far": float(np.mean(far[wrong])) if wrong.any() else 0.0,
        "correct_attending_far": float(np.mean(far[~wrong])) if (~wrong).any() else 0.0,
        "errors_by_predicted_type": {name: int(np.sum(pred.types[wrong] == t)) for t, name in enumerate(names)},
        **({} if sources is None else {
            "recognition_per_background": {
                name: float(np.mean(~wrong[sources == k])) for k, name in enumerate(background_names) if np.any(sources == k)
            },
            "position_error_px_per_background": {
                name: float(np.mean(error[sources == k])) for k, name in enumerate(background_names) if np.any(sources == k)
            },
        }),
    }


def validate(
    config: Config = Config(),
    photographs: list[str] | None = None,
    progress: Progress | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    echo: Callable[[str], None] = print,
) -> dict:
    """Leave one training photograph out at a time: model selection that never sees the test photographs.

    For each training photograph in turn (``photographs``: their names, None
    for all seven), a network of ``config.network`` parameters trains for
    ``config.epochs`` epochs on the other training photographs and is tested,
    in the three modes, on every (object, position) pair pasted on the one
    left out. With classes of instances the fold also tests on instances it
    never trains on (:func:`validation_instances`). Per fold, one ``np.random.default_rng(config.seed)`` draws the
    fold's test stimuli and then each epoch's training stimuli, as in
    :func:`run`; the network's seed is ``config.seed`` too.

    Each fold is one task of :func:`cortexdev.experiments.sweep.run_tasks`
    (:func:`validation_fold`): in-process one after another by default, on a
    local cluster of ``workers`` processes or on the Dask scheduler at
    ``scheduler``, with the same scores (docs/sweeps.md). A fold that raises
    stops nothing: the others finish, then :class:`~cortexdev.experiments.sweep.SweepError`
    names it.

    Returns ``{"folds": {photograph: scores}, "mean": scores}``, scores as
    in :meth:`WhereWhatNetwork.evaluate`; ``progress(done, total, description)``
    is called after each fold.
    """
    all_names = natural_image_names("train")
    chosen = all_names if photographs is None else list(photographs)
    unknown = sorted(set(chosen) - set(all_names))
    if unknown or not chosen:
        raise ValueError(f"photographs must name training photographs ({', '.join(all_names)}), got {chosen!r}")
    tasks = [{"config": config, "photograph": name} for name in chosen]
    results = run_tasks(validation_fold, tasks, workers=workers, scheduler=scheduler, progress=progress,
                        description="leave-one-photograph-out folds", label=lambda task: task["photograph"], echo=echo)
    folds = dict(zip(chosen, results))
    mean = {
        mode: {key: float(np.mean([f[mode][key] for f in folds.values()])) for key in scores}
        for mode, scores in next(iter(folds.values())).items()
    }
    return {"folds": folds, "mean": mean}


def validation_fold(config: Config, photograph: str) -> dict:
    """One fold of :func:`validate`: train without the training photograph ``photograph``, test on it.

    A pure function of its arguments (it loads objects and photographs
    itself), so that the fold scores the same in-process and on any worker.
    """
    objects, masks, names = load_objects(config.objects, seed=config.seed, instances=config.instances)
    (objects, masks), (test_objects, test_masks) = validation_instances(objects, masks)
    photos = dict(zip(natural_image_names("train"), natural_images("train")))
    rng = np.random.default_rng(config.seed)
    others = [photo for other, photo in photos.items() if other != photograph]
    held_out = where_what_stimuli(test_objects, [photos[photograph]], masks=test_masks if config.masks else None, rng=rng)
    net = WhereWhatNetwork(n_types=len(names), random_state=config.seed, **config.network)
    for _ in range(config.epochs):
        net.partial_fit(*where_what_stimuli(objects, others, masks=masks if config.masks else None, rng=rng))
    return net.evaluate(*held_out)


def validation_instances(objects, masks):
    """((objects, masks) to train on, (objects, masks) to test on) for a validation fold.

    A type given as a stack of two or more instances keeps every
    :data:`HELD_OUT_SHARE`-th instance (the 1st, 6th, ...) for the fold's
    test and trains on the others, so that validation measures recognition of
    unseen instances, as the test does; a single object is both.
    """
    train, test = ([], []), ([], [])
    for obj, mask in zip(objects, masks):
        obj, mask = np.asarray(obj), np.asarray(mask)
        if obj.ndim == 3 and len(obj) >= 2:
            held = np.arange(len(obj)) % HELD_OUT_SHARE == 0
            train[0].append(obj[~held]), train[1].append(mask[~held])
            test[0].append(obj[held]), test[1].append(mask[held])
        else:
            for part in (train, test):
                part[0].append(obj), part[1].append(mask)
    return train, test


def run_seeds(
    config: Config,
    seeds: list[int],
    out,
    progress: Progress | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    echo: Callable[[str], None] = print,
) -> Result:
    """:func:`run` once per seed, each a task of :func:`~cortexdev.experiments.sweep.run_tasks` (:func:`seed_run`).

    Each run trains and tests ``config`` with ``seed`` in place of
    ``config.seed`` and saves its network to
    ``out/seeds/network_seed{seed}.safetensors`` (so on an existing cluster
    ``out`` must be a folder every worker can write and the client can read).
    Returns the first seed's run, as :func:`run` with that seed gives it (its
    network loaded from its file), whose metrics gain ``"seeds"``: each
    seed's last-epoch scores and their mean and std (``numpy.std``) over
    seeds, per attention mode.
    """
    seeds = [int(seed) for seed in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct integers, at least one, got {seeds!r}")
    folder = Path(out) / "seeds"
    folder.mkdir(parents=True, exist_ok=True)
    tasks = [{"config": config, "seed": seed, "network_path": str(folder / f"network_seed{seed}.safetensors")}
             for seed in seeds]
    runs = run_tasks(seed_run, tasks, workers=workers, scheduler=scheduler, progress=progress,
                     description=f"Where-What Network, {config.epochs} epochs per seed", echo=echo,
                     label=lambda task: f"seed {task['seed']}", summarize=_last_epoch_line)
    metrics = dict(runs[0], seeds=over_seeds(seeds, [m["epochs"][-1] for m in runs]))
    return Result(replace(config, seed=seeds[0]), io.load(tasks[0]["network_path"]), metrics["objects"], metrics)


def seed_run(config: Config, seed: int, network_path: str) -> dict:
    """One task of :func:`run_seeds`: :func:`run` at ``seed``, the network saved to ``network_path``; its metrics.

    A pure function of its arguments (the file it writes depends on them alone).
    """
    result = run(replace(config, seed=seed))
    io.save(result.network, network_path)
    return result.metrics


def over_seeds(seeds: list[int], last_epochs: list[dict]) -> dict:
    """Each seed's last-epoch scores, and per mode and score their mean and std over seeds."""
    modes = {mode: list(scores) for mode, scores in last_epochs[0].items() if isinstance(scores, dict)}
    return {
        "seeds": list(seeds),
        "per_seed": last_epochs,
        **{mode: {key: {"mean": float(np.mean([e[mode][key] for e in last_epochs])),
                        "std": float(np.std([e[mode][key] for e in last_epochs]))} for key in keys}
           for mode, keys in modes.items()},
    }


def _last_epoch_line(metrics: dict) -> str:
    free = metrics["epochs"][-1]["free"]
    return f"{free['recognition']:.1%} recognised, {free['position_error_px']:.2f} px"


def run_variants(config: Config, epochs: int, progress: Progress | None = None) -> dict[str, dict]:
    """Last-epoch scores of each literal variant (:data:`LITERAL_VARIANTS`), ``epochs`` epochs each.

    ``progress(done, total, description)`` is called after each variant.
    """
    progress = progress or no_progress
    progress(0, len(LITERAL_VARIANTS), "literal variants")
    scores = {}
    for name, change in LITERAL_VARIANTS.items():
        variant = Config(**{**asdict(config), "epochs": epochs, "network": {**config.network, **change}})
        scores[name] = run(variant).metrics["epochs"][-1]
        progress(len(scores), len(LITERAL_VARIANTS), f"literal variants: {name}")
    return scores
